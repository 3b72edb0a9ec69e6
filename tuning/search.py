"""Searches whose every finished evaluation lives in an optuna study.

* ``tpe``, ``random`` and ``nsga2`` are optuna samplers: several processes (on several
  machines, given a shared storage URL) can work on one study; each asks a batch of
  trials, evaluates it and tells the results.
* ``cmaes`` (the ``cma`` package), ``de`` (scipy) and ``nelder-mead`` (scipy) keep their
  state in memory. They are deterministic for a seed, so a resumed run replays the
  optimiser from the start and serves every point it asks again from the study (no
  re-evaluation); only new points are evaluated. These scale through batched evaluation
  (all local cores, or a Dask cluster) inside one driver process.

A killed run therefore loses at most the batch it was evaluating; every finished trial is
kept exactly once.
"""

from __future__ import annotations

import datetime
import json
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import optuna

from tuning.config import ConfigError, TuneConfig
from tuning.objective import BatchResult, DaskBatches
from tuning.study_space import StudySpace, ZSpace

optuna.logging.set_verbosity(optuna.logging.WARNING)


class BudgetExhausted(Exception):  # noqa: N818 (control flow, not an error)
    """Raised inside an optimiser's callback when the study holds ``budget`` trials."""


@dataclass(frozen=True)
class Record:
    """One finished evaluation: normalised gains, cost and its parts."""

    number: int
    z: np.ndarray
    cost: float
    parts: dict[str, float]
    failed: bool
    #: when the study stored it (POSIX time, s); None for a record not read from a study
    completed_at: float | None = None

    @classmethod
    def from_batch(cls, number: int, z: np.ndarray, res: BatchResult, i: int) -> Record:
        """Candidate ``i`` of a batch result.

        Parameters
        ----------
        number : int
            Trial number in the study.
        z : numpy.ndarray
            (G,) normalised gains of the candidate.
        res : BatchResult
            The batch's costs.
        i : int
            Index of the candidate in the batch.

        Returns
        -------
        Record
            The evaluation.
        """
        return cls(number, np.array(z, dtype=float), float(res.cost[i]),
                   {k: float(v[i]) for k, v in res.parts.items()}, bool(res.failed[i]))


def _key(z: np.ndarray) -> tuple[float, ...]:
    return tuple(np.round(np.asarray(z, dtype=float), 12))


def storage_error(url: str, exc: Exception, what: str = "--storage") -> ConfigError:
    """The one-line error for an optuna storage URL that cannot be opened: its first line
    of ``exc`` (sqlalchemy's and the drivers' errors are many and long)."""
    first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return ConfigError(f"{what} {url!r} cannot be opened: {type(exc).__name__}: {first}")


def study_names(url: str, what: str = "--storage") -> list[str]:
    """The names of the studies in the optuna storage ``url``.

    Raises
    ------
    ConfigError
        The storage cannot be opened (:func:`storage_error`).
    """
    try:
        return optuna.study.get_all_study_names(storage=url)
    except Exception as exc:  # sqlalchemy's and the drivers' errors are many
        raise storage_error(url, exc, what) from None


def open_study(cfg: TuneConfig, run_dir: Path) -> optuna.Study:
    """Create or load the study of ``cfg`` (journal file in ``run_dir`` by default).

    Parameters
    ----------
    cfg : TuneConfig
        The resolved run configuration.
    run_dir : pathlib.Path
        Run folder; the journal file ``study.journal`` goes here unless ``cfg.storage``
        names another optuna storage.

    Returns
    -------
    optuna.Study
        The study named ``cfg.name`` (loaded if it exists), with the sampler of
        ``cfg.optimizer``; two objectives for ``nsga2``.

    Raises
    ------
    ConfigError
        A ``cfg.storage`` that cannot be opened, a journal file that is not one, a study
        of that name with other directions.
    """
    if cfg.storage:
        try:
            storage: str | optuna.storages.BaseStorage = optuna.storages.get_storage(
                cfg.storage)
        except Exception as exc:  # sqlalchemy's and the drivers' errors are many
            raise storage_error(cfg.storage, exc) from None
    else:
        from tuning.journal import journal_storage

        run_dir.mkdir(parents=True, exist_ok=True)
        _check_journal(run_dir / "study.journal")  # optuna would append to any file
        # flock-locked: a killed process never leaves a lock behind (tuning.journal)
        storage = journal_storage(run_dir / "study.journal")
    kw = {"directions": ["minimize", "minimize"]} if cfg.optimizer == "nsga2" else {
        "direction": "minimize"}
    try:
        sampler = _sampler(cfg, _count_trials(cfg, storage))
        return optuna.create_study(study_name=cfg.name, storage=storage,
                                   load_if_exists=True, sampler=sampler, **kw)
    except Exception as exc:  # a journal that is not one, a study of other directions
        where = (f"--storage {cfg.storage!r}" if cfg.storage else
                 f"the study journal {str(run_dir / 'study.journal')!r}")
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{where} holds no usable study {cfg.name!r}: "
                          f"{type(exc).__name__}: {first}") from None


def _check_journal(path: Path) -> None:
    """An existing ``study.journal`` must start with an optuna journal record (a JSON
    object with an ``op_code``): optuna would append a study to any file, and fail after.

    Raises
    ------
    ConfigError
        The file is not an optuna journal (or cannot be read), naming it.
    """
    try:
        if not path.exists() or path.stat().st_size == 0:
            return
        with path.open("rb") as f:
            first = f.readline(1 << 20)
        record = json.loads(first)
    except (OSError, ValueError, RecursionError):
        record = None
    if not isinstance(record, dict) or "op_code" not in record:
        raise ConfigError(f"the study journal {str(path)!r} is not an optuna journal; move "
                          "it away or choose another --out")


class TrialSeededRandomSampler(optuna.samplers.RandomSampler):
    """Uniform sampling whose draws depend only on (seed, trial number).

    Trial numbers are handed out by the storage, so workers sharing a study never draw
    the same point, and a resumed or re-run study draws exactly the same points.
    """

    def __init__(self, seed: int) -> None:
        super().__init__(seed=seed)
        self.base_seed = seed
        #: the parameters trial 0 takes (the warm start): exactly one trial gets them
        #: however many workers start at once
        self.warm_start: dict[str, float] | None = None
        #: the parameter names in the order of z (the i-th draws as ``z<i>`` always did)
        self.names: list[str] = []

    def sample_independent(self, study, trial, param_name, param_distribution):
        """Draw one parameter of a trial from (seed, trial number, parameter name) alone.

        Parameters
        ----------
        study : optuna.Study
            The study (unused).
        trial : optuna.trial.FrozenTrial
            The trial; trial 0 takes the warm start if one is set.
        param_name : str
            The i-th parameter of z (``z<i>``, or a physical name listed in ``names``).
        param_distribution : optuna.distributions.FloatDistribution
            Its range (log-uniform for a ``log`` distribution: uniform in z).

        Returns
        -------
        float
            The value, uniform in the range (in its logarithm for a log distribution).
        """
        if trial.number == 0 and self.warm_start is not None:
            return float(self.warm_start[param_name])
        index = self.names.index(param_name) if param_name in self.names else None
        key = f"z{index}" if index is not None else param_name
        rng = np.random.default_rng([self.base_seed, trial.number, sum(map(ord, key))])
        lo, hi = param_distribution.low, param_distribution.high
        r = rng.random()
        if getattr(param_distribution, "log", False):
            return float(min(hi, max(lo, np.exp(np.log(lo) + (np.log(hi) - np.log(lo)) * r))))
        return float(lo + (hi - lo) * r)


def _sampler(cfg: TuneConfig, n_existing: int = 0) -> optuna.samplers.BaseSampler:
    """The optuna sampler of ``cfg``.

    TPE and NSGA-II are seeded with (seed, worker, trials already in the study): a fresh
    single-process study is reproducible, a resumed one continues reproducibly from its
    history, and workers started with different ``--worker`` numbers explore differently.
    """
    seed = int(np.random.SeedSequence([cfg.seed, cfg.worker, n_existing]).generate_state(1)[0])
    if cfg.optimizer == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
    if cfg.optimizer == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=max(cfg.batch, 4))
    return TrialSeededRandomSampler(cfg.seed)


def fail_stale_trials(study: optuna.Study, stale_after_s: float = 3600.0) -> int:
    """Mark RUNNING trials of dead workers FAIL; returns how many.

    A trial is stale when the process that asked it ran on this host and no longer exists,
    or when it has been running for longer than ``stale_after_s`` (a worker elsewhere that
    died). The journal storage has no heartbeat, so this is done by the workers themselves;
    it only tidies the study (RUNNING trials never count against the budget).

    Parameters
    ----------
    study : optuna.Study
        The study to tidy.
    stale_after_s : float
        Age in s after which a RUNNING trial of another host counts as dead.

    Returns
    -------
    int
        How many trials were marked FAIL.
    """
    host = socket.gethostname()
    now = datetime.datetime.now()
    n = 0
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        pid, where = t.user_attrs.get("pid"), t.user_attrs.get("host")
        dead = False
        if where == host and isinstance(pid, int) and pid != os.getpid():
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                dead = True
            except PermissionError:
                dead = False
        old = t.datetime_start is not None and (now - t.datetime_start).total_seconds() > \
            stale_after_s
        if dead or old:
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)
            n += 1
    return n


def _count_trials(cfg: TuneConfig, storage) -> int:
    try:
        return len(optuna.load_study(study_name=cfg.name, storage=storage).trials)
    except KeyError:
        return 0


def records(study: optuna.Study, size: int, space: StudySpace | None = None) -> list[Record]:
    """The study's finished trials, in trial order.

    Parameters
    ----------
    study : optuna.Study
        The study.
    size : int
        Length of z (the number of gains G, or of fitted parameters).
    space : StudySpace, optional
        How trials store z (default :class:`ZSpace`: parameters ``z0 .. z<size-1>``).

    Returns
    -------
    list of Record
        The complete trials, in trial order.
    """
    space = space or ZSpace(size)
    out = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        z = space.from_params(t.params)
        done = t.datetime_complete.timestamp() if t.datetime_complete else None
        out.append(Record(number=t.number, z=z, cost=float(t.user_attrs["cost"]),
                          parts={k: float(v) for k, v in t.user_attrs["parts"].items()},
                          failed=bool(t.user_attrs["failed"]), completed_at=done))
    return out


def _record_attrs(rec: Record) -> dict[str, object]:
    """What a trial stores besides its objective values: the cost, whether it failed, its
    parts as one table (read back by :func:`records`) and each part again as a numeric
    attribute of its own (what optuna-dashboard and ``study.trials_dataframe()`` show)."""
    return {"cost": rec.cost, "failed": rec.failed, "parts": dict(rec.parts),
            **{name: float(v) for name, v in rec.parts.items()}}


def _record_values(cfg: TuneConfig, rec: Record) -> list[float] | float:
    """The objective value(s) of a trial: J, or (tracking, sync) for nsga2 (penalised
    by J when the rollout failed)."""
    if cfg.optimizer != "nsga2":
        return rec.cost
    pen = rec.cost if rec.failed else 0.0
    return [rec.parts["tracking_mm"] + pen, rec.parts["sync_mm"] + pen]


class Search:
    """Runs ``cfg.optimizer`` on ``objective`` until the study holds ``cfg.budget`` trials."""

    def __init__(self, cfg: TuneConfig, objective: DaskBatches, study: optuna.Study,
                 z0: np.ndarray | None, on_batch: Callable[[int, float], None] | None = None,
                 space: StudySpace | None = None):
        self.cfg, self.objective, self.study, self.z0 = cfg, objective, study, z0
        self.size = objective.size
        self.space = space or getattr(objective, "study_space", None) or ZSpace(self.size)
        self.on_batch = on_batch or (lambda n, best: None)
        self._cache = {_key(r.z): r for r in records(study, self.size, self.space)}

    # --- bookkeeping -----------------------------------------------------------------
    def n_complete(self) -> int:
        """Number of finished evaluations in the study (all workers).

        Returns
        -------
        int
            Complete trials.
        """
        return len(self.study.get_trials(deepcopy=False,
                                         states=(optuna.trial.TrialState.COMPLETE,)))

    def best(self) -> float:
        """Lowest J in the study so far (inf before the first evaluation).

        Returns
        -------
        float
            The best cost J seen by this process (its cache of the study).
        """
        costs = [r.cost for r in self._cache.values()]
        return min(costs) if costs else float("inf")

    def _store(self, z: np.ndarray, res: BatchResult) -> None:
        dist = self.space.distributions()
        for i in range(len(z)):
            rec = Record.from_batch(-1, z[i], res, i)
            values = _record_values(self.cfg, rec)
            trial = optuna.trial.create_trial(
                params=self.space.to_params(z[i]),
                distributions=dist, user_attrs=_record_attrs(rec),
                **({"values": values} if isinstance(values, list) else {"value": values}))
            self.study.add_trial(trial)
            self._cache[_key(z[i])] = rec

    def evaluate_cached(self, z: np.ndarray) -> np.ndarray:
        """Costs (B,) of candidates (B, G): from the study where known, else evaluated
        (only as many as the budget allows; then BudgetExhausted).

        Parameters
        ----------
        z : numpy.ndarray
            (B, G) normalised candidates.

        Returns
        -------
        numpy.ndarray
            (B,) costs J.

        Raises
        ------
        BudgetExhausted
            When the study holds ``cfg.budget`` trials (caught by :meth:`run`).
        """
        z = np.clip(np.atleast_2d(np.asarray(z, dtype=float)), -1.0, 1.0)
        new = [i for i in range(len(z)) if _key(z[i]) not in self._cache]
        room = self.cfg.budget - self.n_complete()
        if new and room <= 0:
            raise BudgetExhausted
        todo = new[:room]
        if todo:
            res = self.objective(z[todo])
            self._store(z[todo], res)
            self.on_batch(len(todo), self.best())
        if len(todo) < len(new):
            raise BudgetExhausted
        return np.array([self._cache[_key(zi)].cost for zi in z])

    # --- optimisers -----------------------------------------------------------------
    def run(self) -> None:
        """Run ``cfg.optimizer`` until the study holds ``cfg.budget`` finished evaluations."""
        opt = self.cfg.optimizer
        try:
            self._evaluate_start()
            if opt in ("tpe", "random", "nsga2"):
                self._optuna()
            elif opt == "cmaes":
                self._cmaes()
            elif opt == "de":
                self._de()
            else:
                self._nelder_mead()
        except BudgetExhausted:
            pass

    def _start(self) -> np.ndarray:
        return np.zeros(self.size) if self.z0 is None else self.z0

    def _evaluate_start(self) -> None:
        """Evaluate the start point first, so that no search ends worse than its start.

        The start is the warm start ``z0``, or, for ``cmaes`` and ``nelder-mead`` without
        one, the centre of the box they start from. CMA-ES only centres its first
        population on it and never evaluates it; the other optimisers evaluate it anyway
        (optuna's samplers take it as their first trial, Nelder-Mead as its first vertex,
        differential evolution in its first population: the study then serves it).
        Optuna's samplers get it through their own first trial (:meth:`_optuna`), so that
        workers sharing a study evaluate it once.
        """
        if self.cfg.optimizer in ("tpe", "random", "nsga2"):
            return
        if self.z0 is None and self.cfg.optimizer == "de":
            return
        self.evaluate_cached(self._start()[None])

    def _optuna(self) -> None:
        """Ask, evaluate and tell batches until the study holds ``budget`` finished trials.

        Workers sharing a study each stop when the finished trials reach the budget; a
        worker's batch that was already running then still completes, so a shared study
        may end up to one batch per additional worker above the budget (trials in flight
        are not reserved: a killed worker's RUNNING trials would otherwise block it).
        """
        dist = self.space.distributions()
        fail_stale_trials(self.study)
        if isinstance(self.study.sampler, TrialSeededRandomSampler):
            self.study.sampler.names = list(dist)
            self.study.sampler.warm_start = (self.space.to_params(self.z0)
                                             if self.z0 is not None else None)
        elif self.z0 is not None and not self.study.trials:
            # two workers starting on an empty study at the same instant may both enqueue
            # it; skip_if_exists narrows that to simultaneous starts
            self.study.enqueue_trial(self.space.to_params(self.z0), skip_if_exists=True)
        while (room := self.cfg.budget - self.n_complete()) > 0:
            trials: list[optuna.Trial] = []
            try:
                self._optuna_batch(dist, min(self.cfg.batch, room), trials)
            except (Exception, KeyboardInterrupt):
                # the batch is lost (ClusterError, Ctrl-C or SIGTERM, which may come while
                # its trials are asked or told): what is not told yet is FAIL, not
                # RUNNING, so the study shows at once what this process no longer evaluates
                for t in trials:
                    self.study.tell(t, state=optuna.trial.TrialState.FAIL,
                                    skip_if_finished=True)
                raise
            self.on_batch(len(trials), self.best())

    def _optuna_batch(self, dist: dict, n: int, trials: list[optuna.Trial]) -> None:
        """Ask ``n`` trials (appended to ``trials`` as they come), evaluate, tell them."""
        for _ in range(n):
            trials.append(self.study.ask(dist))
        for t in trials:
            t.set_user_attr("pid", os.getpid())
            t.set_user_attr("host", socket.gethostname())
        z = np.array([self.space.from_params(t.params) for t in trials])
        new = [i for i in range(len(z)) if _key(z[i]) not in self._cache]
        res = self.objective(z[new]) if new else None
        for i, t in enumerate(trials):
            if i in new:
                rec = Record.from_batch(t.number, z[i], res, new.index(i))
                self._cache[_key(z[i])] = rec
            else:  # the sampler proposed a known point: reuse its result
                rec = self._cache[_key(z[i])]
            for k, v in _record_attrs(rec).items():
                t.set_user_attr(k, v)
            self.study.tell(t, _record_values(self.cfg, rec))

    def _cmaes(self) -> None:
        import cma

        popsize = max(self.cfg.batch, 4)
        x0 = self._start()
        rng = np.random.default_rng(self.cfg.seed)
        for restart in range(self.cfg.restarts + 1):
            es = cma.CMAEvolutionStrategy(
                x0, 0.3, {"seed": self.cfg.seed * 100 + restart + 1, "bounds": [-1.0, 1.0],
                          "popsize": popsize, "verbose": -9, "tolfun": 1e-9})
            while not es.stop():
                x = np.array(es.ask())
                es.tell(list(x), list(self.evaluate_cached(x)))
            popsize *= 2  # IPOP restart from a random point
            x0 = rng.uniform(-0.8, 0.8, self.size)
        if self.n_complete() < self.cfg.budget:  # converged early: fill with local samples
            best = min(self._cache.values(), key=lambda r: r.cost).z
            while True:
                self.evaluate_cached(np.clip(best + 0.05 * rng.standard_normal(
                    (self.cfg.batch, self.size)), -1, 1))

    def _de(self) -> None:
        from scipy.optimize import differential_evolution

        def f(x: np.ndarray) -> np.ndarray:
            return self.evaluate_cached(np.asarray(x).T)

        popsize = max(1, self.cfg.batch // self.size)
        differential_evolution(f, [(-1.0, 1.0)] * self.size, seed=self.cfg.seed,
                               vectorized=True, updating="deferred", popsize=popsize,
                               maxiter=10**6, tol=0.0, atol=0.0, polish=False,
                               x0=self.z0)

    def _nelder_mead(self) -> None:
        from scipy.optimize import minimize

        minimize(lambda x: float(self.evaluate_cached(x[None])[0]), self._start(),
                 method="Nelder-Mead", bounds=[(-1.0, 1.0)] * self.size,
                 options={"maxfev": 10**6, "xatol": 1e-9, "fatol": 1e-12})
