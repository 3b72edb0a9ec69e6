"""The oracle study: every method on every case of a suite, each result cached as JSON.

:class:`Settings` holds the budgets and search settings (part of every cached result's
key); :class:`Study` runs a method on a case (fixed gains, oracle fixed, schedules,
residual, flow-limit floor) or reuses its cached record under ``--out``. See
:mod:`agents.oracle` for what each method is.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.oracle_floor import flow_limit_floor
from agents.oracle_schedules import (
    ResidualObjective,
    ScheduleObjective,
    constant_action_for,
    make_residual_env,
    make_schedule_env,
    oracle_residual,
    oracle_schedule,
)
from agents.oracle_search import (
    Costs,
    FixedObjective,
    SearchResult,
    case_index,
    oracle_fixed,
    perturbed,
)
from pneuma_gym.protocol import get_suite


@dataclass(frozen=True)
class Settings:
    """Budgets and search settings of a study (part of every cached result's key).

    Budgets are rollouts of the case; popsizes CMA-ES's population; sigmas its initial
    step in normalised gains (oracle fixed), actions (schedules) or residual actions.
    ``smooth_n`` copies moved by ``smooth_eps`` give the smoothed J (:func:`perturbed`).
    """

    seed: int = 0
    fixed_budget: int = 480
    fixed_popsize: int = 12
    fixed_sigma: float = 0.15
    segments: tuple[int, ...] = (1, 8, 20)
    schedule_budget: dict[int, int] = field(default_factory=lambda: {1: 360, 8: 3000,
                                                                     20: 4000})
    schedule_popsize: dict[int, int] = field(default_factory=lambda: {1: 12, 8: 32, 20: 32})
    schedule_sigma: float = 0.25
    max_scale: float = 4.0
    residual_budget: int = 6000
    residual_popsize: int = 32
    residual_sigma: float = 0.05
    residual_scale: float = 2.0
    knot_s: float = 0.05
    smooth_n: int = 16
    smooth_eps: float = 1e-6

    def key(self, method: str) -> dict[str, Any]:
        """The settings a method's result depends on (JSON-able)."""
        if method == "floor":
            return {}
        common = {"seed": self.seed, "smooth_n": self.smooth_n, "smooth_eps": self.smooth_eps}
        if method == "fixed":
            return common
        if method == "oracle-fixed":
            return {**common, "budget": self.fixed_budget, "popsize": self.fixed_popsize,
                    "sigma": self.fixed_sigma}
        if method.startswith("schedule-K"):
            k = int(method.removeprefix("schedule-K"))
            coarser = [s for s in self.segments if s < k]
            return {**common, "budget": self.schedule_budget[k],
                    "popsize": self.schedule_popsize[k], "sigma": self.schedule_sigma,
                    "max_scale": self.max_scale, "coarser": coarser,
                    "fixed_budget": self.fixed_budget}
        return {**common, "budget": self.residual_budget, "popsize": self.residual_popsize,
                "sigma": self.residual_sigma, "scale": self.residual_scale,
                "knot_s": self.knot_s}


def _result_record(res: SearchResult, smooth: Costs, **extra: Any) -> dict[str, Any]:
    return {"J": res.cost, "parts": res.parts, "start_J": res.start_cost,
            "smoothed_J": float(smooth.cost.mean()), "smoothed_std": float(smooth.cost.std()),
            "smoothed_min": float(smooth.cost.min()), "evaluations": res.evaluations,
            "wall_s": res.wall_s, "history": res.history, "x": np.asarray(res.x).tolist(),
            **extra}


class Study:
    """Runs and caches the oracles of one suite around one set of fixed gains.

    Each result is a JSON file ``out/<suite>/<case id>/<method>.json`` holding the
    settings it was made with (reused only when they and the fixed gains match), J, its
    parts, the smoothed J, the search history and the solution.

    Parameters
    ----------
    suite : str
    fixed : ndarray, shape (4,)
        Physical gains the oracles are measured against (the train-tuned ones).
    out : Path
    settings : Settings
    log : callable
        Receives progress lines.
    """

    def __init__(self, suite: str, fixed: np.ndarray, out: Path, settings: Settings,
                 log: Callable[[str], None] = print) -> None:
        self.suite, self.fixed, self.out, self.settings, self.log = (
            suite, np.asarray(fixed, dtype=float), Path(out), settings, log)
        self._envs: dict[tuple[str, int], gym.vector.VectorEnv] = {}

    # --- cache ----------------------------------------------------------------------------
    def _path(self, case_id: str, method: str) -> Path:
        return self.out / self.suite / case_id / f"{method}.json"

    def _key(self, method: str) -> dict[str, Any]:
        return {"suite": self.suite, "fixed": self.fixed.tolist(),
                **self.settings.key(method)}

    def cached(self, case_id: str, method: str) -> dict[str, Any] | None:
        """The cached result of a method on a case, if made with the current settings."""
        path = self._path(case_id, method)
        if not path.exists():
            return None
        rec = json.loads(path.read_text())
        return rec if rec.get("settings") == self._key(method) else None

    def _store(self, case_id: str, method: str, rec: dict[str, Any]) -> dict[str, Any]:
        rec = {"settings": self._key(method), "case": case_id, "method": method, **rec}
        path = self._path(case_id, method)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rec, indent=1) + "\n")
        return rec

    def _env(self, kind: str, popsize: int) -> gym.vector.VectorEnv:
        key = (kind, popsize)
        if key not in self._envs:
            s = self.settings
            self._envs[key] = (
                make_schedule_env(self.suite, self.fixed, popsize, s.max_scale)
                if kind == "schedule" else
                make_residual_env(self.suite, self.fixed, popsize, s.residual_scale))
        return self._envs[key]

    def close(self) -> None:
        """Close the vector envs."""
        for env in self._envs.values():
            env.close()
        self._envs.clear()

    # --- methods --------------------------------------------------------------------------
    def run(self, case: str | int, method: str) -> dict[str, Any]:
        """The result of ``method`` ("fixed", "oracle-fixed", "schedule-K<k>", "residual",
        "floor") on ``case``, from the cache or computed (and cached)."""
        index = case_index(self.suite, case)
        case_id = get_suite(self.suite).case_ids[index]
        rec = self.cached(case_id, method)
        if rec is not None:
            return rec
        t0 = time.perf_counter()
        self.log(f"[{self.suite} {case_id}] {method} ...")
        if method == "fixed":
            rec = self._fixed(index)
        elif method == "oracle-fixed":
            rec = self._oracle_fixed(case_id, index)
        elif method.startswith("schedule-K"):
            rec = self._schedule(case_id, index, int(method.removeprefix("schedule-K")))
        elif method == "residual":
            rec = self._residual(case_id, index)
        elif method == "floor":
            rec = flow_limit_floor(self.suite, index)
        else:
            raise ValueError(f"unknown method {method!r}")
        rec["wall_s"] = time.perf_counter() - t0
        self.log(f"[{self.suite} {case_id}] {method}: J {rec['J']:.4f}"
                 + (f" (smoothed {rec['smoothed_J']:.4f})" if "smoothed_J" in rec else "")
                 + f"  {rec['wall_s']:.0f} s")
        return self._store(case_id, method, rec)

    def _smooth(self, f: Callable[[np.ndarray], Costs], x: np.ndarray) -> Costs:
        s = self.settings
        return perturbed(f, x, n=s.smooth_n, eps=s.smooth_eps, seed=s.seed)

    def _fixed(self, index: int) -> dict[str, Any]:
        f = FixedObjective(self.suite, index)
        z = f.layout.to_normalized(self.fixed)
        res = f(z[None])
        rec = _result_record(SearchResult(z, float(res.cost[0]), res.row(0),
                                          float(res.cost[0]), 1), self._smooth(f, z),
                             gains=self.fixed.tolist())
        # the same gains played through GainScheduling-v0 (action 0 throughout)
        env = ScheduleObjective(self._env("schedule", self.settings.schedule_popsize[1]),
                                self.suite, index, 1)
        rec["env_J"] = float(env(np.zeros((1, 4))).cost[0])
        return rec

    def _oracle_fixed(self, case_id: str, index: int) -> dict[str, Any]:
        s = self.settings
        res = oracle_fixed(self.suite, index, self.fixed, budget=s.fixed_budget,
                           popsize=s.fixed_popsize, sigma0=s.fixed_sigma, seed=s.seed,
                           progress=self._progress(case_id, "oracle-fixed"))
        f = FixedObjective(self.suite, index)
        return _result_record(res, self._smooth(f, res.x), gains=f.gains(res.x).tolist())

    def _schedule(self, case_id: str, index: int, k: int) -> dict[str, Any]:
        s = self.settings
        venv = self._env("schedule", s.schedule_popsize[k])
        f = ScheduleObjective(venv, self.suite, index, k)
        starts = []
        of = self.run(index, "oracle-fixed")
        starts.append(np.tile(constant_action_for(np.array(of["gains"]), self.fixed,
                                                  s.max_scale), k))
        for c in (c for c in s.segments if c < k):
            coarse = self.run(index, f"schedule-K{c}")
            prev = ScheduleObjective(venv, self.suite, index, c)
            starts.append(prev.resample(np.array(coarse["x"]), k))
        res = oracle_schedule(f, starts=starts, budget=s.schedule_budget[k],
                              popsize=s.schedule_popsize[k], sigma0=s.schedule_sigma,
                              seed=s.seed, progress=self._progress(case_id, f"K={k}"))
        return _result_record(res, self._smooth(f, res.x), gains=f.gains(res.x).tolist(),
                              segments=k, decision_s=f.decision_s, n_decisions=f.n_dec)

    def _residual(self, case_id: str, index: int) -> dict[str, Any]:
        s = self.settings
        venv = self._env("residual", s.residual_popsize)
        f = ResidualObjective(venv, self.suite, index, s.knot_s)
        res = oracle_residual(f, budget=s.residual_budget, popsize=s.residual_popsize,
                              sigma0=s.residual_sigma, seed=s.seed,
                              progress=self._progress(case_id, "residual"))
        return _result_record(res, self._smooth(f, res.x), knots=f.knots,
                              decision_s=f.decision_s, n_decisions=f.n_dec)

    def _progress(self, case_id: str, what: str) -> Callable[[str], None]:
        return lambda line: self.log(f"  [{case_id} {what}] {line}")
