"""Base of the environments that decide every interval (gain scheduling, valve control)."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.config import Options
from pneuma_gym.cost import A_TIME, CostWeights, cost_from_sums
from pneuma_gym.envs import common
from pneuma_gym.envs.base import PneumaEnv
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization

N_BASE_OBS = 27


class IntervalEnv(PneumaEnv):
    """Runs the compiled closed loop for ``decision_interval_s`` per step.

    Subclasses define the action space and :meth:`_configure` (the controller
    configuration and feed-forward commands for the next interval) and
    :meth:`_action_features` (the part of the observation that echoes the action).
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
        self.observation_space = spaces.Box(-10.0, 10.0, (N_BASE_OBS + n_action_features,),
                                            dtype=np.float32)
        self._state: common.KernelState | None = None
        self._integ = np.zeros(3)

    # --- subclass hooks -------------------------------------------------------------
    @abstractmethod
    def _configure(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cfg, feedforward (3,)) for the next interval."""

    @abstractmethod
    def _action_features(self) -> np.ndarray:
        """The normalised action (gains or commands) echoed in the observation."""

    def _on_reset(self) -> None:
        """Reset the subclass's per-episode state (before the first observation)."""

    # --- gymnasium API --------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        assert self._state is not None and self._episode is not None
        return common.interval_features(self._state, self._episode, self._state.tick,
                                        self._integ, self._action_features())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._episode = self.source.draw(self.np_random)
        self._state = common.KernelState(self._episode)
        self._integ = np.zeros(3)
        self._on_reset()
        return self._obs(), {"scenario": self._episode.scenario}

    def prepare_step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate the action; return the demand slice (n, 3), feed-forward (n, 3) and
        controller configuration of the next interval."""
        if self._episode is None or self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._state.failed or self._state.tick >= self._episode.demand.shape[0]:
            raise RuntimeError("the episode has ended; call reset()")
        a = common.check_action(action, self.action_space.shape)
        cfg, ff = self._configure(a)
        k0 = self._state.tick
        k1 = min(k0 + self.ticks, self._episode.demand.shape[0])
        dem = self._episode.demand[k0:k1]
        self._acc_before = self._state.acc.copy()
        return dem, np.ascontiguousarray(np.broadcast_to(ff, dem.shape)), cfg

    def finish_step(self, fail: int):
        """Observation, reward, terminated, truncated and info after the kernel ran."""
        ep, st = self._episode, self._state
        k0 = st.tick
        k1 = min(k0 + self.ticks, ep.demand.shape[0])
        st.tick = k1
        delta = st.acc - self._acc_before
        dt_int = delta[A_TIME]
        c = cost_from_sums(delta, dt_int, k1 - k0, False, self.weights)
        x = common.positions(st.y)
        self._integ += (ep.demand[k1 - 1] - x) * dt_int
        terminated = fail >= 0
        if terminated:
            st.failed = True
            reward = -self.weights.failure_penalty
        else:
            reward = -c.total
        truncated = bool(not terminated and k1 >= ep.demand.shape[0])
        info = {"cost": c.total, "tracking_mm": c.tracking_mm, "sync_mm": c.sync_mm,
                "chatter": c.chatter, "end_stop_fraction": c.end_stop_fraction,
                "failed": terminated, "t": k1 * self.solver.control_period}
        return self._obs(), float(reward), bool(terminated), truncated, info

    @property
    def kernel_state(self) -> common.KernelState:
        """The kernel state of the running episode (for the native vector env)."""
        return self._state

    def _view(self) -> tuple[np.ndarray, np.ndarray, str]:
        st, ep = self._state, self._episode
        if st is None or ep is None:
            return np.zeros(3), np.zeros(3), type(self).__name__
        r = ep.demand[min(st.tick, ep.demand.shape[0] - 1)]
        t = st.tick * self.solver.control_period
        return common.positions(st.y), r, f"{type(self).__name__}  t = {t:.2f} s"
