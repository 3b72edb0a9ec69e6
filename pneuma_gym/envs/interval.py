"""Base of the environments that decide every interval (gain scheduling, valve control)."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.config import Options
from pneuma_gym.cost import N_ACC, CostWeights
from pneuma_gym.envs import common
from pneuma_gym.envs.base import PneumaEnv
from pneuma_gym.envs.interval_math import INFO_KEYS, N_BASE_OBS, finish_rows, observe_rows
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization


class IntervalRows(common.KernelRows):
    """:class:`~pneuma_gym.envs.common.KernelRows` of the interval envs, plus per row: the
    error integrals ``integ`` (b, 3) m s, the action features of the observation
    ``features`` (b, F), the cost sums before the running interval ``acc_before``
    (b, N_ACC), and the kernel's inputs for one interval: ``window`` (b, ticks, 3) leg
    demands, m, gathered from ``demand`` for the batched call, and ``ff`` (b, ticks, 3)
    feed-forward commands."""

    def __init__(self, b: int, ticks: int, n_features: int) -> None:
        super().__init__(b)
        self.ticks = ticks
        self.integ = np.zeros((b, 3))
        self.features = np.zeros((b, n_features))
        self.acc_before = np.zeros((b, N_ACC))
        self.window = np.zeros((b, ticks, 3))
        self.ff = np.zeros((b, ticks, 3))
        self._offsets = np.arange(ticks)

    def interval_end(self, idx: common.Rows) -> np.ndarray:
        """(m,) tick at which the running interval of rows ``idx`` ends."""
        return np.minimum(self.tick[idx] + self.ticks, self.n_ticks[idx])

    def batch_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Gathers the demands of the next interval of every row into ``window``."""
        last = np.maximum(self.n_ticks - 1, 0)
        flat = (np.minimum(self.tick[:, None] + self._offsets, last[:, None])
                + (self.index * self.demand.shape[1])[:, None])
        np.take(self.demand.reshape(-1, 3), flat.ravel(), axis=0,
                out=self.window.reshape(-1, 3), mode="clip")  # indices are in range
        return self.window, self.ff

    def inputs(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row ``i`` of the next call; the demand is a view of the episode's table."""
        k0, n = self.tick[i], self.lengths[i]
        return self.demand[i, k0:k0 + n], self.ff[i, :n], self.cfg[i]


class IntervalEnv(PneumaEnv):
    """Runs the compiled closed loop for ``decision_interval_s`` per step.

    Subclasses define the action space, :meth:`_configure` (the controller configuration,
    feed-forward commands and action features for the next interval) and
    :meth:`_reset_features` (the action features at the start of an episode).
    """

    def __init__(self, scenario: common.ScenarioLike | Sequence[common.ScenarioLike],
                 plant: str | Path | PlantParams, randomization: DomainRandomization | None,
                 weights: CostWeights | None, solver: Solver | None,
                 decision_interval_s: float, render_mode: str | None,
                 n_action_features: int, options: Options | None = None) -> None:
        self._setup(scenario, plant, randomization, weights, solver, options, render_mode)
        ticks = decision_interval_s / self.solver.control_period
        if not (np.isfinite(ticks) and ticks >= 1 - 1e-9 and abs(ticks - round(ticks)) < 1e-6):
            raise ValueError(
                f"decision_interval_s = {decision_interval_s} must be a whole number (>= 1) "
                f"of control periods of {self.solver.control_period} s"
            )
        self.ticks = round(ticks)
        self._n_features = n_action_features
        self.observation_space = spaces.Box(-10.0, 10.0, (N_BASE_OBS + n_action_features,),
                                            dtype=np.float32)
        self._bind(self._make_rows(1), 0)

    # --- subclass hooks -------------------------------------------------------------
    @abstractmethod
    def _configure(self, rows: IntervalRows, idx: common.Rows, actions: np.ndarray) -> None:
        """Write ``rows.cfg``, ``rows.ff`` and ``rows.features`` of rows ``idx`` for
        the next interval, from clipped actions (m, *action shape)."""

    @abstractmethod
    def _reset_features(self) -> np.ndarray:
        """The action features (F,) at the start of an episode."""

    # --- rows -----------------------------------------------------------------------
    def _make_rows(self, b: int) -> IntervalRows:
        return IntervalRows(b, self.ticks, self._n_features)

    def _observe(self, rows: IntervalRows, idx: common.Rows) -> np.ndarray:
        """Observations (m, O) of rows ``idx`` at their current tick."""
        sel = rows.index[idx]
        obs = np.empty((sel.shape[0], *self.observation_space.shape), dtype=np.float32)
        observe_rows(sel, rows.tick, rows.n_ticks, rows.y, rows.demand, rows.integ, rows.gp,
                     rows.features, obs)
        return obs

    def _prepare_rows(self, rows: IntervalRows, idx: common.Rows, actions: np.ndarray) -> None:
        if (rows.failed[idx] | (rows.tick[idx] >= rows.n_ticks[idx])).any():
            raise RuntimeError("the episode has ended; call reset()")
        self._configure(rows, idx, common.check_actions(actions, self.action_space.shape))
        rows.lengths[:] = 0
        rows.lengths[idx] = rows.interval_end(idx) - rows.tick[idx]
        rows.acc_before[idx] = rows.acc[idx]

    def _finish_rows(self, rows: IntervalRows, idx: common.Rows) -> common.StepBatch:
        sel = rows.index[idx]
        m = sel.shape[0]
        reward, info = np.empty(m), np.empty((len(INFO_KEYS), m))
        terminated, truncated = np.empty(m, dtype=bool), np.empty(m, dtype=bool)
        w = self.weights
        weights = (float(w.tracking), float(w.sync), float(w.effort), float(w.chatter),
                   float(w.end_stop), float(w.failure_penalty))
        finish_rows(sel, self.ticks, rows.tick, rows.n_ticks, rows.fail, rows.failed, rows.acc,
                    rows.acc_before, rows.y, rows.demand, rows.integ, weights,
                    float(self.solver.control_period), reward, terminated, truncated, info)
        cols = dict(zip(INFO_KEYS, info, strict=True))
        t = cols.pop("t")
        return common.StepBatch(self._observe(rows, idx), reward, terminated, truncated,
                                {**cols, "failed": terminated.copy(), "t": t})

    # --- gymnasium API --------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._episode = self.source.draw(self.np_random)
        rows, i = self._rows, self._row
        rows.load(i, self._episode)
        rows.integ[i] = 0.0
        rows.features[i] = self._reset_features()
        return self._observe(rows, self._row_idx)[0], {"scenario": self._episode.scenario}

    def _view(self) -> tuple[np.ndarray, np.ndarray, str]:
        st, ep = self._state, self._episode
        if ep is None:
            return np.zeros(3), np.zeros(3), type(self).__name__
        r = ep.demand[min(st.tick, ep.demand.shape[0] - 1)]
        t = st.tick * self.solver.control_period
        return common.positions(st.y), r, f"{type(self).__name__}  t = {t:.2f} s"
