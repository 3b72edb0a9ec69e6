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

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import optuna

from tuning.config import TuneConfig
from tuning.objective import BatchResult, Objective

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


def _key(z: np.ndarray) -> tuple[float, ...]:
    return tuple(np.round(np.asarray(z, dtype=float), 12))


def open_study(cfg: TuneConfig, run_dir: Path) -> optuna.Study:
    """Create or load the study of ``cfg`` (journal file in ``run_dir`` by default)."""
    if cfg.storage:
        storage: str | optuna.storages.BaseStorage = cfg.storage
    else:
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        run_dir.mkdir(parents=True, exist_ok=True)
        storage = JournalStorage(JournalFileBackend(str(run_dir / "study.journal")))
    sampler = _sampler(cfg)
    kw = {"directions": ["minimize", "minimize"]} if cfg.optimizer == "nsga2" else {
        "direction": "minimize"}
    return optuna.create_study(study_name=cfg.name, storage=storage, load_if_exists=True,
                               sampler=sampler, **kw)


def _sampler(cfg: TuneConfig) -> optuna.samplers.BaseSampler:
    if cfg.optimizer == "tpe":
        return optuna.samplers.TPESampler(seed=cfg.seed, multivariate=True)
    if cfg.optimizer == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=cfg.seed, population_size=max(cfg.batch, 4))
    return optuna.samplers.RandomSampler(seed=cfg.seed)


def records(study: optuna.Study, size: int) -> list[Record]:
    """The study's finished trials, in trial order."""
    out = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        z = np.array([t.params[f"z{i}"] for i in range(size)])
        out.append(Record(number=t.number, z=z, cost=float(t.user_attrs["cost"]),
                          parts={k: float(v) for k, v in t.user_attrs["parts"].items()},
                          failed=bool(t.user_attrs["failed"])))
    return out


def _distributions(size: int) -> dict[str, optuna.distributions.FloatDistribution]:
    return {f"z{i}": optuna.distributions.FloatDistribution(-1.0, 1.0) for i in range(size)}


def _values(cfg: TuneConfig, res: BatchResult, i: int) -> list[float] | float:
    if cfg.optimizer != "nsga2":
        return float(res.cost[i])
    pen = float(res.cost[i]) if res.failed[i] else 0.0
    return [float(res.parts["tracking_mm"][i]) + pen, float(res.parts["sync_mm"][i]) + pen]


def _attrs(res: BatchResult, i: int) -> dict[str, object]:
    return {"cost": float(res.cost[i]), "failed": bool(res.failed[i]),
            "parts": {k: float(v[i]) for k, v in res.parts.items()}}


class Search:
    """Runs ``cfg.optimizer`` on ``objective`` until the study holds ``cfg.budget`` trials."""

    def __init__(self, cfg: TuneConfig, objective: Objective, study: optuna.Study,
                 z0: np.ndarray | None, on_batch: Callable[[int, float], None] | None = None):
        self.cfg, self.objective, self.study, self.z0 = cfg, objective, study, z0
        self.size = objective.gain_layout.size
        self.on_batch = on_batch or (lambda n, best: None)
        self._cache = {_key(r.z): r for r in records(study, self.size)}

    # --- bookkeeping -----------------------------------------------------------------
    def n_complete(self) -> int:
        return len(self.study.get_trials(deepcopy=False,
                                         states=(optuna.trial.TrialState.COMPLETE,)))

    def best(self) -> float:
        costs = [r.cost for r in self._cache.values()]
        return min(costs) if costs else float("inf")

    def _store(self, z: np.ndarray, res: BatchResult) -> None:
        dist = _distributions(self.size)
        for i in range(len(z)):
            values = _values(self.cfg, res, i)
            trial = optuna.trial.create_trial(
                params={f"z{j}": float(z[i, j]) for j in range(self.size)},
                distributions=dist, user_attrs=_attrs(res, i),
                **({"values": values} if isinstance(values, list) else {"value": values}))
            self.study.add_trial(trial)
            self._cache[_key(z[i])] = Record(-1, z[i].copy(), float(res.cost[i]),
                                             {k: float(v[i]) for k, v in res.parts.items()},
                                             bool(res.failed[i]))

    def evaluate_cached(self, z: np.ndarray) -> np.ndarray:
        """Costs (B,) of candidates (B, G): from the study where known, else evaluated
        (only as many as the budget allows; then BudgetExhausted)."""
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
        opt = self.cfg.optimizer
        try:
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

    def _optuna(self) -> None:
        dist = _distributions(self.size)
        if self.z0 is not None and not self.study.trials:
            self.study.enqueue_trial({f"z{i}": float(v) for i, v in enumerate(self.z0)})
        while self.n_complete() < self.cfg.budget:
            n = min(self.cfg.batch, self.cfg.budget - self.n_complete())
            trials = [self.study.ask(dist) for _ in range(n)]
            z = np.array([[t.params[f"z{i}"] for i in range(self.size)] for t in trials])
            res = self.objective(z)
            for i, t in enumerate(trials):
                for k, v in _attrs(res, i).items():
                    t.set_user_attr(k, v)
                self.study.tell(t, _values(self.cfg, res, i))
                self._cache[_key(z[i])] = Record(t.number, z[i], float(res.cost[i]),
                                                 {k: float(v[i]) for k, v in
                                                  res.parts.items()}, bool(res.failed[i]))
            self.on_batch(n, self.best())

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
