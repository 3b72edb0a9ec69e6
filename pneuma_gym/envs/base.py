"""The base of every PneumaGym environment: common arguments, the kernel call, rendering.

A step is split in two halves around the compiled closed loop -- prepare (validate the
actions, write the kernel's inputs) and finish (observations, rewards, flags, infos) --
and both work on rows of a :class:`~pneuma_gym.envs.common.KernelRows`, many at once. A
single env owns a one-row instance; the native vector env shares one among its
sub-environments and runs the kernels of all of them in one parallel call, with the same
code and so bit for bit the same results.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from pneuma_gym.controllers.config import Options
from pneuma_gym.cost import CostWeights
from pneuma_gym.envs import common
from pneuma_gym.envs.render import PlatformRenderer
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization
from pneuma_gym.rollout_kernel import N_REC_CL, closed_loop


class PneumaEnv(gym.Env, ABC):
    """Shared arguments and machinery; subclasses define spaces, observations, rewards."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"],
                                          "render_fps": 20}

    def _setup(self, scenario: common.ScenarioLike | Sequence[common.ScenarioLike],
               plant: str | Path | PlantParams, randomization: DomainRandomization | None,
               weights: CostWeights | None, solver: Solver | None,
               options: Options | None, render_mode: str | None) -> None:
        self.solver = solver or Solver()
        self.weights = weights or CostWeights()
        self.source = common.EpisodeSource(scenario, plant, randomization, self.solver,
                                           options)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of "
                             f"{self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._episode: common.Episode | None = None
        self._renderer: PlatformRenderer | None = None
        self._no_rec = np.zeros((0, N_REC_CL))

    # --- the two halves of a step, on rows ------------------------------------------
    @abstractmethod
    def _make_rows(self, b: int) -> common.KernelRows:
        """Empty storage for ``b`` episodes of this env."""

    def _bind(self, rows: common.KernelRows, i: int) -> None:
        """Keep this env's episode in row ``i`` of ``rows`` (the native vector env binds
        its sub-environments to the rows of one shared instance)."""
        self._rows, self._row = rows, i
        self._row_idx = slice(i, i + 1)
        self._state = rows.state(i)

    @abstractmethod
    def _prepare_rows(self, rows: common.KernelRows, idx: common.Rows,
                      actions: np.ndarray) -> None:
        """Validate ``actions`` (m, *action shape) of the episodes in rows ``idx``;
        write the inputs of the next kernel call (``rows.lengths`` 0 for the others)."""

    @abstractmethod
    def _finish_rows(self, rows: common.KernelRows, idx: common.Rows) -> common.StepBatch:
        """Observations, rewards, flags and infos of rows ``idx`` after the kernel ran."""

    # --- the two halves of a step, for this env --------------------------------------
    def prepare_step(self, action: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate the action; return the demand (n, 3), feed-forward (n, 3) and the
        controller configuration of what the kernel runs next."""
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        self._prepare_rows(self._rows, self._row_idx,
                           np.asarray(action, dtype=np.float64)[None])
        return self._rows.inputs(self._row)

    def finish_step(self, fail: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Observation, reward, terminated, truncated and info after the kernel ran."""
        self._rows.fail[self._row] = fail
        return self._finish_rows(self._rows, self._row_idx).row(0)

    @property
    def kernel_state(self) -> common.KernelState:
        """The state the kernel continues from (views, updated in place by the kernel)."""
        return self._state

    @abstractmethod
    def _view(self) -> tuple[np.ndarray, np.ndarray, str]:
        """Leg positions (3,), leg demands (3,) m and a title for rendering."""

    def step(self, action):
        dem, ff, cfg = self.prepare_step(action)
        st, ep, s = self._state, self._episode, self.solver
        pk = ep.packed
        fail = closed_loop(dem, ff, cfg, pk.cyl, pk.glob, pk.mass, pk.coupled, st.y, st.mode,
                           ep.noise_seed, s.physics_dt, s.substeps, s.method_id,
                           s.max_rate_dt, 0, self._no_rec, st.acc, st.impact, st.cs)
        out = self.finish_step(int(fail))
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        if self._renderer is None:
            self._renderer = PlatformRenderer(self.source.base, self.render_mode)
        return self._renderer.draw(*self._view())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
