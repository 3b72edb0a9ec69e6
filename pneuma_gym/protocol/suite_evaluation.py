"""Gain vectors evaluated over a benchmark suite.

:func:`evaluate_suite` runs :func:`pneuma_gym.evaluation.evaluate` once per case, with the
case's scenario, its realised plant (``n_plants = 0``) and its sensor seed, so each of the
M x n_cases costs is the J that ``pneuma_gym.simulate`` gives for that gain vector and
case. The suite cost is the plain mean over cases: J is already a per-time mean, so every
case weighs the same whatever its duration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pneuma_gym.controllers.config import Options
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.cost import CostWeights
from pneuma_gym.evaluation import PARTS, evaluate
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.state import InitialState
from pneuma_gym.protocol.registry import get_suite
from pneuma_gym.protocol.suite import Suite


@dataclass(frozen=True)
class SuiteEvaluation:
    """Costs of M gain vectors on the cases of one suite.

    Attributes
    ----------
    suite : str
        The suite's name.
    case_ids : tuple of str
        The cases, in suite order (the columns below).
    gains : numpy.ndarray
        ``(M, G)`` physical gains.
    cost : numpy.ndarray
        ``(M,)`` J averaged over the cases.
    per_case : numpy.ndarray
        ``(M, n_cases)`` J per case.
    parts : dict of str to numpy.ndarray
        Each ``(M, n_cases)``: ``tracking_mm``, ``sync_mm`` (mm), ``effort``, ``chatter``,
        ``end_stop_fraction``.
    failed : numpy.ndarray
        ``(M, n_cases)`` bool, True where the rollout diverged.
    """

    suite: str
    case_ids: tuple[str, ...]
    gains: np.ndarray
    cost: np.ndarray
    per_case: np.ndarray
    parts: dict[str, np.ndarray]
    failed: np.ndarray

    @property
    def best(self) -> int:
        """Index of the lowest suite cost."""
        return int(np.argmin(self.cost))


def evaluate_suite(
    controller: str,
    gains: np.ndarray | Sequence[float] | GainSet,
    suite: str | Suite,
    *,
    layout: str = "shared",
    normalized: bool = False,
    options: Options | None = None,
    weights: CostWeights | None = None,
    solver: Solver | None = None,
    initial: InitialState | None = None,
    threads: int | None = None,
) -> SuiteEvaluation:
    """Evaluate gain vectors on every case of a suite.

    Parameters
    ----------
    controller
        ``"pid"`` or ``"cooperative"``.
    gains
        ``(M, G)`` or ``(G,)`` gains in ``layout`` order (physical, or in [-1, 1] with
        ``normalized``), or a :class:`~pneuma_gym.controllers.gains.GainSet`.
    suite
        A registered suite name (:func:`~pneuma_gym.protocol.registry.list_suites`) or a
        :class:`~pneuma_gym.protocol.suite.Suite`.
    layout, normalized, options, weights, solver, initial, threads
        As :func:`pneuma_gym.evaluation.evaluate`.

    Returns
    -------
    SuiteEvaluation
        Per-case costs, parts and failure flags, ``(M, n_cases)`` each, and the mean cost.

    Raises
    ------
    ParameterError
        Unknown suite, controller or layout, or gains of the wrong shape or range.
    """
    suite = get_suite(suite)
    columns = []
    for realized in suite.realize_all():
        columns.append(evaluate(
            controller, gains, scenario=realized.scenario, plant=realized.plant, n_plants=0,
            seed=realized.sensor_seed, layout=layout, normalized=normalized, options=options,
            weights=weights, solver=solver, initial=initial, threads=threads,
        ))
    per_case = np.column_stack([ev.per_plant[:, 0] for ev in columns])
    parts = {name: np.column_stack([ev.parts[name][:, 0] for ev in columns]) for name in PARTS}
    failed = np.column_stack([ev.failed[:, 0] for ev in columns])
    return SuiteEvaluation(suite=suite.name, case_ids=suite.case_ids, gains=columns[0].gains,
                           cost=per_case.mean(axis=1), per_case=per_case, parts=parts,
                           failed=failed)
