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
from_normalized`. Out-of-range actions are clipped; NaN/inf or a wrong shape raise
ValueError.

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
``-J`` of the rollout (:mod:`pneuma_gym.cost`): mean absolute tracking and pairwise
synchronisation error in mm plus chatter and end-stop terms; a diverged rollout gets
``-failure_penalty * (2 - fraction completed)``.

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
(``"rgb_array"`` | ``"human"``: the platform at the end of the rollout).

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
from pneuma_gym.cost import CostWeights, cost_from_sums
from pneuma_gym.envs import common
from pneuma_gym.envs.base import PneumaEnv
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization


class GainTuningEnv(PneumaEnv):
    """See the module docstring."""

    def __init__(self, controller: str = "cooperative", gain_layout: str = "shared",
                 scenario: common.ScenarioLike | Sequence[common.ScenarioLike]
                 = "paper-heave",
                 plant: str | Path | PlantParams = "paper-rig",
                 randomization: DomainRandomization | None = None,
                 weights: CostWeights | None = None, options: Options | None = None,
                 solver: Solver | None = None, render_mode: str | None = None,
                 **unknown: Any) -> None:
        common.reject_unknown(type(self), unknown)
        self.layout = common.resolve_layout(controller, gain_layout)
        self.options = options
        self._setup(scenario, plant, randomization, weights, solver, options, render_mode)
        self.action_space = spaces.Box(-1.0, 1.0, (self.layout.size,), dtype=np.float32)
        self.observation_space = spaces.Box(-10.0, 10.0, (20,), dtype=np.float32)
        self._last_state: common.KernelState | None = None

    def _obs(self) -> np.ndarray:
        ep = self._episode
        assert ep is not None
        return np.concatenate([
            common.plant_features(ep.params, self.source.base),
            common.scenario_features(ep.demand, ep.pose_demand, self.solver.control_period),
        ]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._episode = self.source.draw(self.np_random)
        self._last_state = None
        return self._obs(), {"scenario": self._episode.scenario}

    def prepare_step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate the action; return the demand (N, 3), feed-forward (N, 3) and the
        controller configuration of the whole rollout."""
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        z = common.check_action(action, self.action_space.shape)
        self._gains = self.layout.from_normalized(z)
        self._pending = common.KernelState(self._episode)
        dem = self._episode.demand
        return dem, np.zeros_like(dem), common.make_config(self.layout, self._gains,
                                                           self.options, self.solver)

    def finish_step(self, fail: int):
        ep, st = self._episode, self._pending
        c = cost_from_sums(st.acc, ep.demand.shape[0] * self.solver.control_period,
                           ep.demand.shape[0], fail >= 0, self.weights)
        self._last_state = st
        info = {
            "gains": dict(zip(self.layout.names, (float(v) for v in self._gains),
                              strict=True)),
            "cost": c.total, "tracking_mm": c.tracking_mm, "sync_mm": c.sync_mm,
            "effort": c.effort, "chatter": c.chatter,
            "end_stop_fraction": c.end_stop_fraction, "failed": c.failed,
            "scenario": ep.scenario,
        }
        return self._obs(), float(-c.total), True, False, info

    @property
    def kernel_state(self) -> common.KernelState:
        """The kernel state the pending step runs on (for the native vector env)."""
        return self._pending

    def _view(self) -> tuple[np.ndarray, np.ndarray, str]:
        ep, st = self._episode, self._last_state
        if ep is None or st is None:
            return np.zeros(3), np.zeros(3), "GainTuning-v0"
        return common.positions(st.y), ep.demand[-1], "GainTuning-v0 (end of the rollout)"
