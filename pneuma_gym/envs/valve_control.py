"""PneumaGym/ValveControl-v0: the agent drives the three valves itself.

## Description
Direct RL control of the 3-DoF pneumatic platform of Huang et al. (Actuators 2024), on the
same plant, scenarios, sensors and cost as the paper's controllers, so learnt controllers
can be compared with them. ``mode="direct"``: the action is the three valve commands;
``mode="residual"``: the action, times ``residual_scale``, is added to the output of a base
controller (``base_controller`` with ``base_gains``, default the hand-tuned cooperative
controller). Commands are held over ``decision_interval_s`` (default 10 ms).

## Action Space
``Box(-1, 1, (3,), float32)``: valve commands u in [-1, 1] (0-10 V, u = (V - 5 V)/5 V;
u > 0 extends) or residuals. Out-of-range actions are clipped; NaN/inf, a wrong shape or
anything but real numbers raise :class:`~pneuma_gym.errors.CommandError` (a ValueError)
and leave the env's state as it was (the episode goes on with the next valid action). A
step after the episode ended raises RuntimeError: call ``reset()``.

## Observation Space
``Box(-10, 10, (30 + 3 P,), float32)``: indices 0-(26 + 3 P) as GainScheduling-v0 (P =
``preview_intervals``, default 0), then the last action (3), named in ``observation_names``
(``"action_valve1"`` .. ``"action_valve3"``).

## Rewards
As GainScheduling-v0: each interval pays minus its J (plus the optional action-rate cost)
times its share of the episode and ``reward_scale``, so an episode's return is
``-reward_scale * J``; a failure takes it to ``-reward_scale * failure_penalty * (2 -
fraction completed)``.

## Starting State
As GainTuning-v0.

## Episode End
Truncated at the end of the scenario (2000 steps for ``paper-heave`` at 10 ms);
terminated on failure.

## Arguments
``mode`` (``"direct"`` | ``"residual"``), ``base_controller``, ``base_gains`` (gains or a
``best_gains.json``), ``residual_scale``, ``decision_interval_s``, ``preview_intervals``,
``action_rate_penalty``, and ``scenario``, ``plant``,
``randomization``, ``weights``, ``options``, ``solver``, ``render_mode`` as GainTuning-v0
(``options`` are those of the base controller; unused in direct mode).

## Reset options
As GainTuning-v0: ``{"case": EpisodeCase(...)}`` plays that episode; None and ``{}`` draw.

## Vectorized environment
``gym.make_vec("PneumaGym/ValveControl-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` returns
:class:`~pneuma_gym.envs.vector.ValveControlVectorEnv`: one compiled, parallel call runs
the interval of all N sub-environments, with bit for bit the results of N independent
envs.

## Version History
* v0: initial release.
"""

from __future__ import annotations

from typing import Unpack

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.envs.config import EnvConfig, SharedArgs, check_number
from pneuma_gym.envs.controller_configs import ConfigPacker, GainsLike, resolve_base_gains
from pneuma_gym.envs.interval import IntervalEnv, IntervalRows, IntervalTask
from pneuma_gym.envs.rows import Rows
from pneuma_gym.errors import unknown_choice

MODES = ("direct", "residual")
_OWN_ARGS = ("mode", "base_controller", "base_gains", "residual_scale")


class ValveControl(IntervalTask):
    """The task of ValveControl-v0: the action is the valve commands (or residuals on a
    base controller's commands) held over the next interval.

    Parameters
    ----------
    config : EnvConfig
    mode : {"direct", "residual"}
    base_controller : {"cooperative", "pid"}
        Residual mode: the controller under the residuals.
    base_gains : sequence of float, str, Path or None
        Residual mode: its physical gains (shared layout) or the path of a
        ``best_gains.json``; None for the hand-tuned ones.
    residual_scale : float
        In (0, 2]: residual mode adds ``residual_scale * action`` to the base commands.

    Raises
    ------
    ValueError
        An unknown mode or base controller, a residual scale out of range, base gains
        that are not the base controller's (checked in direct mode too, where they are
        unused).
    TypeError
        A residual scale that is not a number.
    """

    title = "ValveControlEnv"

    def __init__(self, config: EnvConfig, mode: str, base_controller: str,
                 base_gains: GainsLike | None, residual_scale: float) -> None:
        if mode not in MODES:
            raise ValueError(unknown_choice("mode", mode, MODES))
        self.mode = mode
        self.residual_scale = check_number("residual_scale", residual_scale, 0.0, 2.0,
                                           lo_open=True)
        # checked in direct mode too, where they are unused: a wrong one is a mistake
        layout = layout_for(base_controller, "shared")
        gains = resolve_base_gains(base_gains, layout)
        self._ff_scale = self.residual_scale if mode == "residual" else 1.0
        super().__init__(config, tuple(f"action_valve{v}" for v in range(1, 4)),
                         config.options if mode == "residual" else None)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        if mode == "residual":
            packer = ConfigPacker(layout, config.options, self.solver.control_period)
            self._cfg = packer.pack(np.asarray(gains, dtype=float)[None])[0]
        else:
            self._cfg = np.zeros(controller_kernel.N_CFG)
            self._cfg[controller_kernel.K_KIND] = controller_kernel.KIND_NONE
            self._cfg[controller_kernel.K_DT] = self.solver.control_period

    def reset_features(self) -> np.ndarray:
        return np.zeros(3)

    def configure(self, rows: IntervalRows, idx: Rows, actions: np.ndarray) -> None:
        rows.features[idx] = actions
        rows.feedforward[idx] = (actions * self._ff_scale)[:, None, :]
        rows.cfg[idx] = self._cfg


class ValveControlEnv(IntervalEnv):
    """Drive the three proportional valves directly, or correct a base controller.

    ``mode="direct"``: the action is the valve commands, held for ``decision_interval_s``
    (default 10 ms); ``mode="residual"``: it is added, times ``residual_scale``, to the
    commands of a base controller. The reward is minus the interval's cost; the
    observation is that of GainScheduling-v0 with the last action in place of the gains
    (:attr:`observation_names`). See the module docstring for the spaces, reward and
    arguments.

    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import pneuma_gym
    >>> env = gym.make("PneumaGym/ValveControl-v0", mode="residual")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (30,)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    >>> info["t"], terminated, truncated
    (0.01, False, False)
    >>> env.unwrapped.observation_names[-3:]
    ('action_valve1', 'action_valve2', 'action_valve3')

    ## Vectorized environment
    A native vector env steps all sub-environments in one compiled, parallel call:

    >>> envs = gym.make_vec("PneumaGym/ValveControl-v0", num_envs=3,
    ...                     vectorization_mode="vector_entry_point")
    >>> envs
    ValveControlVectorEnv(PneumaGym/ValveControl-v0, num_envs=3)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (3, 30)

    ``vectorization_mode="sync"`` or ``"async"`` give Gymnasium's generic vector envs.

    Parameters
    ----------
    mode : {"direct", "residual"}
    base_controller : {"cooperative", "pid"}
    base_gains : sequence of float or None
    residual_scale : float
    **shared
        The shared arguments of :class:`~pneuma_gym.envs.config.EnvConfig`
        (``decision_interval_s`` default 0.01 s).

    Raises
    ------
    TypeError
        An unknown argument (with a suggestion and the valid names).
    ValueError
        A bad argument value.
    """

    def __init__(self, mode: str = "direct", base_controller: str = "cooperative",
                 base_gains: GainsLike | None = None, residual_scale: float = 0.3,
                 **shared: Unpack[SharedArgs]) -> None:
        config = EnvConfig.from_kwargs(type(self).__name__, dict(shared), _OWN_ARGS,
                                       decision_interval_s=0.01)
        super().__init__(ValveControl(config, mode, base_controller, base_gains,
                                      residual_scale))

    @property
    def mode(self) -> str:
        """``"direct"`` or ``"residual"``."""
        return self.task.mode
