"""``pneuma-tune bench``: every tuner and both controllers on the frozen benchmark protocol.

The plan (:mod:`tuning.bench_plan`) tunes each controller with each optimiser and seed on
the plan's ``train`` suite, at the largest budget, and reads the smaller budgets off the
run's history (equivalent for these optimisers, see :mod:`tuning.bench_plan`). Then:

1. the best gains of every run and budget, and the hand-tuned gains, are evaluated on the
   ``test`` suite (:func:`pneuma_gym.protocol.evaluate_suite`, one batched call per
   controller and layout);
2. the tuned controllers (CMA-ES, largest budget, every seed) run each test case
   (:func:`pneuma_gym.simulate`) for the per-family metrics;
3. the heterogeneity sweep tunes both controllers on plants whose branch scatter is a
   multiple of ``paper-rig``'s and measures the pairwise asynchrony on fresh sensor seeds.

Every study is a :func:`tuning.run.tune` run in its own folder under ``out``: a killed
benchmark resumes where it stopped (finished studies are reused, unfinished ones continue
from their journal), and ``dask_scheduler`` spreads every study's batches over a Dask
cluster with the same results. Tables and figures are written by :mod:`tuning.bench_report`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.params import preset, save
from pneuma_gym.protocol import evaluate_suite, get_suite
from pneuma_gym.rollout import Rollout, simulate
from tuning.bench_plan import BenchPlan, scattered_plant
from tuning.config import TuneConfig
from tuning.objective import DASK_TIMEOUT_S
from tuning.run import RunResult, tune
from tuning.search import Record

Progress = Callable[[int], None]

#: a demand level held at least this long counts as a step (a sampled sine does not)
STEP_HOLD_S = 0.5


@dataclass(frozen=True)
class RunKey:
    """One tuning study of the benchmark."""

    controller: str
    layout: str
    optimizer: str
    seed: int

    @property
    def folder(self) -> str:
        """Its run folder, relative to the benchmark's ``runs/``."""
        return f"{self.controller}-{self.layout}/{self.optimizer}-s{self.seed}"


@dataclass(frozen=True)
class TunedRun:
    """What one study found, per budget.

    Attributes
    ----------
    key : RunKey
    history : list of Record
        Every evaluation, in trial order.
    best_z : dict of int to numpy.ndarray
        Budget -> (G,) normalised gains of the best evaluation among the first ``budget``.
    best_train : dict of int to float
        Budget -> its train-suite J (the tuning objective).
    wall_s : dict of int to float
        Budget -> wall time until that evaluation was stored, s (from the study's trial
        timestamps; a resumed study's pause counts too).

    A study may hold fewer evaluations than the budget: an optimiser that converged
    (Nelder-Mead's simplex collapsing) stops by itself; its best then stays what it was.
    """

    key: RunKey
    history: list[Record]
    best_z: dict[int, np.ndarray]
    best_train: dict[int, float]
    wall_s: dict[int, float]

    def best_so_far(self) -> np.ndarray:
        """(n,) best train J after each evaluation."""
        return np.minimum.accumulate([r.cost for r in self.history])

    @property
    def n_evaluations(self) -> int:
        """Evaluations the study holds (the budget, unless the optimiser stopped early)."""
        return len(self.history)

    def evals_to(self, target: float) -> int | None:
        """Evaluations until the best train J is <= ``target`` (None: never)."""
        hit = np.flatnonzero(self.best_so_far() <= target)
        return int(hit[0]) + 1 if hit.size else None


def _tuned_run(key: RunKey, res: RunResult, budgets: tuple[int, ...]) -> TunedRun:
    hist = sorted(res.history, key=lambda r: r.number)
    stamps = np.array([r.completed_at or 0.0 for r in hist])
    best_z, best_train, wall = {}, {}, {}
    for b in budgets:
        n = min(b, len(hist))  # an optimiser that converged (Nelder-Mead) stops early
        best = min(hist[:n], key=lambda r: r.cost)
        best_z[b], best_train[b] = best.z, best.cost
        # the first batch's own time is not stamped: scale the stamped span up by n/(n-1)
        wall[b] = float((stamps[n - 1] - stamps[0]) * n / max(n - 1, 1))
    return TunedRun(key, hist, best_z, best_train, wall)


@dataclass
class TestScores:
    """Test-suite costs of one controller and layout.

    Attributes
    ----------
    case_ids : tuple of str
    hand : numpy.ndarray
        (n_cases,) J of the hand-tuned gains per test case.
    hand_train : float
        Train-suite J of the hand-tuned gains.
    tuned : dict
        (optimizer, budget) -> (n_seeds, n_cases) test J, seeds in plan order.
    failed : dict
        (optimizer, budget) -> (n_seeds, n_cases) True where a test rollout diverged.
    """

    case_ids: tuple[str, ...]
    hand: np.ndarray
    hand_train: float
    tuned: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)
    failed: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class FamilyRow:
    """Metrics of one controller's gains on the test cases of one family group (means
    over seeds and cases): J, tracking and sync errors in mm, the largest pairwise
    difference error in mm and the worst settling time in s (None: no step demands)."""

    controller: str
    gains: str
    group: str
    n: int
    cost: float
    tracking_mm: float
    sync_mm: float
    max_pair_diff_mm: float
    worst_settling_s: float | None


@dataclass(frozen=True)
class SweepPoint:
    """One controller at one scatter level: hand-tuned and tuned (mean over tuning seeds
    and evaluation sensor seeds) J and largest pairwise asynchrony (mm).

    ``tuned_async_runs_mm`` holds the tuned asynchrony of every run, mm, as a (tuning
    seeds, sensor seeds) matrix (tuple of tuples): the samples the report's confidence
    intervals resample (tuning seeds within each sensor seed); empty when not known.
    """

    controller: str
    level: float
    hand_cost: float
    hand_async_mm: float
    tuned_cost: float
    tuned_async_mm: float
    tuned_async_std_mm: float
    tuned_async_runs_mm: tuple[tuple[float, ...], ...] = ()


@dataclass
class BenchResult:
    """Everything :mod:`tuning.bench_report` tabulates."""

    plan: BenchPlan
    runs: dict[RunKey, TunedRun]
    tests: dict[tuple[str, str], TestScores]
    families: list[FamilyRow]
    sweep: list[SweepPoint]
    wall_s: float


def run_keys(plan: BenchPlan) -> list[RunKey]:
    """Every study of ``plan``: each controller x optimiser x seed in the shared layout,
    then the ``per_loop`` optimisers in the per-loop layout."""
    keys = [RunKey(c, "shared", o, s) for c in plan.controllers for o in plan.optimizers
            for s in plan.seeds]
    keys += [RunKey(c, "per-loop", o, s) for c in plan.controllers for o in plan.per_loop
             for s in plan.seeds]
    return keys


def _config(plan: BenchPlan, key: RunKey, out: Path, dask_scheduler: str,
            dask_timeout: float = DASK_TIMEOUT_S) -> TuneConfig:
    return TuneConfig(controller=key.controller, layout=key.layout, suite=plan.train,
                      optimizer=key.optimizer, budget=plan.max_budget, batch=plan.batch,
                      seed=key.seed, dask_scheduler=dask_scheduler,
                      dask_timeout=dask_timeout, progress=False,
                      out=str(out / "runs" / key.folder))


def tune_all(plan: BenchPlan, out: Path, dask_scheduler: str = "",
             progress: Progress | None = None, *, force: bool = False,
             dask_timeout: float = DASK_TIMEOUT_S,
             notify: Callable[[str], None] | None = None) -> dict[RunKey, TunedRun]:
    """Run (or reuse) every study of the plan; ``progress(n)`` after every batch.
    ``force``, ``dask_timeout`` and ``notify`` are :func:`tuning.run.tune`'s, for each
    study."""
    runs = {}
    for key in run_keys(plan):
        res = tune(_config(plan, key, out, dask_scheduler, dask_timeout), figures=False,
                   progress=(lambda n, _best: progress(n)) if progress else None,
                   force=force, notify=notify)
        runs[key] = _tuned_run(key, res, plan.budgets)
    return runs


def score_on_test(plan: BenchPlan, runs: dict[RunKey, TunedRun]) -> dict[tuple[str, str],
                                                                        TestScores]:
    """The hand-tuned and every run's best gains on the test suite, per controller and
    layout (one batched evaluation each)."""
    out = {}
    test = get_suite(plan.test)
    for controller in plan.controllers:
        for layout in ("shared", "per-loop"):
            keys = [k for k in runs if (k.controller, k.layout) == (controller, layout)]
            if not keys:
                continue
            gl = layout_for(controller, layout)
            hand = np.asarray(hand_tuned(controller).with_layout(layout).values)
            rows = [gl.to_normalized(hand)] + [runs[k].best_z[b] for k in keys
                                               for b in plan.budgets]
            ev = evaluate_suite(controller, np.array(rows), test, layout=layout,
                                normalized=True)
            hand_train = float(evaluate_suite(controller, hand, plan.train,
                                              layout=layout).cost[0])
            scores = TestScores(case_ids=ev.case_ids, hand=ev.per_case[0],
                                hand_train=hand_train)
            j = 1
            per: dict[tuple[str, int], list[tuple[int, np.ndarray, np.ndarray]]] = {}
            for k in keys:
                for b in plan.budgets:
                    per.setdefault((k.optimizer, b), []).append(
                        (plan.seeds.index(k.seed), ev.per_case[j], ev.failed[j]))
                    j += 1
            for method, items in per.items():
                items.sort(key=lambda t: t[0])
                scores.tuned[method] = np.array([c for _, c, _ in items])
                scores.failed[method] = np.array([f for _, _, f in items])
            out[(controller, layout)] = scores
    return out


def _worst_settling(ro: Rollout) -> float | None:
    """Worst settling time over the legs' step demands, s; None without steps."""
    from pneuma_gym import metrics

    times = []
    for c in range(3):
        windows = metrics.segment_steps(ro.t, ro.demand[:, c])
        held = [ro.t[min(i1, len(ro.t) - 1)] - ro.t[i0] for i0, i1 in windows[:-1]]
        if len(windows) > 1 and min(held) >= STEP_HOLD_S:  # a step demand, not a sine
            times += [s.settling_time_s
                      for s in metrics.step_metrics(ro.t, ro.x[:, c], ro.demand[:, c])]
    return max(times) if times else None


def _family_row(controller: str, gains: str, group: str, rollouts: list[Rollout]
                ) -> FamilyRow:
    settle = [s for s in (_worst_settling(ro) for ro in rollouts) if s is not None]
    return FamilyRow(
        controller=controller, gains=gains, group=group, n=len(rollouts),
        cost=float(np.mean([ro.cost.total for ro in rollouts])),
        tracking_mm=float(np.mean([ro.cost.tracking_mm for ro in rollouts])),
        sync_mm=float(np.mean([ro.cost.sync_mm for ro in rollouts])),
        max_pair_diff_mm=float(np.mean(
            [1e3 * np.max(np.abs(ro.pair_errors()["difference"])) for ro in rollouts])),
        worst_settling_s=float(np.mean(settle)) if settle else None)


def family_rows(plan: BenchPlan, runs: dict[RunKey, TunedRun]) -> list[FamilyRow]:
    """Per family group of the test suite: hand-tuned and CMA-ES-tuned (largest budget,
    every seed) controllers in the shared layout, from full rollouts."""
    from pneuma_gym.protocol import FAMILY_GROUPS

    test = get_suite(plan.test)
    cases = test.realize_all()
    order = ["heave", "single-cylinder", "differential"]

    def group_of(family: str) -> str:  # a suite file's own trajectories: their family
        return FAMILY_GROUPS.get(family, family)

    groups = sorted({group_of(c.family) for c in test.cases},
                    key=lambda g: (order.index(g) if g in order else len(order), g))
    rows = []
    for controller in plan.controllers:
        gl = layout_for(controller, "shared")
        gain_sets = {"hand-tuned": [hand_tuned(controller)]}
        tuned = [runs[RunKey(controller, "shared", "cmaes", s)].best_z[plan.max_budget]
                 for s in plan.seeds if RunKey(controller, "shared", "cmaes", s) in runs]
        gain_sets["cmaes"] = [GainSet(controller, "shared", tuple(gl.from_normalized(z)))
                              for z in tuned]
        for label, sets in gain_sets.items():
            for group in groups:
                rollouts = [simulate(gs, scenario=rc.scenario, plant=rc.plant,
                                     seed=rc.sensor_seed)
                            for gs in sets for case, rc in zip(test.cases, cases, strict=True)
                            if group_of(case.family) == group]
                rows.append(_family_row(controller, label, group, rollouts))
    return rows


def sweep(plan: BenchPlan, out: Path, dask_scheduler: str = "",
          progress: Progress | None = None, *, force: bool = False,
          dask_timeout: float = DASK_TIMEOUT_S,
          notify: Callable[[str], None] | None = None) -> list[SweepPoint]:
    """The heterogeneity sweep: for each scatter level and controller, tune with CMA-ES
    on the sweep scenario and plant, then measure hand-tuned and tuned gains on the same
    scenario with the plan's evaluation sensor seeds (``force``, ``dask_timeout``,
    ``notify``: as :func:`tune_all`)."""
    folder = out / "sweep"
    folder.mkdir(parents=True, exist_ok=True)
    scenario = _sweep_scenario(plan, out)
    if plan.scatter_duration_s is not None:
        Path(scenario).write_text(f'type = "named"\nscenario = "{plan.scatter_scenario}"\n'
                                  f"duration_s = {plan.scatter_duration_s}\n")
    base = preset("paper-rig")
    points = []
    for level in plan.scatter_levels:
        plant_file = _sweep_plant(out, level)
        save(scattered_plant(base, level), plant_file)
        for controller in plan.controllers:
            tuned = []
            for seed in plan.scatter_seeds:
                cfg = _sweep_config(plan, out, level, controller, seed, dask_scheduler,
                                    dask_timeout)
                res = tune(cfg, figures=False,
                           progress=(lambda n, _best: progress(n)) if progress else None,
                           force=force, notify=notify)
                tuned.append(res.best)
            hand = [simulate(hand_tuned(controller), scenario=scenario, plant=plant_file,
                             seed=s) for s in plan.scatter_eval_seeds]
            mine = [simulate(gs, scenario=scenario, plant=plant_file, seed=s)
                    for gs in tuned for s in plan.scatter_eval_seeds]

            def async_mm(ro: Rollout) -> float:
                return float(1e3 * np.max(np.abs(ro.pair_errors()["difference"])))

            points.append(SweepPoint(
                controller=controller, level=float(level),
                hand_cost=float(np.mean([ro.cost.total for ro in hand])),
                hand_async_mm=float(np.mean([async_mm(ro) for ro in hand])),
                tuned_cost=float(np.mean([ro.cost.total for ro in mine])),
                tuned_async_mm=float(np.mean([async_mm(ro) for ro in mine])),
                tuned_async_std_mm=float(np.std([async_mm(ro) for ro in mine])),
                tuned_async_runs_mm=tuple(
                    tuple(async_mm(ro) for ro in mine[i:i + len(plan.scatter_eval_seeds)])
                    for i in range(0, len(mine), len(plan.scatter_eval_seeds)))))
    return points


def _sweep_scenario(plan: BenchPlan, out: Path) -> str:
    """The sweep's scenario: its name, or the file that shortens it."""
    if plan.scatter_duration_s is None:
        return plan.scatter_scenario
    return str(out / "sweep" / "scenario.toml")


def _sweep_plant(out: Path, level: float) -> Path:
    return out / "sweep" / f"plant-scatter-{level:g}.toml"


def _sweep_config(plan: BenchPlan, out: Path, level: float, controller: str, seed: int,
                  dask_scheduler: str, dask_timeout: float = DASK_TIMEOUT_S) -> TuneConfig:
    return TuneConfig(controller=controller, scenarios=[_sweep_scenario(plan, out)],
                      plant=str(_sweep_plant(out, level)), optimizer="cmaes",
                      budget=plan.scatter_budget, batch=plan.batch, seed=seed,
                      dask_scheduler=dask_scheduler, dask_timeout=dask_timeout,
                      progress=False,
                      out=str(out / "sweep" / f"{controller}-scatter-{level:g}-s{seed}"))


def check_bench(plan: BenchPlan, out: Path, dask_scheduler: str = "", *,
                force: bool = False, dask_timeout: float = DASK_TIMEOUT_S) -> list[Path]:
    """The benchmark's folder and every study folder in it, checked before the first
    study runs: an ``out`` that holds another command's outputs or only files pneuma-tune
    does not write is refused (:func:`tuning.run_folder.check_folder_owner`, with or
    without ``force``); a study folder of the same settings is reused or resumed, one of
    other settings (a changed plan, or another command's run) is refused
    (:func:`tuning.run_folder.check_run_folder`) unless ``force``, with which each such
    study is moved into its folder's ``previous-<n>/`` when its turn comes, as
    ``pneuma-tune run --force`` does (nothing is deleted).

    Returns
    -------
    list of pathlib.Path
        The study folders that ``force`` will move aside (empty without ``force``).

    Raises
    ------
    ConfigError
        A bad ``dask_scheduler`` address or ``dask_timeout``, an ``out`` of other
        outputs, or (without ``force``) a study folder of other settings.
    """
    from tuning.run_folder import check_folder_owner, check_run_folder

    check_folder_owner(out, "bench")
    hint = "pneuma-tune bench with the plan that made it"
    configs = [_config(plan, key, out, dask_scheduler, dask_timeout)
               for key in run_keys(plan)]
    configs += [_sweep_config(plan, out, level, controller, seed, dask_scheduler,
                              dask_timeout)
                for level in plan.scatter_levels for controller in plan.controllers
                for seed in plan.scatter_seeds]
    return [check.run_dir for check in (check_run_folder(cfg, force, hint=hint)
                                         for cfg in configs) if check.action == "replace"]


def total_evaluations(plan: BenchPlan) -> int:
    """Evaluations of a benchmark run from scratch (for the progress bar)."""
    return (len(run_keys(plan)) * plan.max_budget
            + len(plan.scatter_levels) * len(plan.controllers) * len(plan.scatter_seeds)
            * plan.scatter_budget)


def run_bench(plan: BenchPlan, out: Path, dask_scheduler: str = "",
              progress: Progress | None = None, *, force: bool = False,
              dask_timeout: float = DASK_TIMEOUT_S,
              notify: Callable[[str], None] | None = None) -> BenchResult:
    """The whole benchmark of ``plan`` (resumable; see the module docstring).

    ``force`` moves each study folder of other settings aside before its study starts
    again (:func:`tuning.run.tune`); ``dask_timeout`` (s) is how long each batch waits in
    total for the Dask cluster before the benchmark stops (resumable); ``notify`` gets
    the studies' messages (what ``force`` moved where).
    """
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    kw = {"force": force, "dask_timeout": dask_timeout, "notify": notify}
    runs = tune_all(plan, out, dask_scheduler, progress, **kw)
    tests = score_on_test(plan, runs)
    families = family_rows(plan, runs)
    points = sweep(plan, out, dask_scheduler, progress, **kw)
    return BenchResult(plan=plan, runs=runs, tests=tests, families=families, sweep=points,
                       wall_s=time.perf_counter() - t0)


__all__ = ["BenchResult", "FamilyRow", "RunKey", "SweepPoint", "TestScores", "TunedRun",
           "check_bench", "run_bench", "run_keys", "total_evaluations"]
