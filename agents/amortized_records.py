"""The records of ``python -m agents.amortized``: the labelled contexts, a selected
supervised tuner and everything the report needs (shared by the runner
:mod:`agents.amortized` and the report :mod:`agents.amortized_report`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.amortized_plan import AmortizedPlan
from agents.benchmark_records import AgentRun, FixedBaseline
from agents.gain_tuner import GainTuner


@dataclass
class Labels:
    """The labelled contexts: observations (N, 20), families (N,), best actions (N, 4),
    their J and the fixed gains' J (N,), and each search's wall time and rollouts."""

    obs: np.ndarray
    families: list[str]
    actions: np.ndarray
    j: np.ndarray
    j_fixed: np.ndarray
    wall_s: np.ndarray
    evaluations: np.ndarray


@dataclass
class Supervised:
    """A supervised tuner selected on validation: the tuner, its validation score (IQM of
    J / fixed), every candidate's, and its test J (cases,)."""

    tuner: GainTuner
    val_score: float
    candidates: list[dict[str, float]]
    test_j: np.ndarray


@dataclass
class AmortizedResults:
    """Everything the report needs (test J per method: (runs, test cases))."""

    plan: AmortizedPlan
    fixed: FixedBaseline
    test_j: dict[str, np.ndarray]
    seconds_to_gains: dict[str, str]
    supervised: Supervised
    privileged: Supervised
    curve: list[dict[str, float]]
    labels: Labels
    test_search: Labels
    family_actions: dict[str, list[float]]
    runs: list[AgentRun]
    agents_report: Path
    wall_s: float
    command: str
    extra: dict[str, Any] = field(default_factory=dict)
