"""One tuning run: inputs checked, study, search, and the outputs in the run folder.

Outputs: ``config.toml`` (resolved settings), ``run_status.json`` (running, finished,
interrupted or stopped, with the counts), ``best_gains.json`` (physical units, loadable by
``pneuma_gym.simulate`` and the envs), ``history.csv`` (every trial), ``convergence.png``
(J vs evaluations, the hand-tuned J as a reference), ``best_rollout/*.png`` (the best gains
on the first scenario), ``tuned_vs_hand_tuned.png`` (both on the first scenario),
``pareto.csv``/``pareto.png`` for nsga2 (:mod:`tuning.figures`), and a printed summary.
Ctrl-C (or SIGTERM under ``pneuma-tune``, :mod:`tuning.interrupts`) during the search
writes the outputs of the finished trials, then raises :class:`RunInterrupted`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import optuna

from pneuma_gym import scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.cost import CostWeights
from pneuma_gym.params import PlantParams
from pneuma_gym.params import resolve as resolve_plant
from pneuma_gym.randomization import DomainRandomization
from pneuma_gym.rollout import Rollout, simulate
from pneuma_gym.scenarios import Scenario
from pneuma_gym.toml_files import check_output_dir
from tuning.config import ConfigError, TuneConfig, short_cases_label
from tuning.figures import plot_convergence, plot_tuned_vs_hand_tuned, write_pareto
from tuning.interrupts import cause
from tuning.objective import Objective
from tuning.run_folder import (
    check_run_folder,
    check_storage_free,
    make_room,
    read_status,
    write_status,
)
from tuning.search import Record, Search, open_study, records
from tuning.study_space import GainStudySpace


@dataclass(frozen=True)
class RunResult:
    """What a run found.

    ``best_cost`` is the study's objective (averaged over the scenarios and, with
    ``n_plants`` > 0, over the randomised plants); ``best_rollout`` and
    ``hand_tuned_rollout`` run the best and the hand-tuned gains on the nominal plant and
    the first scenario (or the first case of the suite), with the run's seed and solver,
    and ``hand_tuned_cost`` is the hand-tuned gains' J on the objective; all three are
    None for a run made with ``figures=False``. ``wall_s`` is this session's search time,
    s; ``compile_s`` the warm-up's before it (compiling the simulator the first time),
    not included in ``wall_s``.
    """

    run_dir: Path
    config: TuneConfig
    best: GainSet
    best_cost: float
    n_evaluations: int
    wall_s: float
    history: list[Record]
    best_rollout: Rollout | None = None
    hand_tuned_rollout: Rollout | None = None
    hand_tuned_cost: float | None = None
    compile_s: float = 0.0


def cost_weights(cfg: TuneConfig) -> CostWeights:
    """The cost weights of ``cfg`` (``--w-*``)."""
    return CostWeights(tracking=cfg.w_tracking, sync=cfg.w_sync, effort=cfg.w_effort,
                       chatter=cfg.w_chatter, end_stop=cfg.w_end_stop)


def hand_tuned_cost(cfg: TuneConfig) -> float:
    """J of the hand-tuned gains on the objective of ``cfg`` (the same scenarios, plants,
    seeds, weights and solver as every trial), evaluated locally and outside the study:
    the reference line of ``convergence.png`` and of the summary.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.

    Returns
    -------
    float
        The cost J.
    """
    from pneuma_gym.evaluation import evaluate

    gains = np.array(hand_tuned(cfg.controller).with_layout(cfg.layout).values)
    common = {"layout": cfg.layout, "weights": cost_weights(cfg), "solver": cfg.solver,
              "threads": cfg.workers or None}
    if cfg.suite:
        from pneuma_gym.protocol import evaluate_suite

        return float(evaluate_suite(cfg.controller, gains, cfg.suite, **common).cost[0])
    return float(evaluate(cfg.controller, gains, scenario=list(cfg.scenarios),
                          plant=cfg.plant, n_plants=cfg.n_plants, seed=cfg.seed,
                          randomization=DomainRandomization() if cfg.n_plants else None,
                          **common).cost[0])


def make_objective(cfg: TuneConfig) -> Objective:
    """The :class:`Objective` a run's configuration describes.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.

    Returns
    -------
    Objective
        Scenarios, plant, randomised plants, cost weights, solver, threads or Dask cluster
        of ``cfg``.
    """
    return Objective(
        controller=cfg.controller, layout=cfg.layout, scenarios=tuple(cfg.scenarios),
        plant=cfg.plant, n_plants=cfg.n_plants, seed=cfg.seed,
        weights=cost_weights(cfg),
        solver=cfg.solver,
        randomization=DomainRandomization() if cfg.n_plants else None,
        threads=cfg.workers or None, dask_scheduler=cfg.dask_scheduler or None,
        dask_timeout=cfg.dask_timeout, suite=cfg.suite)


def warm_start(cfg: TuneConfig) -> np.ndarray | None:
    """Normalised warm-start vector, or None.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.

    Returns
    -------
    numpy.ndarray or None
        (G,) normalised gains in [-1, 1] of the hand-tuned gains or of a gains JSON file
        (converted to ``cfg.layout``); None for ``--warm-start none``.

    Raises
    ------
    ConfigError
        If the JSON file does not exist or holds gains of another controller.
    """
    layout = layout_for(cfg.controller, cfg.layout)
    if cfg.warm_start == "none":
        return None
    if cfg.warm_start == "hand-tuned":
        gs = hand_tuned(cfg.controller).with_layout(cfg.layout)
    else:
        path = Path(cfg.warm_start)
        if not path.is_file():
            raise ConfigError(f"--warm-start {cfg.warm_start!r}: use 'hand-tuned', 'none' or "
                              "an existing gains JSON file")
        gs = GainSet.load(path)
        if gs.controller != cfg.controller:
            raise ConfigError(f"--warm-start {path} holds {gs.controller} gains, not "
                              f"{cfg.controller}")
        gs = gs.with_layout(cfg.layout)
    return layout.to_normalized(gs.values)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run's search, after the outputs of the finished trials were written.

    Attributes
    ----------
    run_dir : pathlib.Path
        The run folder.
    n_evaluations : int
        Finished evaluations in the study.
    budget : int
        The run's budget.
    written : tuple of str
        The files and folders written from them (empty if none had finished).
    """

    def __init__(self, run_dir: Path, n_evaluations: int, budget: int,
                 written: tuple[str, ...]) -> None:
        super().__init__(f"interrupted after {n_evaluations} of {budget} evaluations")
        self.run_dir, self.n_evaluations, self.budget = run_dir, n_evaluations, budget
        self.written = written


def check_inputs(cfg: TuneConfig) -> np.ndarray | None:
    """Resolve and check every input of ``cfg`` without writing anything.

    The warm start; the suite's cases, or the plant (packed for the run's solver, a
    refined step said here), the randomised plants drawn from it, and every scenario,
    sampled for the plant's stroke on the control grid (what the first evaluation would
    otherwise find after the run folder, ``config.toml`` and the study are written).

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.

    Returns
    -------
    numpy.ndarray or None
        The normalised warm start (see :func:`warm_start`).

    Raises
    ------
    ConfigError
        A bad warm start.
    ScenarioError, ParameterError
        An unknown or invalid scenario or plant, a demand beyond the stroke, a plant too
        stiff for a ``Solver(adaptive=False)``.
    """
    from pneuma_gym.plant.integrator import pack_for, solver_for
    from pneuma_gym.randomization import randomized_plants
    from pneuma_gym.run_inputs import sample_demand

    z0 = warm_start(cfg)
    solver = cfg.solver
    if cfg.suite:
        reference_case(cfg)
        return z0
    plant = resolve_plant(cfg.plant)
    solver_for([pack_for(p, solver)  # a refined step is said here, before the trials
                for p in randomized_plants(plant, cfg.n_plants, cfg.seed,
                                           DomainRandomization() if cfg.n_plants else None)],
               solver)
    for scenario in cfg.scenarios:
        sample_demand(scenarios.resolve(scenario), plant, solver)
    return z0


#: s after which a warm-up still running is announced as compiling
COMPILE_NOTICE_S = 1.0
COMPILE_MESSAGE = "compiling the simulator (once; cached afterwards) ..."


def warm_up(cfg: TuneConfig, notify: Callable[[str], None] | None = None) -> float:
    """Compile (or load from numba's cache) the closed loop before the search starts.

    One candidate (the hand-tuned gains) on the run's controller, layout, plant and
    solver, for ten control ticks: the kernels of the run's evaluations, compiled once
    and cached on disk afterwards (~40-60 s the first time, well under a second from the
    cache). If it is still running after :data:`COMPILE_NOTICE_S` s, ``notify`` gets
    :data:`COMPILE_MESSAGE`, and at the end how long it took. A run on a Dask cluster
    skips it (the workers compile their own).

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.
    notify : callable, optional
        Called with each message (the CLI prints to stderr).

    Returns
    -------
    float
        Wall time of the warm-up, s (0 when skipped); kept out of the run's tuning time.
    """
    if cfg.dask_scheduler:
        return 0.0
    import threading

    from pneuma_gym.evaluation import evaluate

    _, plant, _ = reference_case(cfg)
    tick = cfg.solver.control_period
    short = scenarios.get_scenario("paper-heave", duration_s=10 * tick)
    gains = hand_tuned(cfg.controller).with_layout(cfg.layout)
    said: list[bool] = []

    def announce() -> None:
        said.append(True)
        if notify is not None:
            notify(COMPILE_MESSAGE)

    timer = threading.Timer(COMPILE_NOTICE_S, announce)
    timer.daemon = True
    t0 = time.perf_counter()
    timer.start()
    try:
        evaluate(cfg.controller, np.array([gains.values]), layout=cfg.layout,
                 scenario=short, plant=plant, solver=cfg.solver,
                 threads=cfg.workers or None)
    finally:
        timer.cancel()
    took = time.perf_counter() - t0
    if said and notify is not None:
        notify(f"compiled in {took:.0f} s (not counted in the tuning time)")
    return took


def tune(cfg: TuneConfig, *, figures: bool = True,
         progress: Callable[[int, float], None] | None = None, force: bool = False,
         notify: Callable[[str], None] | None = None) -> RunResult:
    """Run (or resume) the study of ``cfg``; write the outputs; return the result.

    Every input is checked before anything is written (:func:`check_inputs`), then the run
    folder (:func:`tuning.run_folder.check_run_folder`: a folder of the same settings is
    resumed, one of other settings refused unless ``force``). The simulator is compiled
    by a warm-up evaluation (:func:`warm_up`) before the search, whose time is the run's
    ``wall_s``.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.
    figures : bool
        Simulate the best and hand-tuned gains on the reference case and, unless
        ``cfg.figures`` is False (``--no-figures``), write ``convergence.png``,
        ``best_rollout/``, ``tuned_vs_hand_tuned.png`` (and the Pareto files of nsga2);
        False writes only ``config.toml``, ``run_status.json``, ``best_gains.json`` and
        ``history.csv`` (the benchmark's many runs).
    progress : callable, optional
        Called after every evaluated batch with (evaluations in it, best J so far).
    force : bool
        If ``cfg.out`` holds a run of other settings, move its files into
        ``<out>/previous-<n>/`` and start a new study (default: refuse).
    notify : callable, optional
        Gets the run's messages (compiling, and what an interruption wrote).

    Returns
    -------
    RunResult
        Run folder, configuration, best gains (physical units) and their study cost,
        the number of evaluations in the study, this session's tuning time, the history
        and, with ``figures``, the reference rollouts and the hand-tuned gains' J.

    Raises
    ------
    ConfigError
        For a bad warm start or a run folder of other settings (before anything is
        written).
    ScenarioError, ParameterError
        For an unknown or invalid scenario or plant (before anything is written).
    ClusterError
        With ``cfg.dask_scheduler``: no scheduler with a worker for ``cfg.dask_timeout``
        s during a batch. The batch's trials are FAIL, the outputs of the finished trials
        are written, and running ``cfg`` again resumes the study.
    RunInterrupted
        Ctrl-C (KeyboardInterrupt) during the search: the outputs and figures of the
        finished trials are written first; running ``cfg`` again resumes the study.
    """
    z0 = check_inputs(cfg)  # a bad input fails before anything is written; so does an
    # --out in the way of a file, or of another run (ConfigError), and a --storage that
    # cannot be opened (ConfigError from open_study): config.toml is written after them
    run_dir = check_output_dir(cfg.out, "--out", ConfigError)
    folder = check_run_folder(cfg, force)
    suite = suite_record(cfg)
    if suite is not None and folder.action == "resume":
        check_suite_unchanged(cfg, run_dir)
    if folder.action == "replace":
        check_storage_free(cfg)
    moved = make_room(folder)
    if moved is not None and notify is not None:
        notify(f"--force: moved the files of the earlier run in {run_dir} to {moved}/")
    run_dir.mkdir(parents=True, exist_ok=True)
    objective = make_objective(cfg)
    study = open_study(cfg, run_dir)
    previous = read_status(run_dir)
    if previous is not None and previous.get("state") == "killed" and notify is not None:
        notify(f"the last process on {run_dir} (pid {previous.get('pid')}) is gone without "
               f"finishing (killed); resuming from {done_before(study, cfg)} finished "
               "evaluations")
    (run_dir / "config.toml").write_text(cfg.to_toml())
    if suite is not None and (folder.action != "resume" or not (run_dir / SUITE_FILE).exists()):
        (run_dir / SUITE_FILE).write_text(json.dumps(suite, indent=2) + "\n")
    extra = {} if suite is None else {"suite_fingerprint": suite["fingerprint"]}

    def status_file(state: str, **info: Any) -> None:
        write_status(run_dir, state, **info, **extra)

    # the resolved settings, for optuna's own tools (optuna-dashboard shows them)
    study.set_user_attr("config", dataclasses.asdict(cfg))
    status_file("running", budget=cfg.budget)
    bar = None
    try:
        compile_s = warm_up(cfg, notify)
    except BaseException as exc:
        objective.close()
        stop = ({"state": "interrupted", "signal": cause()}
                if isinstance(exc, KeyboardInterrupt) else {"state": "stopped"})
        status_file(**stop, budget=cfg.budget, evaluations=done_before(study, cfg),
                     error=f"while compiling: {type(exc).__name__}: {exc}")
        raise

    def on_batch(n: int, best: float) -> None:
        if bar is not None:
            bar.update(n)
            bar.set_postfix_str(f"best J {best:.4f} ({short_cases_label(cfg)})",
                                refresh=False)
        if progress is not None:
            progress(n, best)

    t0 = time.perf_counter()
    interrupted = False
    try:  # Ctrl-C or SIGTERM from here on writes what finished (opening the search too)
        search = Search(cfg, objective, study, z0, on_batch)
        if cfg.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.budget, initial=min(search.n_complete(), cfg.budget),
                       unit="eval", desc=f"{cfg.optimizer} {cfg.controller}",
                       dynamic_ncols=True)
        t0 = time.perf_counter()
        search.run()
    except KeyboardInterrupt:
        interrupted = True
    except BaseException as exc:
        # e.g. ClusterError: what finished is in the study; write its outputs too
        found = write_results(cfg, study, run_dir)
        status_file("stopped", budget=cfg.budget,
                     evaluations=len(found[0]) if found else 0,
                     error=f"{type(exc).__name__}: {exc}")
        raise
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    written: list[str] = []
    try:
        found = write_results(cfg, study, run_dir)
        if found is None:
            if interrupted:
                status_file("interrupted", budget=cfg.budget, evaluations=0, signal=cause())
                raise RunInterrupted(run_dir, 0, cfg.budget, ())
            raise ConfigError("the study holds no finished evaluation")
        hist, best, best_gains = found
        written = ["best_gains.json", "history.csv"]
        res = RunResult(run_dir, cfg, best_gains, best.cost, len(hist), wall, hist,
                        compile_s=compile_s)
        if figures:
            try:
                res = reference_rollouts(res, objective)
                if cfg.figures:
                    write_figures(res, objective)
            except KeyboardInterrupt:  # while drawing: the results are written already
                interrupted = True
            else:
                if cfg.figures:
                    written += ["convergence.png", "tuned_vs_hand_tuned.png",
                                "best_rollout/"]
                    if cfg.optimizer == "nsga2":
                        written += ["pareto.csv", "pareto.png"]
    except KeyboardInterrupt as exc:
        if isinstance(exc, RunInterrupted):
            raise
        # Ctrl-C or SIGTERM while the results were written: say so, not "running"
        status_file("interrupted", budget=cfg.budget,
                    evaluations=done_before(study, cfg), signal=cause())
        raise RunInterrupted(run_dir, done_before(study, cfg), cfg.budget,
                             tuple(written)) from None
    finally:
        objective.close()
    status = {"budget": cfg.budget, "evaluations": len(hist), "best_cost": best.cost,
              "best_trial": best.number, "session_tuning_s": round(wall, 3),
              "session_compile_s": round(compile_s, 3)}
    if interrupted:
        status_file("interrupted", **status, signal=cause())
        raise RunInterrupted(run_dir, len(hist), cfg.budget, tuple(written))
    status_file("finished", **status)
    return res


SUITE_FILE = "suite.json"
"""What a run on a suite file records of it: its fingerprint and the SHA-256 of each of
its files (:func:`pneuma_gym.protocol.suite_provenance`), written when the study starts."""


def suite_record(cfg: TuneConfig) -> dict[str, Any] | None:
    """:func:`pneuma_gym.protocol.suite_provenance` of the run's suite file (None unless
    ``cfg.suite`` names a suite file)."""
    from pneuma_gym import protocol

    if not protocol.is_suite_file(cfg.suite):
        return None
    return protocol.suite_provenance(cfg.suite)


def check_suite_unchanged(cfg: TuneConfig, run_dir: Path) -> None:
    """Refuse to resume a run whose suite file, or a file it names, has changed.

    Raises
    ------
    ConfigError
        Naming each changed file (nothing is written).
    """
    from pneuma_gym import protocol
    from pneuma_gym.errors import ParameterError

    path = run_dir / SUITE_FILE
    try:
        recorded = json.loads(path.read_text())
    except (OSError, ValueError):
        return  # a run made before suites were recorded: nothing to compare
    if not isinstance(recorded, dict):
        return
    try:
        protocol.check_unchanged(cfg.suite, recorded, f"the run in {run_dir} started")
    except ParameterError as exc:
        raise ConfigError(f"cannot resume {run_dir}: {exc}") from None


def done_before(study: optuna.Study, cfg: TuneConfig) -> int:
    """Finished evaluations in the study (for the status file)."""
    return len(records(study, layout_for(cfg.controller, cfg.layout).size,
                   GainStudySpace(layout_for(cfg.controller, cfg.layout))))


def reference_rollouts(res: RunResult, objective: Objective) -> RunResult:
    """The best and the hand-tuned gains on the reference case, and the hand-tuned gains'
    J on the objective: what the printed summary and the figures show.

    Parameters
    ----------
    res : RunResult
        The run, without its reference rollouts yet.
    objective : Objective
        Its objective (layout and solver); the hand-tuned gains' J on it is evaluated
        here, locally (:func:`hand_tuned_cost`).

    Returns
    -------
    RunResult
        ``res`` with ``best_rollout``, ``hand_tuned_rollout`` and ``hand_tuned_cost``.
    """
    cfg = res.config
    hand = hand_tuned(cfg.controller).with_layout(cfg.layout)
    scenario, plant, seed = reference_case(cfg)
    best_ro, hand_ro = (simulate(gains, scenario=scenario, plant=plant, seed=seed,
                                 solver=objective.solver) for gains in (res.best, hand))
    return dataclasses.replace(res, best_rollout=best_ro, hand_tuned_rollout=hand_ro,
                               hand_tuned_cost=hand_tuned_cost(cfg))


def write_figures(res: RunResult, objective: Objective) -> None:
    """Draw the figures of a run (see :mod:`tuning.figures`) into its folder.

    Parameters
    ----------
    res : RunResult
        The run with its reference rollouts (:func:`reference_rollouts`).
    objective : Objective
        Its objective (the gain layout of the Pareto files).
    """
    cfg, run_dir = res.config, res.run_dir
    assert res.best_rollout is not None and res.hand_tuned_rollout is not None
    plot_convergence(run_dir / "convergence.png", res.history, cfg, res.hand_tuned_cost)
    if cfg.optimizer == "nsga2":
        write_pareto(run_dir, res.history, objective.gain_layout)
    res.best_rollout.plot(run_dir / "best_rollout")
    plot_tuned_vs_hand_tuned(run_dir / "tuned_vs_hand_tuned.png", res.best_rollout,
                             res.hand_tuned_rollout, reference_label(cfg))


def write_results(cfg: TuneConfig, study: optuna.Study,
                  run_dir: Path) -> tuple[list[Record], Record, GainSet] | None:
    """Write ``best_gains.json`` and ``history.csv`` of the study's finished trials.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.
    study : optuna.Study
        The run's study.
    run_dir : pathlib.Path
        The run folder.

    Returns
    -------
    tuple or None
        (history in trial order, best record, best gains in physical units), or None
        (and nothing written) when no trial has finished.
    """
    layout = layout_for(cfg.controller, cfg.layout)
    hist = records(study, layout.size, GainStudySpace(layout))
    if not hist:
        return None
    best = min(hist, key=lambda r: r.cost)
    best_gains = GainSet(cfg.controller, cfg.layout,
                         tuple(float(v) for v in layout.from_normalized(best.z)))
    best_gains.save(run_dir / "best_gains.json")
    write_history(run_dir / "history.csv", hist, layout)
    return hist, best, best_gains


def reference_case(cfg: TuneConfig) -> tuple[Scenario, PlantParams, int]:
    """The case on which a run shows its best gains: the first scenario on the nominal
    plant with the run's seed, or the first case of ``cfg.suite``."""
    if cfg.suite:
        from pneuma_gym.protocol import get_suite

        case = get_suite(cfg.suite).realize(0)
        return case.scenario, case.plant, case.sensor_seed
    return scenarios.resolve(cfg.scenarios[0]), resolve_plant(cfg.plant), cfg.seed


def reference_label(cfg: TuneConfig) -> str:
    """What :func:`reference_case` is, in words (for summaries and titles)."""
    if cfg.suite:
        from pneuma_gym.protocol import get_suite

        return f"case {get_suite(cfg.suite).case_ids[0]} of suite {cfg.suite}"
    return f"nominal plant {cfg.plant}, scenario {cfg.scenarios[0]}, seed {cfg.seed}"


def search_time_s(hist: list[Record]) -> float:
    """A study's search time from its trials' timestamps, s: the span from the first to
    the last stored trial, scaled by n / (n - 1) for the first batch's own time (not
    stamped). Compilation (before the first batch) is not in it; pauses between
    sessions of a resumed study are.

    Parameters
    ----------
    hist : list of Record
        The evaluations, with ``completed_at``.

    Returns
    -------
    float
        Seconds (0 for fewer than two stamped trials).
    """
    stamps = sorted(r.completed_at for r in hist if r.completed_at is not None)
    n = len(stamps)
    return float((stamps[-1] - stamps[0]) * n / (n - 1)) if n > 1 else 0.0


def write_history(path: Path, hist: list[Record], layout) -> None:
    """Write every evaluation as one CSV row: trial, cost, failed, cost parts, physical gains.

    Parameters
    ----------
    path : pathlib.Path
        The CSV file (``history.csv``).
    hist : list of Record
        The evaluations, in trial order (not empty).
    layout : GainLayout
        Maps the normalised gains back to physical units (column names = gain names).
    """
    parts = sorted(hist[0].parts)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["trial", "cost", "failed", *parts, *layout.names])
        for r in hist:
            w.writerow([r.number, f"{r.cost:.9g}", int(r.failed),
                        *(f"{r.parts[p]:.9g}" for p in parts),
                        *(f"{g:.9g}" for g in layout.from_normalized(r.z))])
