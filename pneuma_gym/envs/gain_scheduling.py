"""PneumaGym/GainScheduling-v0: retune the controller's gains every decision interval.

## Description
The PID or cooperative controller of Huang et al. (Actuators 2024) runs the platform; every
``decision_interval_s`` (default 50 ms) the agent sets its gains for the next interval.
Controller memory (integrators, filters) carries over, so a gain change is bumpless.

## Action Space
``Box(-1, 1, (G,), float32)``, G as in GainTuning-v0. With ``action_mode="scale"``
(default) the gains are ``base * max_scale ** action`` (action 0 = the base gains, by
default the hand-tuned ones; ``max_scale`` default 4); with ``"absolute"`` the action is
the normalised gain vector itself. Out-of-range actions are clipped; NaN/inf or a wrong
shape raise ValueError.

## Observation Space
``Box(-10, 10, (27 + G,), float32)``:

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
| 27- | current normalised gains | [-1, 1] |

## Rewards
``-J`` of the interval (same terms as the episode cost of :mod:`pneuma_gym.cost`); when the
state diverges, ``-failure_penalty`` and the episode terminates.

## Starting State
As GainTuning-v0: plant and scenario drawn at reset from ``self.np_random``; at rest,
pressurised, at mid-stroke.

## Episode End
Truncated at the end of the scenario (20 s = 400 steps for ``paper-heave``); terminated
on failure (a state leaving its physical bounds).

## Arguments
As GainTuning-v0, plus ``decision_interval_s``, ``action_mode`` (``"scale"`` |
``"absolute"``), ``base_gains`` (physical gains, default hand-tuned) and ``max_scale``.

## Version History
* v0: initial release.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.config import Options
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.cost import CostWeights
from pneuma_gym.envs import common
from pneuma_gym.envs.interval import IntervalEnv, IntervalRows
from pneuma_gym.errors import unknown_choice
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization

ACTION_MODES = ("scale", "absolute")


class GainSchedulingEnv(IntervalEnv):
    """See the module docstring."""

    def __init__(self, controller: str = "cooperative", gain_layout: str = "shared",
                 scenario: common.ScenarioLike | Sequence[common.ScenarioLike]
                 = "paper-heave",
                 plant: str | Path | PlantParams = "paper-rig",
                 randomization: DomainRandomization | None = None,
                 weights: CostWeights | None = None, options: Options | None = None,
                 solver: Solver | None = None, decision_interval_s: float = 0.05,
                 action_mode: str = "scale", base_gains: Sequence[float] | None = None,
                 max_scale: float = 4.0, render_mode: str | None = None,
                 **unknown: Any) -> None:
        common.reject_unknown(type(self), unknown)
        self.layout = common.resolve_layout(controller, gain_layout)
        if action_mode not in ACTION_MODES:
            raise ValueError(unknown_choice("action_mode", action_mode, ACTION_MODES))
        if not (np.isfinite(max_scale) and max_scale > 1.0):
            raise ValueError(f"max_scale = {max_scale} must be a finite number > 1")
        self.action_mode = action_mode
        self.max_scale = float(max_scale)
        base = (hand_tuned(controller).with_layout(gain_layout).values
                if base_gains is None else base_gains)
        self.base_gains = self.layout.check(np.asarray(base, dtype=float))
        self.options = options
        super().__init__(scenario, plant, randomization, weights, solver, decision_interval_s,
                         render_mode, self.layout.size, options)
        self.action_space = spaces.Box(-1.0, 1.0, (self.layout.size,), dtype=np.float32)
        self._packer = common.ConfigPacker()

    def gains_for(self, action: np.ndarray) -> np.ndarray:
        """Physical gains (..., G) for (clipped) actions (..., G)."""
        if self.action_mode == "scale":
            return np.clip(self.base_gains * self.max_scale ** action, self.layout.lower,
                           self.layout.upper)
        return self.layout.from_normalized(action)

    def _reset_features(self) -> np.ndarray:
        return self.layout.to_normalized(self.base_gains)

    def _configure(self, rows: IntervalRows, idx: common.Rows,
                   actions: np.ndarray) -> None:
        gains = self.gains_for(actions)
        rows.features[idx] = self.layout.to_normalized(gains)
        rows.cfg[idx] = self._packer(self.layout, gains, self.options, self.solver)
