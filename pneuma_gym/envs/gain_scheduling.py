"""PneumaGym/GainScheduling-v0: retune the controller's gains every decision interval.

## Description
The PID or cooperative controller of Huang et al. (Actuators 2024) runs the platform; every
``decision_interval_s`` (default 50 ms) the agent sets its gains for the next interval.
Controller memory (integrators, filters) carries over, so a gain change is bumpless.

## Action Space
``Box(-1, 1, (G,), float32)``, G as in GainTuning-v0. With ``action_mode="scale"``
(default) the gains are ``base * max_scale ** action`` (action 0 = the base gains, by
default the hand-tuned ones; ``max_scale`` default 4); with ``"absolute"`` the action is
the normalised gain vector itself, and the base gains are the gains the episode starts
from: the gain channels of the reset observation and the reference of the first
step's action-rate cost (the action that holds them is their normalised vector, not 0).
Out-of-range actions are clipped; NaN/inf, a wrong
shape or anything but real numbers raise :class:`~pneuma_gym.errors.CommandError` (a
ValueError) and leave the env's state as it was (the episode goes on with the next valid
action). A step after the episode ended raises RuntimeError: call ``reset()``.

## Observation Space
``Box(-10, 10, (27 + 3 P + G,), float32)`` (P = ``preview_intervals``, default 0):

| index | observation | scale |
|---|---|---|
| 0-2 | leg tracking errors | /30 mm |
| 3-5 | pair average errors (A, B, C) | /10 mm |
| 6-8 | pair difference errors | /10 mm |
| 9-11 | error integrals, sampled at decisions | /30 mm s |
| 12-14 | leg demands | /50 mm |
| 15-17 | piston velocities | /0.3 m/s |
| 18-20 | cap pressures | (p - p_atm)/(p_s - p_atm) |
| 21-23 | rod pressures | (p - p_atm)/(p_s - p_atm) |
| 24-26 | demand change over the next tick | /30 mm |
| 27-(26+3P) | preview: leg demands at the end of each next interval, minus now | /30 mm |
| 27+3P- | current normalised gains | [-1, 1] |

``observation_names`` gives each channel a readable name (``"err_leg1_mm/30"``, ...,
``"gain_Kp_a_norm"``; scheme in :mod:`pneuma_gym.envs.features`).

## Rewards
Each step earns minus the interval's cost J (same terms as the episode cost of
:mod:`pneuma_gym.cost`), plus an optional action-rate cost, weighted by the interval's share
of the episode and times ``reward_scale`` (default 1), so that the return of a whole episode
is ``-reward_scale * J`` of the rollout, the figure the tuners minimise. When the state
diverges, the episode terminates and the last reward takes the return to
``-reward_scale * failure_penalty * (2 - fraction completed)``, more than any finished
episode costs.

## Starting State
As GainTuning-v0: plant and scenario drawn at reset from ``self.np_random``; at rest,
pressurised, at mid-stroke.

## Episode End
Truncated at the end of the scenario (20 s = 400 steps for ``paper-heave``); terminated
on failure (a state leaving its physical bounds).

## Arguments
As GainTuning-v0, plus ``decision_interval_s``, ``preview_intervals``,
``action_rate_penalty``, ``action_mode`` (``"scale"`` | ``"absolute"``), ``base_gains``
(physical gains, or the path of a ``best_gains.json`` written by ``pneuma-tune``; default
hand-tuned) and ``max_scale``.

## Reset options
As GainTuning-v0: ``{"case": EpisodeCase(...)}`` plays that episode; None and ``{}`` draw.

## Vectorized environment
``gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` returns
:class:`~pneuma_gym.envs.vector.GainSchedulingVectorEnv`: one compiled, parallel call
runs the interval of all N sub-environments, with bit for bit the results of N
independent envs.

## Version History
* v0: initial release.
"""

from __future__ import annotations

from typing import Unpack

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.gains import GainLayout, layout_for
from pneuma_gym.envs.config import EnvConfig, SharedArgs
from pneuma_gym.envs.controller_configs import ConfigPacker, GainsLike, resolve_base_gains
from pneuma_gym.envs.gain_actions import GainActions
from pneuma_gym.envs.interval import IntervalEnv, IntervalRows, IntervalTask
from pneuma_gym.envs.rows import Rows

_OWN_ARGS = ("controller", "gain_layout", "action_mode", "base_gains", "max_scale")


class GainScheduling(IntervalTask):
    """The task of GainScheduling-v0: the action sets the controller's gains for the next
    interval.

    Parameters
    ----------
    config : EnvConfig
    actions : GainActions
        The map from actions to gains (mode, base gains, max scale).
    """

    title = "GainSchedulingEnv"

    def __init__(self, config: EnvConfig, actions: GainActions) -> None:
        self.actions = actions
        self.layout = actions.layout
        super().__init__(config, tuple(f"gain_{n}_norm" for n in self.layout.names),
                         config.options)
        self.action_space = spaces.Box(-1.0, 1.0, (self.layout.size,), dtype=np.float32)
        self.packer = ConfigPacker(self.layout, config.options, self.solver.control_period)

    @property
    def base_gains(self) -> np.ndarray:
        """Physical gains (G,) of the base action."""
        return self.actions.base_gains

    def gains_for(self, action: np.ndarray) -> np.ndarray:
        """Physical gains (..., G) for (clipped) actions (..., G)."""
        return self.actions.gains_for(action)

    def reset_features(self) -> np.ndarray:
        return self.layout.to_normalized(self.base_gains)

    def reset_action(self) -> np.ndarray:
        return self.actions.base_action()

    def configure(self, rows: IntervalRows, idx: Rows, actions: np.ndarray) -> None:
        gains = self.gains_for(actions)
        rows.features[idx] = self.layout.to_normalized(gains)
        rows.cfg[idx] = self.packer.pack(gains)


class GainSchedulingEnv(IntervalEnv):
    """Retune the PID or cooperative controller every decision interval.

    The controller runs the platform; each step sets its gains for the next
    ``decision_interval_s`` (default 50 ms) and returns minus the interval's cost. The
    observation holds tracking errors, demands, velocities, pressures and the current
    gains (:attr:`observation_names`). See the module docstring for the spaces, reward
    and arguments.

    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import pneuma_gym
    >>> env = gym.make("PneumaGym/GainScheduling-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (31,)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
    >>> info["t"], terminated, truncated
    (0.05, False, False)
    >>> env.unwrapped.observation_names[:2], env.unwrapped.observation_names[27]
    (('err_leg1_mm/30', 'err_leg2_mm/30'), 'gain_Kp_a_norm')

    ## Vectorized environment
    A native vector env steps all sub-environments in one compiled, parallel call:

    >>> envs = gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=3,
    ...                     vectorization_mode="vector_entry_point")
    >>> envs
    GainSchedulingVectorEnv(PneumaGym/GainScheduling-v0, num_envs=3)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (3, 31)

    ``vectorization_mode="sync"`` or ``"async"`` give Gymnasium's generic vector envs.

    Parameters
    ----------
    controller : {"cooperative", "pid"}
    gain_layout : {"shared", "per-loop"}
    action_mode : {"scale", "absolute"}
    base_gains : sequence of float, str, Path or None
        Physical gains of action 0 in scale mode (in absolute mode: the gains the episode
        starts from, shown in the reset observation), or the path of a
        ``best_gains.json`` (of this controller; a shared-layout file serves a per-loop
        env); None for the hand-tuned ones.
    max_scale : float
    **shared
        The shared arguments of :class:`~pneuma_gym.envs.config.EnvConfig`
        (``decision_interval_s`` default 0.05 s).

    Raises
    ------
    TypeError
        An unknown argument (with a suggestion and the valid names).
    ValueError
        A bad argument value.
    """

    def __init__(self, controller: str = "cooperative", gain_layout: str = "shared",
                 action_mode: str = "scale", base_gains: GainsLike | None = None,
                 max_scale: float = 4.0, **shared: Unpack[SharedArgs]) -> None:
        config = EnvConfig.from_kwargs(type(self).__name__, dict(shared), _OWN_ARGS,
                                       decision_interval_s=0.05)
        layout = layout_for(controller, gain_layout)
        actions = GainActions(layout, action_mode, resolve_base_gains(base_gains, layout),
                              max_scale)
        super().__init__(GainScheduling(config, actions))

    @property
    def layout(self) -> GainLayout:
        """The controller and gain layout the actions set."""
        return self.task.layout

    def gains_for(self, action: np.ndarray) -> np.ndarray:
        """Physical gains (..., G) for (clipped) actions (..., G)."""
        return self.task.gains_for(action)
