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

#: info key -> CostBreakdown field, in the order of the info dict
_COST_INFO = (("cost", "total"), ("tracking_mm", "tracking_mm"), ("sync_mm", "sync_mm"),
              ("effort", "effort"), ("chatter", "chatter"),
              ("end_stop_fraction", "end_stop_fraction"), ("failed", "failed"))


class TuningRows(common.KernelRows):
    """:class:`~pneuma_gym.envs.common.KernelRows` of GainTuning-v0, plus per row: the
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
        self._packer = common.ConfigPacker()
        self._bind(self._make_rows(1), 0)

    def _features(self, ep: common.Episode) -> np.ndarray:
        """The observation (20,) of an episode (fixed for the episode)."""
        return np.concatenate([
            common.plant_features(ep.params, self.source.base),
            common.scenario_features(ep.demand, ep.pose_demand, self.solver.control_period),
        ]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._episode = self.source.draw(self.np_random)
        rows, i = self._rows, self._row
        rows.load(i, self._episode)
        rows.obs[i] = self._features(self._episode)
        rows.stepped[i] = False
        return rows.obs[i].copy(), {"scenario": self._episode.scenario}

    # --- rows -----------------------------------------------------------------------
    def _make_rows(self, b: int) -> TuningRows:
        return TuningRows(b, self.layout.size)

    def _prepare_rows(self, rows: TuningRows, idx: common.Rows, actions: np.ndarray) -> None:
        """The whole rollout of rows ``idx`` with the gains of ``actions``, from the
        initial state."""
        z = common.check_actions(actions, self.action_space.shape)
        gains = self.layout.from_normalized(z)
        rows.gains[idx] = gains
        rows.restart(idx)
        rows.cfg[idx] = self._packer(self.layout, gains, self.options, self.solver)
        rows.lengths[:] = 0
        rows.lengths[idx] = rows.n_ticks[idx]

    def _finish_rows(self, rows: TuningRows, idx: common.Rows) -> common.StepBatch:
        sel = rows.index[idx]
        m = sel.shape[0]
        rows.stepped[sel] = True
        dt = self.solver.control_period
        costs = [cost_from_sums(rows.acc[i], rows.n_ticks[i] * dt, rows.n_ticks[i],
                                rows.fail[i] >= 0, self.weights) for i in sel.tolist()]
        names = self.layout.names
        info = {"gains": common.object_array(dict(zip(names, g, strict=True))
                                             for g in rows.gains[sel].tolist())}
        for key, field in _COST_INFO:
            info[key] = np.array([getattr(c, field) for c in costs])
        info["scenario"] = common.object_array(rows.scenario[i] for i in sel.tolist())
        return common.StepBatch(rows.obs[sel], -info["cost"], np.ones(m, dtype=bool),
                                np.zeros(m, dtype=bool), info)

    def _view(self) -> tuple[np.ndarray, np.ndarray, str]:
        ep = self._episode
        if ep is None or not self._rows.stepped[self._row]:
            return np.zeros(3), np.zeros(3), "GainTuning-v0"
        return (common.positions(self._state.y), ep.demand[-1],
                "GainTuning-v0 (end of the rollout)")
