"""The single PneumaGym environment: a one-row wrapper around a task.

:class:`PneumaEnv` keeps one episode in a one-row
:class:`~pneuma_gym.envs.rows.KernelRows` and runs its
:class:`~pneuma_gym.envs.task.Task`'s batched functions on that row; the native vector
env (:mod:`pneuma_gym.envs.vector`) runs the same functions on all its rows.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from pneuma_gym.cost import CostWeights
from pneuma_gym.envs.config import RENDER_MODES
from pneuma_gym.envs.episodes import Episode
from pneuma_gym.envs.render import PlatformRenderer
from pneuma_gym.envs.rows import KernelRows, KernelState, info_row, run_closed_loop
from pneuma_gym.envs.task import Task, action_array
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver

_ROW = slice(0, 1)
_ROW_INDEX = np.zeros(1, dtype=np.int64)


class PneumaEnv(gym.Env[np.ndarray, np.ndarray]):
    """One platform, one episode at a time, run by a :class:`~pneuma_gym.envs.task.Task`.

    The env keeps its episode in a one-row :class:`~pneuma_gym.envs.rows.KernelRows`,
    made at the first reset.

    Parameters
    ----------
    task : Task

    Attributes
    ----------
    task : Task
    observation_names : tuple of str
        One readable name per observation channel.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES),
                                          "render_fps": 20}

    def __init__(self, task: Task) -> None:
        self.task = task
        self.observation_space = task.observation_space
        self.action_space = task.action_space
        self.observation_names = task.observation_names
        self.render_mode = task.config.render_mode
        self._rows: KernelRows | None = None  # made at the first reset
        self._state: KernelState | None = None
        self._renderer: PlatformRenderer | None = None

    # --- what the task holds --------------------------------------------------------
    @property
    def solver(self) -> Solver:
        """The integrator settings the episode runs at: the env's solver, or for a plant
        too stiff for its step a finer one (``episode.solver``,
        :func:`~pneuma_gym.plant.integrator.solver_for`)."""
        return self.task.solver

    @property
    def weights(self) -> CostWeights:
        """The cost weights of the reward."""
        return self.task.weights

    @property
    def base_plant(self) -> PlantParams:
        """The nominal plant (randomised plants are drawn around it)."""
        return self.task.source.base

    @property
    def episode(self) -> Episode | None:
        """The running episode (None before the first reset)."""
        return None if self._rows is None else self._rows.episodes[0]

    @property
    def kernel_state(self) -> KernelState:
        """The state the kernel continues from (views, updated in place by the kernel).

        Raises
        ------
        RuntimeError
            Before the first reset.
        """
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state

    # --- gymnasium API --------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode.

        Parameters
        ----------
        seed : int or None
            Seeds ``np_random`` (Gymnasium's convention).
        options : dict or None
            ``{"case": EpisodeCase(...)}`` plays that episode, ``{"suite_case": i}`` case
            ``i`` of the env's ``suite`` (of a procedural suite: draw ``i``), instead of
            a draw from ``np_random``; None or ``{}`` draws.

        Returns
        -------
        obs : ndarray, float32
        info : dict
            ``"scenario"``: the scenario name.

        Raises
        ------
        ValueError
            An unknown option key (naming the valid ones), or an option the env cannot
            play. The env is then as it was before the call (episode, generator).
        TypeError
            Options that are not a dict, a case that is not an EpisodeCase.
        """
        before = self._np_random, self._np_random_seed
        super().reset(seed=seed)
        if self._rows is None:
            self._rows = self.task.make_rows(1)
            self._state = self._rows.state(0)
        try:
            obs, info = self.task.reset_rows(self._rows, _ROW_INDEX, [self.np_random],
                                             [options])
        except Exception:
            self._np_random, self._np_random_seed = before
            raise
        return obs[0], info_row(info, 0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Run the closed loop for one decision with ``action``.

        Parameters
        ----------
        action : array_like, shape ``action_space.shape``
            Real numbers (bool, int or float; a list too); out-of-range values are
            clipped to the box.

        Raises
        ------
        CommandError
            (a ValueError) NaN/inf in ``action``, a wrong shape or not real numbers
            (strings, complex numbers, None). The env's state is untouched: the episode
            goes on with the next valid action as if the bad one had not been sent.
        RuntimeError
            Before the first reset, or (GainScheduling, ValveControl) after the episode
            ended; GainTuning's one-step episode replays with the new gains instead.
        """
        rows = self._rows
        if rows is None:
            raise RuntimeError("call reset() before step()")
        a = action_array(action, self.action_space.shape)
        self.task.prepare(rows, _ROW, a[None])
        run_closed_loop(rows, self.task.solver)
        out = self.task.finish(rows, _ROW).row(0)
        if self.render_mode == "human":
            self.render()
        return out

    def render(self) -> np.ndarray | None:
        """The platform as an RGB array (H, W, 3) uint8 (``"rgb_array"``), or None after
        drawing it in a window (``"human"``; without a display, a warning once)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        if self._renderer is None:
            self._renderer = PlatformRenderer(self.task.source.base, self.render_mode)
        if self._rows is None:  # before the first reset: the platform at rest
            return self._renderer.draw(np.zeros(3), np.zeros(3), self.task.title)
        return self._renderer.draw(*self.task.view(self._rows, 0))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
