"""PneumaGym/GainTuning-v0: choose a controller's gains once per episode.

## Description
The 3-DoF pneumatic platform of Huang et al. (Actuators 2024) runs a whole demand
trajectory under the PID or cooperative controller with the gains the agent chose. One
decision per episode: the natural interface for black-box optimisers and for contextual
policies (the observation describes the plant and the scenario of this episode).

## Action Space
``Box(-1, 1, (G,), float32)``: the normalised gains of the chosen controller and layout
(G = 3 PID shared, 9 PID per-loop, 4 cooperative shared, 12 cooperative per-loop), mapped
to physical gains on a log scale by :meth:`~pneuma_gym.controllers.gains.GainLayout.
from_normalized`, so action 0 is the centre of the bounds (geometric means), not any
given gains; with ``action_mode="scale"`` the gains are ``base_gains * max_scale **
action`` instead (:mod:`pneuma_gym.envs.gain_actions`), so action 0 plays ``base_gains``
(default the hand-tuned gains). ``base_gains`` belongs to scale mode: given with
``action_mode="absolute"`` (the default) it is refused (ParameterError naming both),
rather than ignored. Out-of-range actions are
clipped; NaN/inf, a wrong shape or anything but real numbers raise
:class:`~pneuma_gym.errors.CommandError` (a ValueError) and leave the env's state as it
was (the episode goes on with the next valid action).

## Observation Space
``Box(-10, 10, (20,), float32)``:

| index | observation | unit / scale |
|---|---|---|
| 0-11 | per branch (4 each): log friction ratio, null-offset change, | /0.3, /0.02, |
|  | log dead-volume ratio, payload change | /0.25, /0.5 kg |
| 12 | supply pressure change | /0.5 bar |
| 13 | log position-noise ratio | - |
| 14-16 | RMS of h, alpha, beta demand | /30 mm, /0.2 rad, /0.2 rad |
| 17 | largest leg demand | /50 mm |
| 18 | mean leg-demand speed | /0.1 m/s |
| 19 | duration | /20 s |

Without randomisation the plant part is zero.

## Rewards
``-reward_scale * J`` of the rollout (:mod:`pneuma_gym.cost`; ``reward_scale`` default 1):
mean absolute tracking and pairwise synchronisation error in mm plus chatter and end-stop
terms; a diverged rollout has ``J = failure_penalty * (2 - fraction completed)``. With
``reward="log-cost"`` the reward is ``-reward_scale * ln J`` instead: a contextual tuner
trained over cases whose J differ tenfold then weighs a relative improvement alike on
every case (with ``-J`` the cases of largest J drive the gradient, and those are often
the ones with the least room). ``info["cost"]`` is J either way.

## Starting State
Each reset draws the plant (nominal, or randomised with ``randomization`` from
``self.np_random``) and the scenario (one of ``scenario``; ``random-smooth`` gets a seed
from ``self.np_random``). The platform starts at rest, pressurised, at mid-stroke.

## Episode End
One step: ``terminated=True`` after it (the task is done); never truncated.

## Arguments
``controller`` (``"pid"`` | ``"cooperative"``), ``gain_layout`` (``"shared"`` |
``"per-loop"``), ``scenario`` (name, path, Scenario or a list), ``plant`` (preset, path or
PlantParams), ``randomization`` (DomainRandomization or None), ``weights`` (CostWeights),
``options`` (PIDOptions / CooperativeOptions), ``solver`` (Solver), ``render_mode``
(``"rgb_array"`` | ``"human"``: the platform at the end of the rollout). The shared ones
(all but ``controller`` and ``gain_layout``) are checked by
:class:`~pneuma_gym.envs.config.EnvConfig`; an unknown name raises TypeError with a
suggestion. A value of the wrong type raises TypeError, one outside its range or choices
ValueError (ParameterError, ScenarioError), naming the value and the range: e.g.
``max_scale`` > 1, ``base_gains`` G numbers within the layout's bounds
(:mod:`pneuma_gym.controllers.gains`), a scenario at least one control period long.

## Reset options
``reset(options={"case": EpisodeCase(scenario, plant_seed, sensor_seed)})`` plays that
episode (:class:`~pneuma_gym.envs.episodes.EpisodeCase`) instead of drawing one from
``self.np_random``; None and ``{}`` draw; other keys raise ValueError.

## Vectorized environment
``gym.make_vec("PneumaGym/GainTuning-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` returns
:class:`~pneuma_gym.envs.vector.GainTuningVectorEnv`: the N rollouts of a step run in one
compiled, parallel call, with bit for bit the results of N independent envs.

## Version History
* v0: initial release.
"""

from __future__ import annotations

from pathlib import Path
from typing import Unpack

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.gains import GainLayout, layout_for
from pneuma_gym.cost import cost_from_sums
from pneuma_gym.envs.base import PneumaEnv
from pneuma_gym.envs.config import EnvConfig, SharedArgs
from pneuma_gym.envs.controller_configs import ConfigPacker, GainsLike, resolve_base_gains
from pneuma_gym.envs.features import (
    PLANT_FEATURE_NAMES,
    SCENARIO_FEATURE_NAMES,
    plant_features,
    positions,
    scenario_features,
)
from pneuma_gym.envs.gain_actions import GainActions
from pneuma_gym.envs.rows import KernelRows, Rows, StepBatch, object_array
from pneuma_gym.envs.task import Task, check_actions
from pneuma_gym.errors import ParameterError

#: info key -> CostBreakdown field, in the order of the info dict
_COST_INFO = (("cost", "total"), ("tracking_mm", "tracking_mm"), ("sync_mm", "sync_mm"),
              ("effort", "effort"), ("chatter", "chatter"),
              ("end_stop_fraction", "end_stop_fraction"), ("failed", "failed"))
_OWN_ARGS = ("controller", "gain_layout", "action_mode", "base_gains", "max_scale",
             "reward")
#: the rewards of GainTuning-v0: minus J, or minus its natural log
REWARDS = ("cost", "log-cost")
#: J below which ``"log-cost"`` takes the log of this floor (J > 0 for any real rollout)
LOG_COST_FLOOR = 1e-9


def _shown(value: object, limit: int = 60) -> str:
    """A path as its quoted text, anything else as ``repr(value)`` cut to ``limit``
    characters."""
    if isinstance(value, str | Path):
        return repr(str(value))
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


class TuningRows(KernelRows):
    """:class:`~pneuma_gym.envs.rows.KernelRows` of GainTuning-v0, plus per row: the
    observation of the episode ``obs`` (b, 20) float32, the physical gains of the last
    rollout ``gains`` (b, G) and ``stepped`` (b,) bool. The kernel runs the whole episode
    demand with zero feed-forward."""

    def __init__(self, b: int, n_gains: int) -> None:
        super().__init__(b)
        self.obs = np.zeros((b, 20), dtype=np.float32)
        self.gains = np.zeros((b, n_gains))
        self.stepped = np.zeros(b, dtype=bool)
        self._zeros = np.zeros_like(self.demand)

    def batch_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        if self._zeros.shape != self.demand.shape:
            self._zeros = np.zeros_like(self.demand)
        return self.demand, self._zeros


class GainTuning(Task):
    """The task of GainTuning-v0: one whole rollout per step with the chosen gains.

    Parameters
    ----------
    config : EnvConfig
    actions : GainActions
        The map from actions to gains (its layout: the controller and gain layout the
        actions set).

    Raises
    ------
    ParameterError
        ``config.options`` of the other controller.
    """

    title = "GainTuning-v0"
    observation_names = PLANT_FEATURE_NAMES + SCENARIO_FEATURE_NAMES

    def __init__(self, config: EnvConfig, actions: GainActions, reward: str = "cost") -> None:
        super().__init__(config, config.options)
        if reward not in REWARDS:
            raise ParameterError(f"reward = {reward!r} must be one of {', '.join(REWARDS)}")
        self.reward = reward
        self.actions = actions
        self.layout = gain_layout = actions.layout
        self.action_space = spaces.Box(-1.0, 1.0, (gain_layout.size,), dtype=np.float32)
        self.observation_space = spaces.Box(-10.0, 10.0, (20,), dtype=np.float32)
        self.packer = ConfigPacker(gain_layout, config.options, self.solver.control_period)

    def make_rows(self, b: int) -> TuningRows:
        return TuningRows(b, self.layout.size)

    def start(self, rows: TuningRows, idx: np.ndarray) -> None:
        """The observation of each new episode (fixed for the episode)."""
        dt = self.solver.control_period
        for i in idx.tolist():
            ep = rows.episodes[i]
            rows.obs[i] = np.concatenate([
                plant_features(ep.params, self.source.base),
                scenario_features(ep.demand, ep.pose_demand, dt),
            ]).astype(np.float32)
        rows.stepped[idx] = False

    def observe(self, rows: TuningRows, idx: Rows) -> np.ndarray:
        return rows.obs[rows.index[idx]]

    def prepare(self, rows: TuningRows, idx: Rows, actions: np.ndarray) -> None:
        """The whole rollout of rows ``idx`` with the gains of ``actions``, from the
        initial state."""
        z = check_actions(actions, self.action_space.shape)
        gains = self.actions.gains_for(z)
        rows.gains[idx] = gains
        rows.restart(idx)
        rows.cfg[idx] = self.packer.pack(gains)
        rows.lengths[:] = 0
        rows.lengths[idx] = rows.n_ticks[idx]

    def finish(self, rows: TuningRows, idx: Rows) -> StepBatch:
        sel = rows.index[idx]
        m = sel.shape[0]
        rows.stepped[sel] = True
        dt = self.solver.control_period
        costs = [cost_from_sums(rows.cost_sums[i], rows.n_ticks[i] * dt, rows.n_ticks[i],
                                rows.fail_code[i] >= 0, self.weights) for i in sel.tolist()]
        names = self.layout.names
        info = {"gains": object_array(dict(zip(names, g, strict=True))
                                      for g in rows.gains[sel].tolist())}
        for key, field in _COST_INFO:
            info[key] = np.array([getattr(c, field) for c in costs])
        info["scenario"] = rows.scenario_names(sel)
        j = info["cost"]
        score = np.log(np.maximum(j, LOG_COST_FLOOR)) if self.reward == "log-cost" else j
        return StepBatch(rows.obs[sel], -self.config.reward_scale * score,
                         np.ones(m, dtype=bool),
                         np.zeros(m, dtype=bool), info)

    def view(self, rows: TuningRows, i: int) -> tuple[np.ndarray, np.ndarray, str]:
        ep = rows.episodes[i]
        if ep is None or not rows.stepped[i]:
            return np.zeros(3), np.zeros(3), "GainTuning-v0"
        return positions(rows.y[i]), ep.demand[-1], "GainTuning-v0 (end of the rollout)"


class GainTuningEnv(PneumaEnv):
    """Choose the gains of the PID or cooperative controller once per episode.

    Each step is one whole closed-loop rollout of the episode's scenario on the episode's
    plant with the gains of the action; the reward is minus its cost. The observation
    describes the plant and the scenario (:attr:`observation_names`). See the module
    docstring for the spaces, reward and arguments.

    >>> import gymnasium as gym
    >>> import pneuma_gym
    >>> from pneuma_gym.scenarios import get_scenario
    >>> env = gym.make("PneumaGym/GainTuning-v0", controller="pid",
    ...                scenario=get_scenario("paper-heave", duration_s=0.5))
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["scenario"]
    ((20,), 'paper-heave')
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> terminated, truncated, list(info["gains"])
    (True, False, ['Kp', 'Ki', 'Kd'])
    >>> env.unwrapped.observation_names[14]
    'rms_demand_h_mm/30'

    ## Vectorized environment
    A native vector env runs the rollouts of all sub-environments in one compiled,
    parallel call:

    >>> envs = gym.make_vec("PneumaGym/GainTuning-v0", num_envs=3,
    ...                     vectorization_mode="vector_entry_point")
    >>> envs
    GainTuningVectorEnv(PneumaGym/GainTuning-v0, num_envs=3)
    >>> envs.observation_space.shape
    (3, 20)

    ``vectorization_mode="sync"`` or ``"async"`` give Gymnasium's generic vector envs.

    Parameters
    ----------
    controller : {"cooperative", "pid"}
    gain_layout : {"shared", "per-loop"}
    action_mode : {"absolute", "scale"}
        ``"absolute"`` (default): the action is the normalised gain vector (action 0 =
        the centre of the layout's bounds); ``"scale"``: the gains are ``base_gains *
        max_scale ** action`` (a contextual correction of given gains, e.g. tuned ones).
    base_gains : sequence of float, str, Path or None
        Scale mode only: the gains of action 0, or the path of a ``best_gains.json``;
        None for the hand-tuned ones. Given in absolute mode it raises ParameterError
        (it would have no effect).
    max_scale : float
        > 1, scale mode.
    reward : {"cost", "log-cost"}
        The reward: ``-J`` (default) or ``-ln J`` (see Rewards above).
    **shared
        The shared arguments of :class:`~pneuma_gym.envs.config.EnvConfig` (all but
        the interval envs' ``decision_interval_s``, ``preview_intervals`` and
        ``action_rate_penalty``).

    Raises
    ------
    TypeError
        An unknown argument (with a suggestion and the valid names).
    ValueError
        An unknown controller or layout, a bad shared argument, or ``base_gains`` with
        ``action_mode="absolute"`` (ParameterError).
    """

    def __init__(self, controller: str = "cooperative", gain_layout: str = "shared",
                 action_mode: str = "absolute", base_gains: GainsLike | None = None,
                 max_scale: float = 4.0, reward: str = "cost",
                 **shared: Unpack[SharedArgs]) -> None:
        config = EnvConfig.from_kwargs(type(self).__name__, dict(shared), _OWN_ARGS)
        layout = layout_for(controller, gain_layout)
        actions = GainActions(layout, action_mode, resolve_base_gains(base_gains, layout),
                              max_scale)
        if base_gains is not None and actions.mode == "absolute":
            raise ParameterError(
                f"base_gains = {_shown(base_gains)} has no effect with action_mode="
                "'absolute' (the default of GainTuning-v0: the action is the normalised "
                "gain vector, action 0 the centre of the layout's bounds); base_gains "
                "belongs to action_mode='scale' (action 0 plays them): pass "
                "action_mode='scale' or drop base_gains")
        super().__init__(GainTuning(config, actions, reward))

    @property
    def layout(self) -> GainLayout:
        """The controller and gain layout the actions set."""
        return self.task.layout
