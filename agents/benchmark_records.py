"""The records of ``python -m agents.benchmark``: the fixed-gain baseline and one scored
training (shared by the runner :mod:`agents.benchmark` and the report
:mod:`agents.benchmark_report`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pneuma_gym.controllers.gains import GainSet


@dataclass(frozen=True)
class FixedBaseline:
    """The CMA-ES-tuned fixed gains of the plan.

    Attributes
    ----------
    gains : tuple of GainSet
        One per CMA-ES seed.
    val_j : ndarray, shape (seeds, val cases)
    test_j : ndarray, shape (seeds, test cases)
    selected : int
        Index of the seed with the lowest mean validation J: the agents' base gains.
    path : Path
        ``best_gains.json`` of the selected seed.
    hand_test_j : ndarray, shape (test cases,)
        The hand-tuned gains on the test suite.
    labels : tuple of str
        One per study, e.g. ``"cmaes-s4 on train-v0"``.
    """

    gains: tuple[GainSet, ...]
    val_j: np.ndarray
    test_j: np.ndarray
    selected: int
    path: Path
    hand_test_j: np.ndarray
    labels: tuple[str, ...] = ()

    @property
    def selected_label(self) -> str:
        """The label of the selected study."""
        return self.labels[self.selected] if self.labels else f"study {self.selected}"


@dataclass(frozen=True)
class AgentRun:
    """One finished training, scored on the test suite."""

    task: str
    algo: str
    seed: int
    run_dir: Path
    test_j: np.ndarray          # (test cases,)
    timesteps: int
    wall_s: float
    curve: np.ndarray           # (points, 1 + val cases): timesteps, per-case val J
