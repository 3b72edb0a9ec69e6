"""``pneuma-tune fit``: identify plant parameters from measured logs.

The method (``docs/fitting.md``):

1. every log is checked and mapped onto its replay (:mod:`pneuma_gym.fitting.replay`)
   before anything is written;
2. a global search (CMA-ES by default) over the scaled parameters z in [-1, 1]^P replays
   the logs on batches of candidate plants (with ``Solver.fast()``), in parallel on all
   cores or on a Dask cluster, and keeps every replay in an optuna study (journal,
   resume, as ``run``); its first replay is the start plant;
3. scipy's ``least_squares`` polishes the better of the search's best and the start plant
   on the residual vector (its Jacobian a linear fit of the residuals around the point,
   see :mod:`pneuma_gym.fitting.statistics`), keeping its start unless it improves: no
   fit ends worse than its start;
4. confidence intervals (a profile interval for a parameter correlated beyond the limit),
   correlations, RMS residuals per log and channel, and the same for the validation
   logs;
5. the parameters left out of the fit, probed one at a time at the fitted plant
   (:func:`unfitted_sensitivity`); then ``fitted_plant.toml``, ``fit_report.md``,
   ``fit_summary.json`` and figures in the output folder.

From Python (a log file, or a :class:`~pneuma_gym.fitting.logs.RigLog`)::

    from tuning.fit import fit
    res = fit(["rig.csv"], "branches[*].null_offset", out="runs/fit")
    res.values, res.plant, res.confidence.identifiable
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna

from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.errors import LogError, ParameterError, ScenarioError
from pneuma_gym.fitting.logs import RigLog, read_log
from pneuma_gym.fitting.parameters import ParameterSpace, declared_names, parameter_space
from pneuma_gym.fitting.replay import FitProblem, ReplaySettings, prepare_log
from pneuma_gym.fitting.statistics import (
    VALLEY_JACOBIAN_STEP,
    Confidence,
    Profile,
    confidence,
    jitter_points,
    principal_probes,
    profile,
    regression_jacobian,
    regression_points,
    valley_paths,
)
from pneuma_gym.params import PlantParams
from pneuma_gym.params import resolve as resolve_plant
from pneuma_gym.toml_files import check_output_dir, read_toml
from tuning.config import ConfigError
from tuning.fit_config import FitConfig, differing_settings
from tuning.fit_result import FitResult, LogFit, Suggestion
from tuning.objective import DASK_TIMEOUT_S, BatchResult, DaskBatches
from tuning.search import Search, open_study, records

#: Files a fit writes into its folder (besides the figures folder ``figures/``).
OUTPUTS = ("fitted_plant.toml", "fit_report.md", "fit_summary.json", "fit_config.toml",
           "study.journal")
#: Most residual evaluations of the least-squares polish (each Jacobian costs 2P more).
POLISH_EVALUATIONS = 24
#: Distance in z (each coordinate +-) of the points of the polish's Jacobian, and the
#: scale of its first trust region.
JACOBIAN_POLISH_STEP = 1e-3


@dataclass(frozen=True)
class FitStudySpace:
    """Trials of a fit hold the physical parameters by their dotted names, each with its
    bounds and scale (what optuna-dashboard and ``optuna.visualization`` show)."""

    space: ParameterSpace

    def distributions(self) -> dict[str, optuna.distributions.BaseDistribution]:
        """Dotted name -> FloatDistribution(low, high, log)."""
        return {p.name: optuna.distributions.FloatDistribution(p.low, p.high, log=p.log)
                for p in self.space.parameters}

    def to_params(self, z: np.ndarray) -> dict[str, float]:
        """Dotted name -> physical value of z (P,), inside its bounds."""
        values = self.space.values(z)
        return {p.name: float(min(max(v, p.low), p.high))
                for p, v in zip(self.space.parameters, values, strict=True)}

    def from_params(self, params: dict[str, float]) -> np.ndarray:
        """z (P,) of a trial's physical values."""
        return self.space.z([params[n] for n in self.space.names])


def _fit_chunk(problem: FitProblem, z: np.ndarray) -> BatchResult:
    """Costs of candidates z (B, P) of a fit; runs locally and on Dask workers alike."""
    ev = problem.evaluate(z)
    return BatchResult(cost=ev.cost, parts=ev.parts, failed=ev.failed)


@dataclass
class FitObjective(DaskBatches):
    """Replay costs of candidate plants z (B, P), in this process or on Dask."""

    problem: FitProblem
    dask_scheduler: str | None = None
    dask_timeout: float = DASK_TIMEOUT_S
    _client: Any = field(default=None, init=False, repr=False)

    @property
    def size(self) -> int:
        """P, the number of fitted parameters."""
        return self.problem.space.size

    def _local(self, z: np.ndarray) -> BatchResult:
        return _fit_chunk(self.problem, z)

    def _remote_call(self, chunk: np.ndarray) -> tuple[Callable[..., BatchResult], tuple]:
        return _fit_chunk, (self.problem, chunk)


# --- inputs ------------------------------------------------------------------------------
def position_sigma(params: PlantParams) -> float:
    """Noise level of the position sensor, m: its noise and its quantisation step
    (uniform, step^2 / 12) together."""
    s = params.sensors
    return float(np.sqrt(s.position_noise**2 + s.position_resolution**2 / 12.0))


def _settings(cfg: FitConfig, base: PlantParams) -> ReplaySettings:
    gains = None
    if cfg.gains:
        path = Path(cfg.gains)
        if not path.is_file():
            raise ConfigError(f"--gains {cfg.gains!r} is not a file: give the gains JSON of "
                              "the controller that ran on the rig")
        gains = GainSet.load(path)
    sigma_x = cfg.position_sigma or position_sigma(base)
    sigma_p = cfg.pressure_sigma or base.sensors.pressure_noise
    if sigma_x <= 0.0:
        raise ConfigError("the start plant's position sensor has no noise: give "
                          "--position-sigma (m), the noise level of the logged positions")
    if sigma_p <= 0.0 and any(c != "x" for c in cfg.channels):
        raise ConfigError("the start plant's pressure sensor has no noise: give "
                          "--pressure-sigma (Pa) for the pressure channels")
    return ReplaySettings(mode=cfg.mode, segment_s=cfg.segment_s if cfg.mode == "open-loop"
                          else 0.0, gains=gains, control_period=cfg.control_period,
                          scenario=cfg.scenario or None, channels=tuple(cfg.channels),
                          position_sigma=sigma_x, pressure_sigma=sigma_p or 1.0)


def _read(items: Sequence[str | Path | RigLog]) -> list[RigLog]:
    return [item if isinstance(item, RigLog) else read_log(item) for item in items]


@dataclass(frozen=True)
class _Inputs:
    base: PlantParams
    space: ParameterSpace
    settings: ReplaySettings
    problem: FitProblem
    search: FitProblem
    validation: FitProblem | None


def prepare(cfg: FitConfig, logs: Sequence[RigLog] | None = None,
            validate: Sequence[RigLog] | None = None) -> _Inputs:
    """Resolve and check every input of a fit (nothing is written).

    Raises
    ------
    ConfigError, ParameterError, LogError, ScenarioError
        A bad setting, plant, parameter name or bound, log, gains file or scenario.
    """
    base = resolve_plant(cfg.plant)
    space = parameter_space(base, cfg.param_names(), cfg.bound_pairs())
    settings = _settings(cfg, base)
    fit_logs = list(logs) if logs is not None else _read(cfg.log)
    val_logs = list(validate) if validate is not None else _read(cfg.validate)
    names = [lg.name for lg in fit_logs + val_logs]
    dup = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if dup is not None:
        raise ConfigError(f"two logs are named {dup!r}: give the files distinct names (the "
                          "report names logs by their file stem)")
    threads = cfg.workers or None
    problem = FitProblem(space, tuple(prepare_log(lg, settings, base) for lg in fit_logs),
                         settings, threads=threads)
    validation = (FitProblem(space, tuple(prepare_log(lg, settings, base)
                                          for lg in val_logs), settings, threads=threads)
                  if val_logs else None)
    fast = dataclasses.replace(settings, fast=True)
    search = FitProblem(space, tuple(prepare_log(lg, fast, base) for lg in fit_logs), fast,
                        threads=threads)
    return _Inputs(base, space, settings, problem, search, validation)


def _check_run_dir(cfg: FitConfig, run_dir: Path) -> Path | None:
    """Refuse a folder that holds another command's outputs or only unrelated files
    (:func:`tuning.run_folder.check_folder_owner`, with or without --force), or a fit of
    other settings unless --force, which moves the earlier fit's files into
    ``previous-<n>/`` (nothing is deleted); a folder of the same settings resumes.
    Returns the folder the files went to, or None."""
    import os

    from tuning.run_folder import check_folder_owner, previous_folder

    check_output_dir(run_dir, "--out", ConfigError)
    check_folder_owner(run_dir, "fit")
    stored = run_dir / "fit_config.toml"
    present = [n for n in (*OUTPUTS, "figures") if (run_dir / n).exists()]
    if not present:
        return None
    old = read_toml(stored, "fit config", ConfigError) if stored.exists() else None
    if old is None:
        problem = (f"holds {', '.join(present)} but no fit_config.toml, so which settings "
                   "made them is unknown")
    else:
        diff = differing_settings(old, cfg)
        if not diff:
            return None
        problem = f"holds a fit of other settings ({'; '.join(diff)})"
    if not cfg.force:
        raise ConfigError(f"--out {str(run_dir)!r} {problem}; choose another --out, or give "
                          "--force to move it into previous-<n>/ and start over")
    target = previous_folder(run_dir)
    target.mkdir()
    for name in present:
        os.replace(run_dir / name, target / name)
    return target


# --- the search, the polish and the intervals --------------------------------------------
def _polish(problem: FitProblem, z0: np.ndarray, cost0: float,
            seen: list[tuple[np.ndarray, float]]) -> tuple[np.ndarray, float, bool]:
    """scipy least_squares (trust region) from z0 on the residual vector, with a regression
    Jacobian (:func:`~pneuma_gym.fitting.statistics.regression_jacobian`, 2P points
    JACOBIAN_POLISH_STEP around the point). It works on the step from z0, scaled by
    JACOBIAN_POLISH_STEP, so that its first trust region is that small: the cost is a
    narrow valley with cliffs (a leg that sticks in another segment) a few 1e-3 apart, and
    a first step of the size of z itself would spend the evaluations on shrinking the
    region. Returns the better of (z0, cost0) and its result, and whether it improved."""
    from scipy.optimize import least_squares

    cache: dict[bytes, np.ndarray] = {}

    def fun(dz: np.ndarray) -> np.ndarray:
        key = np.asarray(dz, dtype=float).tobytes()
        if key not in cache:
            z = z0 + dz
            r, failed = problem.residuals(z[None])
            cache[key] = r[0]
            seen.append((z, float(problem.penalty if failed[0] else np.mean(r[0] ** 2))))
        return cache[key]

    def jac(dz: np.ndarray) -> np.ndarray:
        z = z0 + dz
        points = regression_points(z, JACOBIAN_POLISH_STEP, 2 * problem.space.size,
                                   seed=len(seen))
        r, failed = problem.residuals(points)
        seen.extend((pt, float(problem.penalty if f else np.mean(ri ** 2)))
                    for pt, ri, f in zip(points, r, failed, strict=True))
        return regression_jacobian(z, points, fun(dz), r)

    res = least_squares(fun, np.zeros_like(z0), jac=jac, bounds=(-1.0 - z0, 1.0 - z0),
                        x_scale=np.full_like(z0, JACOBIAN_POLISH_STEP), method="trf",
                        max_nfev=POLISH_EVALUATIONS)
    cost = float(np.mean(fun(res.x) ** 2))
    if cost < cost0:
        return np.clip(z0 + res.x, -1.0, 1.0), cost, True
    return z0, cost0, False


def _confidence(problem: FitProblem, z: np.ndarray,
                seen: list[tuple[np.ndarray, float]]) -> Confidence:
    from pneuma_gym.fitting.statistics import JACOBIAN_STEP

    p = problem.space.size
    r0, _ = problem.residuals(z[None])
    points = regression_points(z, JACOBIAN_STEP, 4 * p, seed=7)
    r, failed = problem.residuals(points)
    jac = regression_jacobian(z, points, r0[0], r)
    seen.extend((pt, float(np.mean(ri ** 2))) for pt, ri, f
                in zip(points, r, failed, strict=True) if not f)
    jit = jitter_points(z)
    costs = problem.evaluate(jit).cost
    seen.extend(zip(jit, costs, strict=True))
    jitter = float(np.std(np.append(costs, np.mean(r0[0] ** 2))))
    clusters = problem.clusters()
    noise_floor = problem.noise_floor(z)

    def conf_of_seen(profiles: Sequence[Profile] = ()) -> Confidence:
        zs = np.array([s[0] for s in seen])
        cs = np.array([s[1] for s in seen])
        return confidence(problem.space, z, r0[0], jac, clusters, zs, cs, jitter, profiles,
                          noise_floor)

    # probe along the valley of the linearised interval, then count what is in the band
    probes = principal_probes(z, conf_of_seen().covariance_z)
    seen.extend(zip(probes, problem.evaluate(probes).cost, strict=True))
    conf = conf_of_seen()
    # a parameter in a valley (correlated beyond the limit): its profile interval, the
    # others re-optimised at each fixed value, as far as the profiled cost stays within
    # the band; the eigenvector of the valley (a wider regression) is the first guess of
    # how the others follow it
    assert conf.valley is not None
    walk = np.flatnonzero(conf.valley)
    if walk.size:
        wide = regression_points(z, VALLEY_JACOBIAN_STEP, 4 * p, seed=11)
        r_wide, failed_wide = problem.residuals(wide)
        seen.extend((pt, float(np.mean(ri ** 2))) for pt, ri, f
                    in zip(wide, r_wide, failed_wide, strict=True) if not f)
        dirs, steps = valley_paths(problem.space, z,
                                   regression_jacobian(z, wide, r0[0], r_wide), walk)
        rise = conf.band_rise
        root_penalty = float(np.sqrt(problem.penalty))

        def residuals(zz: np.ndarray) -> np.ndarray:
            r, failed = problem.residuals(zz)
            r[failed] = root_penalty
            seen.extend((pt, float(np.mean(ri ** 2))) for pt, ri in zip(zz, r, strict=True))
            return r

        # a quarter of the floor's size first: the eigenvector's error (up to half of the
        # step, in the partners) then stays within what a few least_squares steps undo
        profiles = [profile(residuals, z, int(i), 0.25 * float(step),
                            lambda: float(min(s[1] for s in seen)) + rise, direction=d)
                    for i, d, step in zip(walk, dirs, steps, strict=True)]
        conf = conf_of_seen(profiles)
    return conf


def _log_fits(problem: FitProblem, z_start: np.ndarray, z_fit: np.ndarray
              ) -> tuple[LogFit, ...]:
    traces = problem.simulate(np.stack([z_start, z_fit]))
    parts = problem.rms_parts(traces)
    out = []
    for log, tr in zip(problem.logs, traces, strict=True):
        def rms(b: int, log_name: str = log.name) -> dict[str, float]:
            return {k.split("[")[0].removeprefix("rms_"): float(v[b])
                    for k, v in parts.items() if k.endswith(f"[{log_name}]")}
        t = log.sample_ticks * log.solver.control_period
        out.append(LogFit(name=log.name, t=t, x=log.x, start=tr.x[0], fitted=tr.x[1],
                          rms_start=rms(0), rms_fitted=rms(1),
                          failed_start=bool(tr.failed[0])))
    return tuple(out)


#: Steps in z (of each parameter's default bounds: a factor 3 either side, so 0.1 is a
#: factor 1.12, 0.25 1.32 and 0.5 1.73; a null offset +-0.005, 0.0125 and 0.025) of the
#: probes of the parameters left out of a fit: every parameter at +-the first, the
#: REFINED best of them at +-the others too.
SENSITIVITY_STEPS = (0.1, 0.25, 0.5)
#: How many of the parameters left out get the wider probes.
REFINED = 8
#: How many of them the report lists.
SUGGESTIONS = 5


def unfitted_sensitivity(problem: FitProblem, plant: PlantParams
                         ) -> tuple[Suggestion, ...]:
    """The parameters left out of the fit that would lower its cost most, best first.

    Every declared parameter not fitted (:func:`~pneuma_gym.fitting.parameters.
    declared_names`; not those 0 in the plant, which have no default bounds, nor a shared
    ``branches.field`` whose branches differ, which are probed per branch) is moved
    alone, the fitted ones held at their values, to z +- SENSITIVITY_STEPS[0] of its
    default bounds around its value in ``plant``; the REFINED best also to +- the wider
    steps. Each keeps its best probe: a coarse 1-D line search, whose cost is an upper
    bound of what fitting it (with the others free again) would reach.

    Parameters
    ----------
    problem
        The fit's replay (default solver).
    plant
        The fitted plant.

    Returns
    -------
    tuple of Suggestion
        SUGGESTIONS of them, lowest cost first.
    """
    spaces = {}
    for name in declared_names(problem.space.names):
        field = name.removeprefix("branches.")
        if field != name and len({getattr(b, field) for b in plant.branches}) > 1:
            continue  # one value for all three would undo their scatter: probed per branch
        try:
            spaces[name] = parameter_space(plant, name)
        except ParameterError:
            continue  # 0 in the plant: no default bounds to probe within

    def probe(names: list[str], step: float) -> dict[str, list[tuple[float, float]]]:
        plants, keys = [], []
        for name in names:
            sp = spaces[name]
            z0 = float(sp.z(sp.base_values())[0])
            for zz in sorted({float(np.clip(z0 - step, -1, 1)), float(np.clip(z0 + step, -1, 1))}
                             - {z0}):
                value = float(sp.values(np.array([zz]))[0])
                try:
                    plants.append(sp.apply([value]))
                except ParameterError:
                    plants.append(None)
                keys.append((name, value))
        costs = problem.plant_costs(plants)
        out: dict[str, list[tuple[float, float]]] = {}
        for (name, value), c in zip(keys, costs, strict=True):
            out.setdefault(name, []).append((value, float(c)))
        return out

    tried = probe(list(spaces), SENSITIVITY_STEPS[0])
    ranked = sorted(tried, key=lambda n: min(c for _, c in tried[n]))
    for step in SENSITIVITY_STEPS[1:]:
        for name, found in probe(ranked[:REFINED], step).items():
            tried[name].extend(found)
    best = {n: min(v, key=lambda vc: vc[1]) for n, v in tried.items()}
    order = sorted(best, key=lambda n: best[n][1])[:SUGGESTIONS]
    return tuple(Suggestion(name=n, unit=spaces[n].parameters[0].unit,
                            start=float(spaces[n].base_values()[0]), value=best[n][0],
                            cost=best[n][1]) for n in order)


def fitted_plant(space: ParameterSpace, values: np.ndarray) -> PlantParams:
    """The start plant with the fitted values (its sensors as they were)."""
    return space.apply(values)


def run_fit(cfg: FitConfig, logs: Sequence[RigLog] | None = None,
            validate: Sequence[RigLog] | None = None, *, write: bool = True,
            progress: Callable[[int, float], None] | None = None,
            command: str = "") -> FitResult:
    """Run the fit ``cfg`` describes (the ``pneuma-tune fit`` command).

    Parameters
    ----------
    cfg
        The settings; ``cfg.log``/``cfg.validate`` name the files unless ``logs`` /
        ``validate`` give the logs themselves.
    write
        Write the outputs into ``cfg.out`` (False: keep the study in a temporary folder
        and write nothing).
    progress
        Called with (replays done in this batch, best cost so far) after each batch.
    command
        The command line, quoted in the report.

    Raises
    ------
    ConfigError, ParameterError, LogError, ScenarioError
        Bad input, before anything is written.
    ClusterError
        The Dask cluster stayed away for ``cfg.dask_timeout`` s (resumable).
    """
    t0 = time.perf_counter()
    inputs = prepare(cfg, logs, validate)
    space, problem = inputs.space, inputs.problem
    with contextlib.ExitStack() as stack:
        if write:
            run_dir = Path(cfg.out)
            moved = _check_run_dir(cfg, run_dir)
            if moved is not None:
                print(f"--force: moved the earlier fit in {run_dir} to {moved}/",
                      file=sys.stderr)
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "fit_config.toml").write_text(cfg.to_toml())
        else:
            run_dir = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        study = open_study(cfg, run_dir)  # type: ignore[arg-type]
        study_space = FitStudySpace(space)
        objective = FitObjective(inputs.search, cfg.dask_scheduler or None, cfg.dask_timeout)
        z_start = space.z(space.base_values())
        bar = None

        def on_batch(n: int, best: float) -> None:
            if bar is not None:
                bar.update(n)
                bar.set_postfix(best=f"{best:.4g}", refresh=False)
            if progress is not None:
                progress(n, best)

        search = Search(cfg, objective, study, z_start, on_batch,  # type: ignore[arg-type]
                        space=study_space)
        if cfg.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.budget, initial=min(search.n_complete(), cfg.budget),
                       unit="replay", desc=f"fit {space.size} parameters ({cfg.optimizer})",
                       dynamic_ncols=True)
        try:
            search.run()
        finally:
            if bar is not None:
                bar.close()
            objective.close()
        history = tuple(records(study, space.size, study_space))
        study.set_user_attr("settings", json.loads(json.dumps(cfg.settings())))
    if not history:
        raise ConfigError("the search finished no replay (budget 0?)")
    best = min(history, key=lambda r: r.cost)
    # the search replays with the fast solver; from here on every cost is the default
    # one's. The start plant is a candidate too (the search evaluated it first, but its
    # fast cost may rank it otherwise): the polish starts from the better of the two and
    # keeps its start unless it improves on it, so no fit ends worse than its start.
    z, polished = best.z, False
    both = problem.evaluate(np.stack([z, z_start]))
    cost, start_cost = (float(c) for c in both.cost)
    failed = bool(both.failed[0])
    if start_cost <= cost:
        z, cost, failed = z_start, start_cost, bool(both.failed[1])
    # the polish's regression points are seeded by len(seen): one entry, as before the
    # start was a candidate, so a fit whose search beats its start polishes as it did
    seen = [(z, cost)]
    if cfg.polish and not failed:
        z, cost, polished = _polish(problem, z, cost, seen)
    conf = _confidence(problem, z, seen)
    fits = _log_fits(problem, z_start, z)
    validations = (_log_fits(inputs.validation, z_start, z)
                   if inputs.validation is not None else ())
    plant = fitted_plant(space, conf.values)
    suggestions = unfitted_sensitivity(problem, plant)
    result = FitResult(
        run_dir=Path(cfg.out) if write else None, config=cfg, space=space, z=z,
        plant=plant, confidence=conf, cost=cost, suggestions=suggestions,
        start_cost=start_cost, fits=fits, validations=validations,
        position_sigma=inputs.settings.position_sigma, n_evaluations=len(history),
        wall_s=time.perf_counter() - t0, history=history, polished=polished)
    if write:
        from tuning.fit_report import write_outputs

        write_outputs(result, command)
    return result


def fit(logs: Sequence[str | Path | RigLog], params: str | Sequence[str] | None = None, *,
        validate: Sequence[str | Path | RigLog] = (), out: str | Path | None = None,
        **settings: Any) -> FitResult:
    """Fit plant parameters to measured logs (the Python side of ``pneuma-tune fit``).

    Parameters
    ----------
    logs
        Log CSV files (``docs/fit-logs.md``) or :class:`~pneuma_gym.fitting.logs.RigLog`.
    params
        Dotted parameter names (:mod:`pneuma_gym.fitting.parameters`); None: the default
        set.
    validate
        Logs kept out of the fit, replayed on the fitted plant.
    out
        Folder for the outputs (study, ``fitted_plant.toml``, report, figures); None
        writes nothing.
    **settings
        Any other :class:`~tuning.fit_config.FitConfig` field: ``plant``, ``mode``,
        ``segment_s``, ``gains``, ``bounds`` (a dict name -> (low, high) is accepted),
        ``budget``, ``seed``, ``batch``, ...

    Returns
    -------
    FitResult

    Raises
    ------
    ConfigError, ParameterError, LogError, ScenarioError
        Bad input (nothing is written).
    """
    fit_logs = _read(logs)
    val_logs = _read(validate)
    bounds = settings.pop("bounds", [])
    if isinstance(bounds, dict):
        bounds = [f"{k}={lo!r}:{hi!r}" for k, (lo, hi) in bounds.items()]
    names = [params] if isinstance(params, str) else list(params or [])
    cfg = FitConfig(log=[lg.name for lg in fit_logs], validate=[lg.name for lg in val_logs],
                    params=names, bounds=list(bounds),
                    out=str(out) if out is not None else "runs/fit",
                    progress=False, **settings)
    return run_fit(cfg, fit_logs, val_logs, write=out is not None)


__all__ = ["FitObjective", "FitResult", "FitStudySpace", "LogFit", "fit", "prepare",
           "run_fit"]

#: What a fit raises on user error (the CLI prints it and exits with status 2).
USER_ERRORS = (ConfigError, ParameterError, LogError, ScenarioError)
