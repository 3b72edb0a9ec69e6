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
u > 0 extends) or residuals. Out-of-range actions are clipped; NaN/inf or a wrong shape
raise ValueError.

## Observation Space
``Box(-10, 10, (30,), float32)``: indices 0-26 as GainScheduling-v0, then the last action
(3).

## Rewards
``-J`` of the interval (:mod:`pneuma_gym.cost`); ``-failure_penalty`` on failure.

## Starting State
As GainTuning-v0.

## Episode End
Truncated at the end of the scenario (2000 steps for ``paper-heave`` at 10 ms);
terminated on failure.

## Arguments
``mode`` (``"direct"`` | ``"residual"``), ``base_controller``, ``base_gains``,
``residual_scale``, ``decision_interval_s``, and ``scenario``, ``plant``,
``randomization``, ``weights``, ``options``, ``solver``, ``render_mode`` as GainTuning-v0.

## Version History
* v0: initial release.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers import kernel as K
from pneuma_gym.controllers.config import Options
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.cost import CostWeights
from pneuma_gym.envs import common
from pneuma_gym.envs.interval import IntervalEnv, IntervalRows
from pneuma_gym.errors import unknown_choice
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization

MODES = ("direct", "residual")


class ValveControlEnv(IntervalEnv):
    """See the module docstring."""

    def __init__(self, mode: str = "direct", base_controller: str = "cooperative",
                 base_gains: Sequence[float] | None = None, residual_scale: float = 0.3,
                 scenario: common.ScenarioLike | Sequence[common.ScenarioLike]
                 = "paper-heave",
                 plant: str | Path | PlantParams = "paper-rig",
                 randomization: DomainRandomization | None = None,
                 weights: CostWeights | None = None, options: Options | None = None,
                 solver: Solver | None = None, decision_interval_s: float = 0.01,
                 render_mode: str | None = None,
                 **unknown: Any) -> None:
        common.reject_unknown(type(self), unknown)
        if mode not in MODES:
            raise ValueError(unknown_choice("mode", mode, MODES))
        if not (np.isfinite(residual_scale) and 0.0 < residual_scale <= 2.0):
            raise ValueError(f"residual_scale = {residual_scale} must be in (0, 2]")
        self.mode = mode
        self.residual_scale = float(residual_scale)
        super().__init__(scenario, plant, randomization, weights, solver, decision_interval_s,
                         render_mode, 3, options if mode == "residual" else None)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        if mode == "residual":
            layout = common.resolve_layout(base_controller, "shared")
            gains = (hand_tuned(base_controller).values if base_gains is None
                     else layout.check(np.asarray(base_gains, dtype=float)))
            self._cfg = common.make_config(layout, np.asarray(gains), options, self.solver)
        else:
            self._cfg = np.zeros(K.N_CFG)
            self._cfg[K.K_KIND] = K.KIND_NONE
            self._cfg[K.K_DT] = self.solver.control_period

    def _reset_features(self) -> np.ndarray:
        return np.zeros(3)

    def _configure(self, rows: IntervalRows, idx: common.Rows,
                   actions: np.ndarray) -> None:
        rows.features[idx] = actions
        ff = actions * (self.residual_scale if self.mode == "residual" else 1.0)
        rows.ff[idx] = ff[:, None, :]
        rows.cfg[idx] = self._cfg
