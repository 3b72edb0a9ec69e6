"""Numerical robustness over the declared parameter ranges: random closed loops.

A *case* draws a plant anywhere in the declared valid ranges
(:func:`pneuma_gym.random_params.random_valid_params`), a controller with random gains
inside their bounds, and a library scenario cut short, and runs the closed loop. A
*numerical failure* is a run whose state leaves its physical bounds (a pressure outside
(0, 100 p_supply), NaN, a piston beyond its stroke): with every input valid, that is the
integrator's fault, never the user's. :func:`fuzz` runs many cases and collects the
failures; ``reliability/fuzz_plants.py`` is its command line, ``tests/test_plant_fuzz.py``
its reduced count in the test suite.

A plant with a time scale shorter than the default physics step can follow is run at a
finer step (:func:`~pneuma_gym.plant.integrator.solver_for`); each case records the
factor (``Case.refinement``), and a refusal (a ParameterError for a valid plant) is
counted as one, so that it cannot hide.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.errors import (
    ParameterError,
    ScenarioError,
    SimulationError,
    StepRefinedWarning,
)
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.random_params import perturbed_fields, random_valid_params
from pneuma_gym.rollout import simulate
from pneuma_gym.run_inputs import sample_demand
from pneuma_gym.scenarios import Scenario, get_scenario, list_scenarios


@dataclass
class Case:
    """One drawn closed loop: its index, the plant's differences from ``paper-rig``
    (dotted names), controller, physical gains and scenario name; ``error`` holds a
    numerical failure's message, ``rejected`` why it could not run (no scenario fits the
    stroke), ``refused`` the simulator's refusal of the plant (a ParameterError, which a
    valid plant must never get), ``refinement`` the whole factor its physics step was
    divided by (1: the default step), ``wall_s`` the run's wall time (s)."""

    index: int
    fields: dict[str, Any]
    controller: str
    gains: list[float]
    scenario: str
    error: str = ""
    rejected: str = ""
    refused: str = ""
    refinement: int = 1
    wall_s: float = 0.0


@dataclass
class FuzzReport:
    """The cases run (``n``), the failures, rejections and refusals among them, the
    refined cases (their index, factor and wall time), the ten slowest cases, the wall
    time (s) and the wall times (s) of all the cases that ran."""

    n: int = 0
    failures: list[Case] = field(default_factory=list)
    rejected: list[Case] = field(default_factory=list)
    refusals: list[Case] = field(default_factory=list)
    refined: list[tuple[int, int, float]] = field(default_factory=list)
    slowest: list[Case] = field(default_factory=list)
    wall_s: float = 0.0
    case_wall_s: list[float] = field(default_factory=list)

    @property
    def refused(self) -> int:
        """The number of cases the simulator refused (0 for valid plants)."""
        return len(self.refusals)


def _fitting_scenario(rng: np.random.Generator, params: PlantParams, duration: float,
                      solver: Solver) -> tuple[str, Scenario] | None:
    """A random library scenario cut to ``duration`` s whose demand fits the plant's stroke
    (the drawn one, else the next that fits); None if none does."""
    names = list_scenarios()
    first = int(rng.integers(len(names)))
    for k in range(len(names)):
        name = names[(first + k) % len(names)]
        scenario = get_scenario(name)
        scenario = scenario.with_overrides(duration_s=min(duration, scenario.duration_s))
        try:
            sample_demand(scenario, params, solver)
        except ScenarioError:
            continue
        return name, scenario
    return None


def run_case(index: int, seed: int, duration: float, solver: Solver | None = None) -> Case:
    """Draw case ``index`` of the stream ``seed`` and run it for ``duration`` s.

    The plant runs at the step :func:`~pneuma_gym.plant.integrator.solver_for` chooses
    (``Case.refinement``; its StepRefinedWarning is not shown); a ParameterError from the
    run is recorded in ``Case.refused``.
    """
    solver = solver or Solver()
    rng = np.random.default_rng([seed, index])
    params = random_valid_params(rng, control_period=solver.control_period)
    controller = str(rng.choice(["pid", "cooperative"]))
    layout = layout_for(controller)
    gains = layout.from_normalized(rng.uniform(-1.0, 1.0, layout.size))
    fit = _fitting_scenario(rng, params, duration, solver)
    case = Case(index, perturbed_fields(params), controller, gains.tolist(),
                fit[0] if fit else "")
    if fit is None:
        case.rejected = "no library scenario fits this stroke"
        return case
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StepRefinedWarning)
            ro = simulate(controller, gains, scenario=fit[1], plant=params, seed=index,
                          solver=solver, raise_on_failure=True)
        case.refinement = int(ro.info["step_refinement"])
    except SimulationError as err:
        case.error = str(err)
    except ParameterError as err:
        case.refused = str(err)
    case.wall_s = time.perf_counter() - t0
    return case


def fuzz(n: int, seed: int = 0, duration: float = 0.5, start: int = 0,
         progress: bool = False) -> FuzzReport:
    """Run cases ``start .. start + n - 1`` of the stream ``seed``, each for ``duration``
    s; the failures, the refusals, the refined cases and the ten slowest cases.
    Deterministic: the same arguments give the same cases (the wall times aside)."""
    report = FuzzReport()
    t0 = time.perf_counter()
    cases = range(start, start + n)
    if progress:
        from tqdm import tqdm

        cases = tqdm(cases, desc="plants", unit="plant")
    kept: list[Case] = []
    for i in cases:
        case = run_case(i, seed, duration)
        report.n += 1
        if case.error:
            report.failures.append(case)
        if case.rejected:
            report.rejected.append(case)
        if case.refused:
            report.refusals.append(case)
        if case.refinement > 1:
            report.refined.append((case.index, case.refinement, case.wall_s))
        if not (case.rejected or case.refused):
            report.case_wall_s.append(case.wall_s)
        kept = sorted([*kept, case], key=lambda c: -c.wall_s)[:10]
    report.slowest = kept
    report.wall_s = time.perf_counter() - t0
    return report


