"""What ``pneuma-tune bench`` runs: the plans ``quick`` and ``full``, and the scattered plants
of the heterogeneity sweep.

A plan names the suites (tuned on ``train``, reported on ``test``; see
``docs/benchmark-protocol.md``), the tuners and budgets, the seeds, the layouts, and the
heterogeneity sweep. Every optimiser of :mod:`tuning.search` is budget-independent (the
budget only stops it: CMA-ES, DE and Nelder-Mead take no budget-derived setting, the optuna
samplers ask trial by trial), so the best J after ``b`` evaluations of a run with the
largest budget is exactly what a run with budget ``b`` would find
(``tests/test_bench.py`` checks this for every optimiser). The plan therefore runs each
(controller, layout, optimiser, seed) once, at its largest budget, and reads the smaller
budgets off the run's history.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from pneuma_gym.errors import unknown_choice
from pneuma_gym.params import PlantParams
from tuning.config import OPTIMIZERS, ConfigError


@dataclass(frozen=True)
class BenchPlan:
    """Settings of one benchmark.

    Attributes
    ----------
    name : str
        ``quick`` or ``full``, or a suite file's stem.
    train, test : str
        Suites the tuners tune on and are reported on.
    controllers : tuple of str
        Controllers, each tuned by every optimiser.
    optimizers : tuple of str
        Tuners in the ``shared`` layout (hand-tuned is always reported beside them).
    per_loop : tuple of str
        Tuners also run in the ``per-loop`` layout.
    budgets : tuple of int
        Evaluation budgets reported, ascending; each run uses the largest.
    seeds : tuple of int
        Optimiser seeds (at least 5 for the statistics to mean anything).
    batch : int
        Candidates per evaluated batch.
    scatter_levels : tuple of float
        Heterogeneity sweep: multiples of ``paper-rig``'s branch scatter.
    scatter_scenario : str
        Scenario of the sweep (tuned on and evaluated on), a name or a TOML description.
    scatter_duration_s : float or None
        Shortens the sweep scenario (None: as registered).
    scatter_budget : int
        CMA-ES evaluations per sweep study.
    scatter_seeds : tuple of int
        Optimiser seeds of the sweep.
    scatter_eval_seeds : tuple of int
        Sensor-noise seeds the swept controllers are evaluated with (not those tuned on).
    """

    name: str
    train: str
    test: str
    controllers: tuple[str, ...] = ("pid", "cooperative")
    optimizers: tuple[str, ...] = OPTIMIZERS
    per_loop: tuple[str, ...] = ("cmaes", "tpe")
    budgets: tuple[int, ...] = (100, 300, 1000)
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    batch: int = 16
    scatter_levels: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 4.0)
    scatter_scenario: str = "paper-heave"
    scatter_duration_s: float | None = None
    scatter_budget: int = 300
    scatter_seeds: tuple[int, ...] = (0, 1, 2)
    scatter_eval_seeds: tuple[int, ...] = (25000, 25001, 25002, 25003, 25004)

    @property
    def max_budget(self) -> int:
        """The budget every run is made with."""
        return max(self.budgets)


PLANS: dict[str, BenchPlan] = {
    "full": BenchPlan(name="full", train="train-v0", test="test-v0"),
    "quick": BenchPlan(
        name="quick", train="train-v0-quick", test="test-v0-quick", budgets=(8, 24),
        seeds=(0, 1), batch=8, scatter_levels=(0.0, 1.0, 4.0), scatter_duration_s=4.0,
        scatter_budget=16, scatter_seeds=(0,), scatter_eval_seeds=(25000, 25001)),
}
"""The registered plans. ``full`` is the committed benchmark (``results/benchmark.md``);
``quick`` runs in the test suite (2 budgets, 2 seeds, tiny: the same code paths, no
statistics to quote)."""


#: the plan of a suite file (``--suite my-suite.toml``): every tuner, both controllers, 5
#: seeds, budgets 100 and 300, tuned and reported on the file's cases. No heterogeneity
#: sweep: it scatters paper-rig's branches, not the plant the suite names.
USER_PLAN = BenchPlan(name="user", train="", test="", budgets=(100, 300), scatter_levels=())


def user_plan(path: str) -> BenchPlan:
    """The plan of the suite file ``path``: :data:`USER_PLAN` tuned and reported on its
    cases (the same cases: an in-sample comparison of the tuners with the hand-tuned gains
    on the user's own trajectories and plant, as the report says).

    Raises
    ------
    ConfigError
        The file cannot be read as a suite (one line naming the file, the case and the
        field).
    """
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.protocol import get_suite

    try:
        get_suite(path)
    except ParameterError as exc:
        raise ConfigError(f"--suite {path}: {exc}") from None
    return dataclasses.replace(USER_PLAN, name=Path(path).stem, train=path, test=path)


def in_sample(plan: BenchPlan) -> bool:
    """Whether the plan reports on the cases it tunes on (a suite file's plan)."""
    return plan.train == plan.test


def get_plan(name: str) -> BenchPlan:
    """The plan called ``name`` (``quick`` or ``full``), or that of a suite file
    (:func:`user_plan`).

    Raises
    ------
    ConfigError
        Unknown name, with the valid ones; a suite file that cannot be read.
    """
    from pneuma_gym.protocol import is_suite_file

    if is_suite_file(name):
        return user_plan(name)
    if name not in PLANS:
        raise ConfigError(unknown_choice("--suite", name, tuple(PLANS)) +
                          "; or a suite file (.toml: docs/benchmark-protocol.md)")
    return PLANS[name]


#: valve-gain (flow area) scatter of the branches at scatter level 1. ``paper-rig`` has
#: none; valve-to-valve gain differences are a likely cause of the rig's asynchrony (see
#: results/paper_sanity.md), so the sweep adds an estimate of +-8 % (not a measurement).
VALVE_AREA_SCATTER = (1.00, 0.92, 1.08)


def scattered_plant(base: PlantParams, level: float) -> PlantParams:
    """``base`` with its branch scatter multiplied by ``level``.

    Scale factors are scattered in log space (``f ** level``: level 0 makes the branches
    identical, 2 squares each factor, and every factor stays positive), null offsets
    linearly (``level * offset``); the valve flow areas get :data:`VALVE_AREA_SCATTER`
    to the same power. Payloads are left as they are.

    Parameters
    ----------
    base
        The plant whose scatter is scaled, usually ``paper-rig``.
    level
        Multiple of the scatter, >= 0.

    Returns
    -------
    PlantParams
    """
    if not level >= 0.0:
        raise ConfigError(f"scatter level = {level} must be >= 0")
    branches = tuple(
        dataclasses.replace(
            b, friction_scale=b.friction_scale ** level,
            viscous_scale=b.viscous_scale ** level, null_offset=b.null_offset * level,
            dead_volume_scale=b.dead_volume_scale ** level,
            valve_area_scale=(b.valve_area_scale * area) ** level)
        for b, area in zip(base.branches, VALVE_AREA_SCATTER, strict=True))
    return dataclasses.replace(base, branches=branches)
