"""One tuning run: study, search, and the outputs in the run folder.

Outputs: ``config.toml`` (resolved settings), ``best_gains.json`` (physical units, loadable
by ``pneuma_gym.simulate`` and the envs), ``history.csv`` (every trial), ``convergence.png``
(best cost vs evaluations), ``best_rollout/*.png`` (the best gains on the first scenario),
``pareto.csv``/``pareto.png`` for nsga2, and a printed summary.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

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
from tuning.config import ConfigError, TuneConfig
from tuning.objective import Objective
from tuning.search import Record, Search, open_study, records


@dataclass(frozen=True)
class RunResult:
    """What a run found.

    ``best_cost`` is the study's objective (averaged over the scenarios and, with
    ``n_plants`` > 0, over the randomised plants); ``best_rollout`` and
    ``hand_tuned_rollout`` run the best and the hand-tuned gains on the nominal plant and
    the first scenario (or the first case of the suite), with the run's seed and solver;
    they are None for a run made with ``figures=False``.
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
        weights=CostWeights(tracking=cfg.w_tracking, sync=cfg.w_sync, effort=cfg.w_effort,
                            chatter=cfg.w_chatter, end_stop=cfg.w_end_stop),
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


def tune(cfg: TuneConfig, *, figures: bool = True,
         progress: Callable[[int, float], None] | None = None) -> RunResult:
    """Run (or resume) the study of ``cfg``; write the outputs; return the result.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.
    figures : bool
        Write ``convergence.png``, ``best_rollout/`` (and the Pareto files of nsga2) and
        simulate the best and hand-tuned gains on the reference case; False writes only
        ``config.toml``, ``best_gains.json`` and ``history.csv`` (the benchmark's many
        runs).
    progress : callable, optional
        Called after every evaluated batch with (evaluations in it, best J so far).

    Returns
    -------
    RunResult
        Run folder, configuration, best gains (physical units) and their study cost,
        the number of evaluations in the study, this session's wall time, the history
        and, with ``figures``, the reference rollouts.

    Raises
    ------
    ConfigError
        For a bad warm start (before anything is written).
    ScenarioError, ParameterError
        For an unknown scenario or plant (before anything is written).
    ClusterError
        With ``cfg.dask_scheduler``: no scheduler with a worker for ``cfg.dask_timeout``
        s during a batch. The batch's trials are FAIL, the outputs of the finished trials
        are written, and running ``cfg`` again resumes the study.
    """
    z0 = warm_start(cfg)  # a bad input fails before anything is written:
    reference_case(cfg)   # the scenarios and the plant resolve (or raise)
    for scenario in cfg.scenarios[1:]:
        scenarios.resolve(scenario)
    # so does an --out in the way of a file (ConfigError), and a --storage that cannot be
    # opened (ConfigError from open_study): config.toml is written last
    run_dir = check_output_dir(cfg.out, "--out", ConfigError)
    run_dir.mkdir(parents=True, exist_ok=True)
    objective = make_objective(cfg)
    study = open_study(cfg, run_dir)
    (run_dir / "config.toml").write_text(cfg.to_toml())
    bar = None
    t0 = time.perf_counter()

    def on_batch(n: int, best: float) -> None:
        if bar is not None:
            bar.update(n)
            bar.set_postfix(best=f"{best:.4f}", refresh=False)
        if progress is not None:
            progress(n, best)

    search = Search(cfg, objective, study, z0, on_batch)
    done = search.n_complete()
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.budget, initial=min(done, cfg.budget), unit="eval",
                   desc=f"{cfg.optimizer} {cfg.controller}", dynamic_ncols=True)
    try:
        search.run()
    except Exception:
        # e.g. ClusterError: what finished is in the study; write its outputs too
        write_results(cfg, study, run_dir)
        raise
    finally:
        if bar is not None:
            bar.close()
        objective.close()
    wall = time.perf_counter() - t0
    found = write_results(cfg, study, run_dir)
    if found is None:
        raise ConfigError("the study holds no finished evaluation")
    hist, best, best_gains = found
    if not figures:
        return RunResult(run_dir, cfg, best_gains, best.cost, len(hist), wall, hist)
    plot_convergence(run_dir / "convergence.png", hist, cfg)
    if cfg.optimizer == "nsga2":
        write_pareto(run_dir, hist)
    scenario, plant, seed = reference_case(cfg)
    best_ro, hand_ro = (simulate(gains, scenario=scenario, plant=plant, seed=seed,
                                 solver=objective.solver)
                        for gains in (best_gains, hand_tuned(cfg.controller)
                                      .with_layout(cfg.layout)))
    best_ro.plot(run_dir / "best_rollout")
    return RunResult(run_dir, cfg, best_gains, best.cost, len(hist), wall, hist, best_ro,
                     hand_ro)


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
    hist = records(study, layout.size)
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


def cases_label(cfg: TuneConfig) -> str:
    """What the tuning objective averages over, in words."""
    if cfg.suite:
        return f"the cases of suite {cfg.suite}"
    return (f"{len(cfg.scenarios)} scenario(s)"
            + (f" x {cfg.n_plants} randomised plants" if cfg.n_plants else ", nominal plant"))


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


def plot_convergence(path: Path, hist: list[Record], cfg: TuneConfig) -> None:
    """Plot every evaluation's J and the best so far against the number of evaluations.

    Parameters
    ----------
    path : pathlib.Path
        PNG to write (``convergence.png``).
    hist : list of Record
        The evaluations, in trial order.
    cfg : TuneConfig
        The resolved run configuration.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    costs = np.array([r.cost for r in hist])
    fig = Figure(figsize=(7, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    ax.plot(np.arange(1, len(costs) + 1), costs, ".", ms=3, alpha=0.4, label="evaluation")
    ax.plot(np.arange(1, len(costs) + 1), np.minimum.accumulate(costs), "-", lw=2,
            label="best so far")
    finite = costs[costs < 1e3]
    if finite.size:
        ax.set_ylim(0.95 * finite.min(), np.percentile(finite, 95) * 1.05)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("cost J")
    ax.set_title(f"{cfg.optimizer}: {cfg.controller}/{cfg.layout} on "
                 + (cfg.suite if cfg.suite else f"{', '.join(cfg.scenarios)}, {cfg.plant}"))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def write_pareto(run_dir: Path, hist: list[Record]) -> None:
    """Write the tracking/synchronisation Pareto front of a two-objective run.

    Parameters
    ----------
    run_dir : pathlib.Path
        Folder that gets ``pareto.csv`` (the non-dominated finished evaluations) and
        ``pareto.png``.
    hist : list of Record
        The evaluations; failed ones are left out.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    pts = np.array([[r.parts["tracking_mm"], r.parts["sync_mm"]] for r in hist
                    if not r.failed])
    front = [i for i in range(len(pts))
             if not np.any(np.all(pts <= pts[i], axis=1) & np.any(pts < pts[i], axis=1))]
    with (run_dir / "pareto.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["tracking_mm", "sync_mm"])
        w.writerows(pts[sorted(front, key=lambda i: pts[i, 0])].tolist())
    fig = Figure(figsize=(6, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    ax.plot(pts[:, 0], pts[:, 1], ".", alpha=0.3, label="evaluations")
    fp = pts[sorted(front, key=lambda i: pts[i, 0])]
    ax.plot(fp[:, 0], fp[:, 1], "o-", color="tab:red", label="Pareto front")
    ax.set_xlabel("tracking error (mm)")
    ax.set_ylabel("pairwise difference error (mm)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run_dir / "pareto.png", dpi=100)
