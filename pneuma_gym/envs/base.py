"""The base of every PneumaGym environment: common arguments, the kernel call, rendering.

A step is split in two halves around the compiled closed loop --
:meth:`PneumaEnv.prepare_step` (validate the action, say what to run) and
:meth:`PneumaEnv.finish_step` (observation, reward, flags, info) -- so that the native
vector env can run the kernels of all its sub-environments in one parallel call.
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

    # --- the two halves of a step ---------------------------------------------------
    @abstractmethod
    def prepare_step(self, action: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate the action; return the demand (n, 3), feed-forward (n, 3) and the
        controller configuration of what the kernel runs next."""

    @abstractmethod
    def finish_step(self, fail: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Observation, reward, terminated, truncated and info after the kernel ran."""

    @property
    @abstractmethod
    def kernel_state(self) -> common.KernelState:
        """The state the kernel continues from (updated in place by the kernel)."""

    @abstractmethod
    def _view(self) -> tuple[np.ndarray, np.ndarray, str]:
        """Leg positions (3,), leg demands (3,) m and a title for rendering."""

    def step(self, action):
        dem, ff, cfg = self.prepare_step(action)
        st, ep = self.kernel_state, self._episode
        pk = ep.packed
        fail = closed_loop(dem, ff, cfg, pk.cyl, pk.glob, pk.mass, pk.coupled, st.y, st.mode,
                           ep.noise_seed, self.solver.physics_dt, self.solver.substeps,
                           self.solver.method_id, self.solver.max_rate_dt, 0, self._no_rec,
                           st.acc, st.impact, st.cs)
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
