"""Hindsight oracles: how much J can any gain scheduler win over the best fixed gains?

Issue 12 asks an RL gain scheduler (``PneumaGym/GainScheduling-v0``, cooperative
controller, shared layout, gains ``base * max_scale ** action`` every 50 ms) to beat the
CMA-ES-tuned fixed gains on ``test-v0`` by at least 10 % in J. Before training agents, this
module measures how much there is to win at all, with *hindsight*: every oracle below
knows the test case (its demand, plant and sensor noise) in advance and is optimised on
that one case. Per test case it reports the tuning cost J (:mod:`pneuma_gym.cost`; per-time
means, so lower is better and cases of any length compare) of

* **fixed** -- the fixed gains tuned by CMA-ES on ``train-v0`` (of the five seeds under
  ``--fixed-dir``, the one with the lowest ``val-v0`` J), played on the case: the number
  to beat.
* **oracle fixed** -- CMA-ES over the 4 normalised gains on that single case, warm
  started at the fixed gains: the best a per-episode contextual tuner (GainTuning-v0)
  could reach on it.
* **oracle schedule K** -- CMA-ES over a piecewise-constant schedule of the 4 gains with K
  equal segments over the episode (4 K parameters), each the env's action (log
  multipliers, ``gains = base * max_scale ** a``, a in [-1, 1], gains then clipped to the
  layout's bounds, exactly as the env bounds them; base = the fixed gains), played
  through the native vector env ``GainScheduling-v0`` (one CMA-ES generation = one
  vectorised episode, every row reset to the case with ``options={"suite_case": i}``).
  K = 1 is the best constant gains *within the env's bounds* (the oracle fixed gains may
  lie outside them). Warm start at the fixed gains (all zeros); the first batch also holds
  the oracle-fixed gains as the nearest constant schedule within the bounds and every
  coarser schedule's solution, and CMA-ES starts its mean at the best of them, so a finer
  schedule is never credited with less than a coarser one or than constant gains found.
* **oracle residual** (optional, a short case) -- CMA-ES over piecewise-linear residual
  valve commands added to the tuned controller's commands (``ValveControl-v0``,
  ``mode="residual"``, residual scale 2 so that any valve command in [-1, 1] is
  reachable): with hindsight, what the valves could do beyond any gains, i.e. whether the
  valve's flow limit or the controller structure bounds J.
* **flow-limit floor** -- tracking + sync of a rate-limited follower: each leg (and each
  pair difference) moving toward its demand at the largest speed the case's plant reaches
  with the valve fully open (measured open loop over the whole stroke), ignoring
  acceleration, reacting to the demand of the current control tick (so it lags smooth
  demands by one 1 ms tick). No error-driven controller on this plant -- whatever its gains
  or their schedule -- can track the demand's steps faster, so it is an optimistic floor of
  the irreducible tracking lag. (A controller with a preview of the demand could start
  moving before a step and so halve that step's lag; the residual oracle, which knows the
  case, could in principle go below the floor.)

All figures are *achievable with hindsight*: each is the cost of an actual rollout of that
schedule / those gains / those residuals on the case, found by a local search. They bound
from above what a causal scheduler of the same structure can win: a case is deterministic,
so whatever a policy observes, its gains over the episode are one open-loop schedule, and
the best schedule chosen knowing the case is at least as good -- up to the search's
optimality (a better optimiser could find more, never less) and to the schedule's
resolution (K segments; the env decides every 50 ms, i.e. 200 segments on a 10 s case, so
the bound for it is the limit of growing K, which the step from K = 8 to K = 20 shows).
J's parts (tracking, sync, chatter, end-stop) are reported beside J.

**Smoothed J.** J of this plant is not continuous in the gains: a relative change of 1e-8
of one gain can move J of a step case by a few percent (a piston sticks or slips one tick
earlier and the rest of the run differs). A search on one case therefore also finds lucky
points that no policy could aim at. Each result is also re-evaluated as the mean J of
``smooth_n`` copies moved by ``smooth_eps`` (:func:`perturbed`): the J of the structure
without the luck, which is what "removed (smoothed)" compares.

Everything is deterministic given ``--seed`` (CMA-ES seeds, fixed episodes; the kernels'
results do not depend on the thread count).

    python -m agents.oracle --cases heave-steps,roll --out runs/oracle --results results \\
        --fixed-dir /work/main/runs/bench/runs/cooperative-shared

Each (suite, case, method) result is cached as JSON under ``--out``; a rerun with the same
settings reuses it, so the work can be split over several invocations.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import pneuma_gym  # noqa: F401  (registers the environments)
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.cost import CostWeights
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.openloop import simulate_open_loop
from pneuma_gym.plant.state import InitialState
from pneuma_gym.protocol import Suite, evaluate_suite, get_suite
from pneuma_gym.run_inputs import sample_demand

CONTROLLER = "cooperative"
LAYOUT = "shared"
#: parts of J that the interval envs report per interval (effort has weight 0 by default)
PARTS = ("tracking_mm", "sync_mm", "chatter", "end_stop_fraction")
SCHEDULE_ENV = "PneumaGym/GainScheduling-v0"
VALVE_ENV = "PneumaGym/ValveControl-v0"


# --- cases and fixed gains ----------------------------------------------------------------
def case_index(suite: str | Suite, case: str | int) -> int:
    """Index of a case in a suite, from its id or index.

    Raises
    ------
    ValueError
        An unknown id or an index out of range (the message lists the ids).
    """
    s = get_suite(suite)
    if isinstance(case, int) or (isinstance(case, str) and case.isdigit()):
        i = int(case)
        if 0 <= i < len(s.cases):
            return i
    elif case in s.case_ids:
        return s.case_ids.index(case)
    raise ValueError(f"case {case!r} is not in {s.name}: {', '.join(s.case_ids)}")


def single_case_suite(suite: str | Suite, index: int) -> Suite:
    """The suite restricted to its case ``index`` (same name, seeds and randomisation), for
    :func:`~pneuma_gym.protocol.evaluate_suite` on one case."""
    s = get_suite(suite)
    return dataclasses.replace(s, cases=(s.cases[index],))


@dataclass(frozen=True)
class Costs:
    """J and its parts for P rollouts of one case.

    Attributes
    ----------
    cost : ndarray, shape (P,)
        J (a failed rollout: ``failure_penalty * (2 - fraction completed)``).
    parts : dict of str to ndarray (P,)
        :data:`PARTS`: tracking_mm, sync_mm (mm), chatter (per tick), end_stop_fraction.
    failed : ndarray, shape (P,), bool
    """

    cost: np.ndarray
    parts: dict[str, np.ndarray]
    failed: np.ndarray

    def row(self, i: int) -> dict[str, float]:
        """J and parts of rollout ``i`` as plain floats (``"J"`` and :data:`PARTS`)."""
        return {"J": float(self.cost[i]), **{k: float(v[i]) for k, v in self.parts.items()},
                "failed": bool(self.failed[i])}


def fixed_gain_costs(gains: np.ndarray, suite: str | Suite, index: int) -> Costs:
    """J of fixed physical gains (M, 4) -- or (4,) -- on case ``index`` of ``suite``:
    :func:`~pneuma_gym.protocol.evaluate_suite` on that case alone (M gain vectors in one
    parallel call)."""
    ev = evaluate_suite(CONTROLLER, np.atleast_2d(gains), single_case_suite(suite, index),
                        layout=LAYOUT)
    return Costs(ev.per_case[:, 0].copy(), {k: ev.parts[k][:, 0].copy() for k in PARTS},
                 ev.failed[:, 0].copy())


def load_fixed_candidates(fixed_dir: Path) -> list[tuple[str, np.ndarray]]:
    """The ``cmaes-s*/best_gains.json`` under ``fixed_dir`` as (run name, gains (4,)), sorted.

    Raises
    ------
    FileNotFoundError
        No such file under ``fixed_dir``.
    """
    paths = sorted(Path(fixed_dir).glob("cmaes-s*/best_gains.json"))
    if not paths:
        raise FileNotFoundError(f"no cmaes-s*/best_gains.json under {fixed_dir}")
    out = []
    for p in paths:
        gs = GainSet.load(p)
        if (gs.controller, gs.layout) != (CONTROLLER, LAYOUT):
            raise ValueError(f"{p}: {gs.controller}/{gs.layout} gains, need "
                             f"{CONTROLLER}/{LAYOUT}")
        out.append((p.parent.name, np.array(gs.values)))
    return out


@dataclass(frozen=True)
class FixedChoice:
    """The train-tuned fixed gains chosen on the validation suite.

    Attributes
    ----------
    name : str
        Run folder of the chosen gains (e.g. ``"cmaes-s4"``).
    gains : ndarray, shape (4,)
        Physical gains Kp_a (1/m), Ki_a (1/(m s)), Kp_d (1/m), Ki_d (1/(m s)).
    val_costs : dict of str to float
        Mean ``val-v0`` J of every candidate, by run name.
    """

    name: str
    gains: np.ndarray
    val_costs: dict[str, float]


def choose_fixed(candidates: Sequence[tuple[str, np.ndarray]],
                 suite: str = "val-v0") -> FixedChoice:
    """The candidate with the lowest mean J on ``suite`` (model selection on validation)."""
    gains = np.array([g for _, g in candidates])
    ev = evaluate_suite(CONTROLLER, gains, suite, layout=LAYOUT)
    best = int(np.argmin(ev.cost))
    return FixedChoice(candidates[best][0], gains[best],
                       {n: float(c) for (n, _), c in zip(candidates, ev.cost, strict=True)})


# --- playing episodes through the native vector envs -----------------------------------------
def n_decisions(suite: str | Suite, index: int, decision_interval_s: float,
                solver: Solver | None = None) -> int:
    """Decisions (env steps) of case ``index``: ceil(control ticks / ticks per decision)."""
    solver = solver or Solver()
    rc = get_suite(suite).realize(index)
    n_ticks = sample_demand(rc.scenario, rc.plant, solver).legs.shape[0]
    per = round(decision_interval_s / solver.control_period)
    return -(-n_ticks // per)


def play(venv: gym.vector.VectorEnv, index: int, actions: np.ndarray,
         weights: CostWeights | None = None) -> Costs:
    """Play P open-loop action sequences on suite case ``index`` through a native vector env.

    Every row is reset to the case (``options={"suite_case": index}``); row p then takes
    ``actions[p, d]`` at decision d. The episode's J is rebuilt from the per-interval
    infos: every interval's J and parts are per-time (or per-tick) means, so the episode's
    are their means weighted by the interval's control ticks -- equal to
    :func:`~pneuma_gym.protocol.evaluate_suite` of the same controller to rounding (tested).
    A row that fails costs ``failure_penalty * (2 - t_fail / duration)`` with ``t_fail`` the
    end of the failing interval.

    Parameters
    ----------
    venv : gymnasium.vector.VectorEnv
        A native PneumaGym vector env made with ``suite=...``; ``num_envs`` rows.
    index : int
        Case index in the env's suite.
    actions : ndarray, shape (P, D, A)
        Actions per row and decision; P any (played ``num_envs`` at a time, the last batch
        padded with copies of its first row), D >= the case's decisions.
    weights : CostWeights or None
        The env's cost weights (for the failure cost); None for the defaults.

    Returns
    -------
    Costs
        (P,) each.
    """
    weights = weights or CostWeights()
    actions = np.asarray(actions, dtype=np.float32)
    n = venv.num_envs
    p_total = actions.shape[0]
    cost, failed = np.empty(p_total), np.zeros(p_total, dtype=bool)
    parts = {k: np.empty(p_total) for k in PARTS}
    for start in range(0, p_total, n):
        chunk = actions[start:start + n]
        m = chunk.shape[0]
        if m < n:
            chunk = np.concatenate([chunk, np.repeat(chunk[:1], n - m, axis=0)])
        c, pa, f = _play_chunk(venv, index, chunk, weights)
        cost[start:start + m], failed[start:start + m] = c[:m], f[:m]
        for k in PARTS:
            parts[k][start:start + m] = pa[k][:m]
    return Costs(cost, parts, failed)


def _play_chunk(venv: gym.vector.VectorEnv, index: int, actions: np.ndarray,
                weights: CostWeights) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    n = venv.num_envs
    venv.reset(seed=0, options={"suite_case": index})
    dt = venv.unwrapped.solver.control_period
    sums = {k: np.zeros(n) for k in ("J", *PARTS)}
    ticks = np.zeros(n)
    t_prev = np.zeros(n)
    done = np.zeros(n, dtype=bool)
    failed = np.zeros(n, dtype=bool)
    t_end = np.zeros(n)
    d = 0
    while not done.all():
        if d >= actions.shape[1]:
            raise ValueError(f"{actions.shape[1]} decisions are too few for case {index}")
        _, _, term, trunc, info = venv.step(actions[:, d])
        d += 1
        live = ~done
        t = np.asarray(info["t"], dtype=float)
        w = np.where(live, np.rint((t - t_prev) / dt), 0.0)
        for k in PARTS:
            sums[k] += w * np.where(live, info[k], 0.0)
        sums["J"] += w * np.where(live, info["cost"], 0.0)
        ticks += w
        t_prev = np.where(live, t, t_prev)
        newly = live & (term | trunc)
        failed |= live & term
        t_end = np.where(newly, t, t_end)
        done |= newly
    w = np.maximum(ticks, 1.0)
    cost = sums["J"] / w
    parts = {k: sums[k] / w for k in PARTS}
    if failed.any():
        duration = _duration(venv, index)
        cost = np.where(failed, weights.failure_penalty
                        * (2.0 - np.minimum(1.0, t_end / duration)), cost)
    return cost, parts, failed


def _duration(venv: gym.vector.VectorEnv, index: int) -> float:
    """Nominal length of suite case ``index`` of ``venv``, s."""
    task = venv.unwrapped.task
    ep = task.source.suite_episode(index)
    return ep.demand.shape[0] * task.solver.control_period


def piecewise_constant(params: np.ndarray, n_dec: int) -> np.ndarray:
    """Per-decision actions (P, n_dec, A) of K equal segments ``params`` (P, K, A): decision
    d takes segment floor(d K / n_dec)."""
    k = params.shape[1]
    seg = (np.arange(n_dec) * k) // n_dec
    return params[:, seg, :]


def piecewise_linear(params: np.ndarray, n_dec: int) -> np.ndarray:
    """Per-decision actions (P, n_dec, A) interpolated linearly between K >= 2 knots
    ``params`` (P, K, A) spread evenly from the first decision to the last."""
    k = params.shape[1]
    pos = np.linspace(0.0, k - 1.0, n_dec)
    lo = np.minimum(np.floor(pos).astype(int), k - 2)
    frac = (pos - lo)[None, :, None]
    return params[:, lo, :] * (1.0 - frac) + params[:, lo + 1, :] * frac


# --- the search ---------------------------------------------------------------------------------
@dataclass
class SearchResult:
    """What :func:`cma_search` found.

    Attributes
    ----------
    x : ndarray, shape (n,)
        The best point evaluated (within [-1, 1]).
    cost : float
        Its J.
    parts : dict of str to float
        Its ``J``, parts (:data:`PARTS`) and ``failed``.
    start_cost : float
        J of the warm start (the first of the starting points).
    evaluations : int
        Rollouts spent.
    history : list of (int, float)
        (evaluations so far, best J so far) after the starting batch and every generation.
    wall_s : float
        Wall time, s.
    """

    x: np.ndarray
    cost: float
    parts: dict[str, float]
    start_cost: float
    evaluations: int
    history: list[tuple[int, float]] = field(default_factory=list)
    wall_s: float = 0.0


def cma_search(f: Callable[[np.ndarray], Costs], starts: Sequence[np.ndarray], *,
               sigma0: float, popsize: int, budget: int, seed: int,
               progress: Callable[[str], None] | None = None) -> SearchResult:
    """CMA-ES in the box [-1, 1]^n for at most ``budget`` rollouts.

    The starting points (the warm start first, then any others, e.g. a coarser solution)
    are evaluated as the first batch, so the result is never worse than any of them;
    CMA-ES (``cma``, seeded from ``seed``) then starts its mean at the best of them and
    asks ``popsize`` points per generation, until the next generation would exceed the
    budget or CMA-ES stops by itself.

    Parameters
    ----------
    f : callable
        (P, n) points in [-1, 1] -> :class:`Costs` of P rollouts.
    starts : sequence of ndarray (n,)
        At least one; clipped to [-1, 1].
    sigma0 : float
        Initial step size, in the units of x.
    popsize, budget, seed : int
    progress : callable or None
        Called with a one-line status after every 10th generation.

    Returns
    -------
    SearchResult
    """
    import cma

    t0 = time.perf_counter()
    first = np.clip(np.array([np.asarray(p, dtype=float) for p in starts]), -1.0, 1.0)
    res = f(first)
    best = int(np.argmin(res.cost))
    result = SearchResult(first[best].copy(), float(res.cost[best]), res.row(best),
                          float(res.cost[0]), len(first))
    result.history.append((result.evaluations, result.cost))
    opts: dict[str, Any] = {"seed": int(seed) + 1, "bounds": [-1.0, 1.0],
                            "popsize": int(popsize), "verbose": -9, "tolfun": 1e-7,
                            "tolx": 1e-6}
    es = cma.CMAEvolutionStrategy(result.x, sigma0, opts)
    gen = 0
    while not es.stop() and result.evaluations + popsize <= budget:
        xs = np.clip(np.array(es.ask()), -1.0, 1.0)
        res = f(xs)
        es.tell(list(xs), list(res.cost))
        result.evaluations += len(xs)
        i = int(np.argmin(res.cost))
        if res.cost[i] < result.cost:
            result.x, result.cost, result.parts = xs[i].copy(), float(res.cost[i]), res.row(i)
        result.history.append((result.evaluations, result.cost))
        gen += 1
        if progress is not None and gen % 10 == 0:
            progress(f"gen {gen:4d}  evals {result.evaluations:6d}  best J {result.cost:.4f}"
                     f"  (start {result.start_cost:.4f})  sigma {es.sigma:.3f}")
    result.wall_s = time.perf_counter() - t0
    return result


def perturbed(f: Callable[[np.ndarray], Costs], x: np.ndarray, *, n: int = 16,
              eps: float = 1e-6, seed: int = 0) -> Costs:
    """Costs of ``n`` copies of ``x`` (n_params,) moved by ``eps`` * N(0, 1) each.

    J of this plant is not continuous in the gains at the 1e-8 level (a piston that
    sticks or slips a tick earlier changes the rest of the run), so a search over one
    case also finds lucky points. The mean over copies moved by a physically meaningless
    amount (relative gain changes of ~1e-6) is the J of the structure, without the luck;
    its spread is the size of that lottery.
    """
    rng = np.random.default_rng([seed, 7919])
    xs = np.clip(np.asarray(x, dtype=float) + eps * rng.standard_normal((n, len(x))),
                 -1.0, 1.0)
    return f(xs)


# --- the objectives -----------------------------------------------------------------------------
class FixedObjective:
    """J of fixed gains on one case: x (P, 4) normalised gains in [-1, 1] (log scale of
    the layout's bounds), evaluated with :func:`fixed_gain_costs`."""

    def __init__(self, suite: str, index: int) -> None:
        self.suite, self.index = suite, index
        self.layout = layout_for(CONTROLLER, LAYOUT)

    def __call__(self, x: np.ndarray) -> Costs:
        return fixed_gain_costs(self.layout.from_normalized(x), self.suite, self.index)

    def gains(self, x: np.ndarray) -> np.ndarray:
        """Physical gains (4,) of a point (4,)."""
        return self.layout.from_normalized(x)


def make_schedule_env(suite: str, base_gains: np.ndarray, num_envs: int,
                      max_scale: float = 4.0) -> gym.vector.VectorEnv:
    """The native vector env of GainScheduling-v0 on ``suite``, cooperative controller,
    shared layout, scale mode around ``base_gains`` (physical (4,))."""
    return gym.make_vec(SCHEDULE_ENV, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        suite=suite, base_gains=[float(g) for g in base_gains],
                        controller=CONTROLLER, gain_layout=LAYOUT, max_scale=max_scale)


class ScheduleObjective:
    """J of a piecewise-constant gain schedule on one case, played through GainScheduling-v0:
    x (P, 4 K), row p = the K segments' actions (K, 4) flattened (log multipliers of the
    base gains, ``gains = base * max_scale ** a``, a in [-1, 1])."""

    def __init__(self, venv: gym.vector.VectorEnv, suite: str, index: int,
                 segments: int) -> None:
        self.venv, self.index, self.segments = venv, index, segments
        task = venv.unwrapped.task
        self.n_dec = n_decisions(suite, index, task.ticks * task.solver.control_period)
        self.decision_s = task.ticks * task.solver.control_period

    def actions(self, x: np.ndarray) -> np.ndarray:
        """Per-decision actions (P, D, 4) of points (P, 4 K)."""
        x = np.atleast_2d(x)
        return piecewise_constant(x.reshape(len(x), self.segments, 4), self.n_dec)

    def __call__(self, x: np.ndarray) -> Costs:
        return play(self.venv, self.index, self.actions(x))

    def gains(self, x: np.ndarray) -> np.ndarray:
        """Physical gains (K, 4) of a point (4 K,)."""
        return schedule_gains(self.venv, np.asarray(x).reshape(self.segments, 4))

    def resample(self, x: np.ndarray, segments: int) -> np.ndarray:
        """Point (4 K,) of this schedule with ``segments`` segments instead: each new
        segment takes the action of the decision in its middle."""
        per_decision = self.actions(x)[0]
        starts = (np.arange(segments) * self.n_dec + segments - 1) // segments
        ends = ((np.arange(segments) + 1) * self.n_dec + segments - 1) // segments
        return per_decision[(starts + ends - 1) // 2].ravel()


def schedule_gains(venv: gym.vector.VectorEnv, actions: np.ndarray) -> np.ndarray:
    """Physical gains (..., 4) the env sets for actions (..., 4): rounded to float32 (as
    :func:`play` passes them), then clipped in float64 as the env does."""
    a = np.asarray(actions, dtype=np.float32).astype(np.float64)
    return venv.unwrapped.task.gains_for(np.clip(a, -1.0, 1.0))


def constant_action_for(gains: np.ndarray, base: np.ndarray, max_scale: float) -> np.ndarray:
    """The action (4,) in [-1, 1] whose gains are nearest to ``gains`` (log scale)."""
    return np.clip(np.log(np.asarray(gains) / np.asarray(base)) / math.log(max_scale),
                   -1.0, 1.0)


def make_residual_env(suite: str, base_gains: np.ndarray, num_envs: int,
                      residual_scale: float = 2.0,
                      decision_interval_s: float = 0.01) -> gym.vector.VectorEnv:
    """The native vector env of ValveControl-v0 in residual mode over the cooperative
    controller with ``base_gains`` (physical (4,)) on ``suite``."""
    return gym.make_vec(VALVE_ENV, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        suite=suite, mode="residual", base_controller=CONTROLLER,
                        base_gains=[float(g) for g in base_gains],
                        residual_scale=residual_scale, decision_interval_s=decision_interval_s)


class ResidualObjective:
    """J of piecewise-linear residual valve commands on one case, played through
    ValveControl-v0 (residual mode): x (P, 3 knots), row p = the knots' residual actions
    (knots, 3) flattened, knots every ``knot_s`` s; the valve command is the
    controller's plus ``residual_scale`` times the interpolated residual (saturated)."""

    def __init__(self, venv: gym.vector.VectorEnv, suite: str, index: int,
                 knot_s: float) -> None:
        self.venv, self.index = venv, index
        task = venv.unwrapped.task
        self.decision_s = task.ticks * task.solver.control_period
        self.n_dec = n_decisions(suite, index, self.decision_s)
        self.knots = max(2, round(self.n_dec * self.decision_s / knot_s) + 1)

    def actions(self, x: np.ndarray) -> np.ndarray:
        """Per-decision residual actions (P, D, 3) of points (P, 3 knots)."""
        x = np.atleast_2d(x)
        return piecewise_linear(x.reshape(len(x), self.knots, 3), self.n_dec)

    def __call__(self, x: np.ndarray) -> Costs:
        return play(self.venv, self.index, self.actions(x))


# --- the oracles --------------------------------------------------------------------------------
def oracle_fixed(suite: str, index: int, fixed: np.ndarray, *, budget: int = 480,
                 popsize: int = 12, sigma0: float = 0.15, seed: int = 0,
                 progress: Callable[[str], None] | None = None) -> SearchResult:
    """CMA-ES over the normalised gains (4,) in [-1, 1] on case ``index`` alone, warm
    started at ``fixed`` (physical (4,)); ``x`` of the result is normalised
    (:meth:`~pneuma_gym.controllers.gains.GainLayout.from_normalized`)."""
    f = FixedObjective(suite, index)
    return cma_search(f, [f.layout.to_normalized(fixed)], sigma0=sigma0, popsize=popsize,
                      budget=budget, seed=seed, progress=progress)


def oracle_schedule(objective: ScheduleObjective, *, starts: Sequence[np.ndarray] = (),
                    budget: int = 3000, popsize: int = 32, sigma0: float = 0.25,
                    seed: int = 0, progress: Callable[[str], None] | None = None
                    ) -> SearchResult:
    """CMA-ES over the piecewise-constant schedule of ``objective``, warm started at its
    base gains (all actions 0); ``starts`` (points (4 K,)) join the first batch."""
    x0 = np.zeros(objective.segments * 4)
    return cma_search(objective, [x0, *starts], sigma0=sigma0, popsize=popsize,
                      budget=budget, seed=seed, progress=progress)


def oracle_residual(objective: ResidualObjective, *, budget: int = 4000, popsize: int = 32,
                    sigma0: float = 0.05, seed: int = 0,
                    progress: Callable[[str], None] | None = None) -> SearchResult:
    """CMA-ES over the residual knots of ``objective``, warm started at no residual (the
    controller alone)."""
    return cma_search(objective, [np.zeros(objective.knots * 3)], sigma0=sigma0,
                      popsize=popsize, budget=budget, seed=seed, progress=progress)


# --- the flow-limit floor -------------------------------------------------------------------
def full_opening_speeds(plant: Any, solver: Solver | None = None) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Largest piston speeds (3,) m/s, extending and retracting, with the valve fully open
    (u = +1 from 2 mm above the lower stop, u = -1 from 2 mm below the upper stop, 0.8 s)."""
    solver = solver or Solver()
    hs = plant.cylinder.half_stroke
    n = round(0.8 / solver.control_period)
    out = []
    for sign in (1.0, -1.0):
        u = np.full((n, 3), sign)
        start = -sign * (hs - 0.002)
        tr = simulate_open_loop(u, plant, solver=solver,
                                initial=InitialState(positions=(start, start, start)))
        out.append(np.abs(tr.v).max(axis=0))
    return out[0], out[1]


def rate_limited_iae(r: np.ndarray, v_up: float, v_dn: float, dt: float) -> float:
    """Integral of |r - x| (m s) of the follower x(0) = r(0) that moves toward r(t) at most
    at ``v_up`` (up) / ``v_dn`` (down), m/s; ``r`` (N,) m on a grid of ``dt`` s. During
    tick k it moves toward r[k] (no preview), so it lags a smooth demand by one tick and a
    step of height A by A / v: IAE A^2 / (2 v)."""
    x = float(r[0])
    total = 0.0
    up, dn = v_up * dt, v_dn * dt
    for rk in r:
        total += abs(rk - x) * dt
        x += min(max(rk - x, -dn), up)
    return total


def flow_limit_floor(suite: str, index: int, solver: Solver | None = None) -> dict[str, Any]:
    """The tracking and sync lag no controller on this case's plant can avoid.

    Returns a dict: ``v_up``, ``v_dn`` (3,) m/s (:func:`full_opening_speeds`);
    ``demand_peak_speed`` m/s (largest leg-demand speed between jumps); ``jumps`` (number
    of demand steps larger than 1 mm in one tick); ``tracking_mm`` and ``sync_mm``, the
    parts of J of rate-limited followers (:func:`rate_limited_iae`): per leg at its
    speeds, per pair (i, j) on the difference r_i - r_j at ``v_up_i + v_dn_j`` /
    ``v_dn_i + v_up_j``; ``J`` their sum (acceleration, chatter and end stops ignored:
    an optimistic floor).
    """
    solver = solver or Solver()
    rc = get_suite(suite).realize(index)
    legs = sample_demand(rc.scenario, rc.plant, solver).legs
    dt = solver.control_period
    v_up, v_dn = full_opening_speeds(rc.plant, solver)
    step = np.abs(np.diff(legs, axis=0))
    jump = step > 1e-3
    speed = np.where(jump, 0.0, step / dt).max()
    t = legs.shape[0] * dt
    track = sum(rate_limited_iae(legs[:, c], v_up[c], v_dn[c], dt) for c in range(3))
    sync = 0.0
    for i, j in ((0, 1), (1, 2), (2, 0)):
        sync += rate_limited_iae(legs[:, i] - legs[:, j], v_up[i] + v_dn[j],
                                 v_dn[i] + v_up[j], dt)
    tracking_mm, sync_mm = 1e3 * track / (3 * t), 1e3 * sync / (3 * t)
    return {"v_up": v_up.tolist(), "v_dn": v_dn.tolist(), "demand_peak_speed": float(speed),
            "jumps": int(jump.any(axis=1).sum()), "tracking_mm": tracking_mm,
            "sync_mm": sync_mm, "J": tracking_mm + sync_mm}


# --- the study: every method on every case, cached ------------------------------------------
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


# --- the report ------------------------------------------------------------------------------
GAIN_METHODS = ("oracle-fixed",)
LABELS = {"fixed": "fixed (train-tuned)", "oracle-fixed": "oracle fixed",
          "residual": "oracle residual"}


def method_label(method: str) -> str:
    """A method's name in tables and figures."""
    if method.startswith("schedule-K"):
        return f"oracle schedule K={method.removeprefix('schedule-K')}"
    return LABELS.get(method, method)


def oracle_methods(results: dict[str, dict[str, Any]]) -> list[str]:
    """The oracle methods present in one case's results, in report order."""
    order = ["oracle-fixed", *sorted((m for m in results if m.startswith("schedule-K")),
                                     key=lambda m: int(m.removeprefix("schedule-K"))),
             "residual"]
    return [m for m in order if m in results]


def best_oracle(results: dict[str, dict[str, Any]]) -> str:
    """The oracle method with the lowest J on one case."""
    return min(oracle_methods(results), key=lambda m: results[m]["J"])


def removed(j_fixed: float, j_oracle: float) -> float:
    """Fraction of the fixed gains' J an oracle removes: 1 - J_oracle / J_fixed."""
    return 1.0 - j_oracle / j_fixed


def _fmt(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}f}"


def _pct(v: float) -> str:
    return f"{100 * v:+.1f} %".replace("+-", "-") if v < 0 else f"{100 * v:.1f} %"


def write_csv(path: Path, tables: dict[str, dict[str, dict[str, dict[str, Any]]]]) -> None:
    """One row per (suite, case, method): J, smoothed J, parts, evaluations, wall time."""
    import csv

    cols = ["suite", "case", "method", "J", "smoothed_J", "smoothed_std", *PARTS,
            "removed", "removed_smoothed", "evaluations", "wall_s"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for suite, cases in tables.items():
            for case_id, res in cases.items():
                fixed = res["fixed"]
                for method in ("fixed", *oracle_methods(res), "floor"):
                    if method not in res:
                        continue
                    r = res[method]
                    parts = r.get("parts", {})
                    row = [suite, case_id, method, r["J"], r.get("smoothed_J", ""),
                           r.get("smoothed_std", ""),
                           *[parts.get(k, r.get(k, "")) for k in PARTS],
                           removed(fixed["J"], r["J"]),
                           (removed(fixed["smoothed_J"], r["smoothed_J"])
                            if "smoothed_J" in r else ""),
                           r.get("evaluations", ""), r.get("wall_s", "")]
                    w.writerow(row)


def plot_costs(path: Path, cases: dict[str, dict[str, Any]], title: str) -> None:
    """Bars per case of J / J_fixed of every method, the flow-limit floor as a marker."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(cases)
    methods = ["fixed", *oracle_methods(cases[ids[0]])]
    width = 0.8 / len(methods)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.3 * len(ids) + 2), 5.2))
    for m, method in enumerate(methods):
        vals = [cases[c][method]["J"] / cases[c]["fixed"]["J"] if method in cases[c]
                else np.nan for c in ids]
        xs = np.arange(len(ids)) + (m - (len(methods) - 1) / 2) * width
        ax.bar(xs, vals, width, label=method_label(method))
        sm = [cases[c][method]["smoothed_J"] / cases[c]["fixed"]["smoothed_J"]
              if method in cases[c] else np.nan for c in ids]
        ax.plot(xs, sm, "k_", markersize=8, label="smoothed J (same ratio)" if m == 0 else None)
    floors = [cases[c]["floor"]["J"] / cases[c]["fixed"]["J"] if "floor" in cases[c] else np.nan
              for c in ids]
    ax.plot(np.arange(len(ids)), floors, "rv", label="flow-limit floor (tracking + sync)")
    ax.axhline(0.9, color="grey", ls="--", lw=1, label="10 % below fixed")
    ax.set_xticks(np.arange(len(ids)), ids, rotation=20, ha="right")
    ax.set_ylabel("J / J of the fixed gains")
    ax.set_title(title, fontsize=10)
    ax.set_ylim(0, 1.1)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_schedule(path: Path, suite: str, case_id: str, res: dict[str, Any],
                  fixed: np.ndarray) -> None:
    """The oracle schedules' gains (relative to the fixed gains) over time against the
    case's leg demands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    solver = Solver()
    rc = get_suite(suite).realize(case_index(suite, case_id))
    legs = sample_demand(rc.scenario, rc.plant, solver).legs
    t = np.arange(legs.shape[0]) * solver.control_period
    names = layout_for(CONTROLLER, LAYOUT).names
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True,
                             gridspec_kw={"height_ratios": [1, 1.6]})
    for c in range(3):
        axes[0].plot(t, 1e3 * legs[:, c], lw=1, label=f"leg {c + 1}")
    axes[0].set_ylabel("leg demand, mm")
    axes[0].legend(fontsize=7, ncol=3)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    sched = sorted((m for m in res if m.startswith("schedule-K")
                    and int(m.removeprefix("schedule-K")) > 1),
                   key=lambda m: int(m.removeprefix("schedule-K")))[-2:]
    styles = ["-", "--", ":"]
    for si, method in enumerate(reversed(sched)):
        r = res[method]
        g = np.array(r["gains"])  # (K, 4)
        k = g.shape[0]
        n_dec, ds = r["n_decisions"], r["decision_s"]
        seg = (np.arange(n_dec) * k) // n_dec
        td = np.arange(n_dec + 1) * ds
        for j in range(4):
            ratio = np.append(g[seg, j], g[seg[-1], j]) / fixed[j]
            axes[1].step(td, ratio, where="post", color=colors[j],
                         ls=styles[si % len(styles)], lw=1.4 if si == 0 else 1,
                         label=f"{names[j]} ({method_label(method)})")
    of = np.array(res["oracle-fixed"]["gains"]) / fixed
    for j in range(4):
        axes[1].axhline(of[j], color=colors[j], lw=0.6, alpha=0.6)
    axes[1].set_yscale("log", base=2)
    axes[1].set_ylabel("gain / fixed gain (thin: oracle fixed)")
    axes[1].set_xlabel("t, s")
    axes[1].legend(fontsize=6, ncol=2)
    fig.suptitle(f"{suite} {case_id}: hindsight gain schedules")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_convergence(path: Path, cases: dict[str, dict[str, Any]]) -> None:
    """Best J / J_fixed against rollouts of every search, one panel per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(cases)
    cols = min(3, len(ids))
    rows = -(-len(ids) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, c in zip(axes.ravel(), ids, strict=False):
        j0 = cases[c]["fixed"]["J"]
        for method in oracle_methods(cases[c]):
            h = np.array(cases[c][method]["history"])
            ax.plot(h[:, 0], h[:, 1] / j0, label=method_label(method))
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("rollouts")
        ax.set_ylabel("best J / J fixed")
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(ids):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _iqm(values: Sequence[float]) -> float:
    from pneuma_gym.stats import iqm

    return iqm(np.asarray(values, dtype=float)[None, :])


def _still_improving(rec: dict[str, Any]) -> str:
    """How the best J of a search went over its second half (a search still improving at
    its end is a conservative figure)."""
    h = np.array(rec["history"])
    half = h[h[:, 0] <= h[-1, 0] / 2][-1]
    return (f"best J {half[1]:.3f} after {half[0]:.0f} rollouts, {h[-1, 1]:.3f} after "
            f"{h[-1, 0]:.0f}")


def _schedules(res: dict[str, Any]) -> list[str]:
    return [m for m in res if m.startswith("schedule-K")
            and int(m.removeprefix("schedule-K")) > 1]


def reading_lines(main: dict[str, dict[str, Any]], whole: dict[str, dict[str, Any]],
                  quick: dict[str, dict[str, Any]], target: float = 0.10,
                  baseline_iqm: float | None = None) -> list[str]:
    """The report's summary: what the oracles remove, split into per-case constant gains
    and time variation, against the target fraction ``target``; the flow-limit share; the
    residual oracle. ``baseline_iqm``: IQM of every train-tuned seed on every case (the
    issue's reference), if known."""
    out = ["## Reading", ""]
    if main:
        rows = []
        for c, res in main.items():
            f = res["fixed"]
            const = min(("oracle-fixed", "schedule-K1"),
                        key=lambda m: res[m]["smoothed_J"] if m in res else np.inf)
            sched = min(_schedules(res), key=lambda m: res[m]["smoothed_J"], default=None)
            b = best_oracle(res)
            rows.append((c, removed(f["J"], res[b]["J"]),
                         removed(f["smoothed_J"], res[b]["smoothed_J"]),
                         removed(f["smoothed_J"], res[const]["smoothed_J"]),
                         (removed(res[const]["smoothed_J"], res[sched]["smoothed_J"])
                          if sched else np.nan)))
        raw = np.array([r[1] for r in rows])
        sm = np.array([r[2] for r in rows])
        const_part = np.array([r[3] for r in rows])
        sched_part = np.array([r[4] for r in rows])
        out += [f"* **With hindsight, on the {len(rows)} cases with every oracle, the best "
                f"oracle removes {_pct(float(raw.mean()))} of the fixed gains' J per case on "
                f"average** (from {_pct(float(raw.min()))} to {_pct(float(raw.max()))}; "
                f"{_pct(float(sm.mean()))} in smoothed J, i.e. without the lottery of the "
                "gains' chaotic sensitivity). Per case: " + ", ".join(
                    f"{c} {_pct(r)} ({_pct(q)} smoothed)" for c, r, q, _, _ in rows) + ".",
                f"* Most of it is per-case *constant* gains: the best constant gains (oracle "
                f"fixed, or the best constant schedule within the env's bounds) remove "
                f"{_pct(float(const_part.mean()))} of the smoothed J on average; varying the "
                f"gains over time (the best schedule against that constant) removes a further "
                f"{_pct(float(np.nanmean(sched_part)))} of what is left (per case: "
                + ", ".join(f"{c} {_pct(q)}" for c, _, _, _, q in rows) + ")."]
    if main:
        spread = {c: res["fixed"]["smoothed_std"] / res["fixed"]["smoothed_J"]
                  for c, res in main.items()}
        luck = {c: max(res[m]["smoothed_J"] / res[m]["J"] - 1.0 for m in oracle_methods(res))
                for c, res in main.items()}
        worst = max(luck, key=luck.get)
        out += [f"* The lottery: J of 16 copies of the fixed gains moved by ~1e-6 scatters by "
                f"{_pct(float(np.mean(list(spread.values()))))} (std / mean) on average ("
                + ", ".join(f"{c} {_pct(v)}" for c, v in spread.items()) + "); the oracles' "
                f"raw J lie up to {_pct(luck[worst])} below their own smoothed J ({worst}). "
                "Only the smoothed part is structure a policy could aim at."]
    if whole:
        jf = [r["fixed"]["J"] for r in whole.values()]
        jb = [min([r["oracle-fixed"]["J"]]
                  + ([main[c][best_oracle(main[c])]["J"]] if c in main else []))
              for c, r in whole.items()]
        jf_s = [r["fixed"]["smoothed_J"] for r in whole.values()]
        jb_s = [min([r["oracle-fixed"]["smoothed_J"]]
                    + ([main[c][m]["smoothed_J"] for m in oracle_methods(main[c])]
                       if c in main else []))
                for c, r in whole.items()]
        r_iqm = removed(_iqm(jf), _iqm(jb))
        r_iqm_s = removed(_iqm(jf_s), _iqm(jb_s))
        verdict = ("short of" if r_iqm < target else "above")
        out += [f"* On the whole test suite, the IQM over cases of the fixed gains' J is "
                f"{_iqm(jf):.3f}; the best per-case oracle (oracle fixed gains where no schedule "
                f"was searched) brings it to {_iqm(jb):.3f}: "
                f"{_pct(r_iqm)}, {verdict} the {100 * target:.0f} % target, *with hindsight* "
                "and with the per-case oracles tuned on the very case they are scored on "
                f"(smoothed: {_iqm(jf_s):.3f} -> {_iqm(jb_s):.3f}, {_pct(r_iqm_s)}). A causal "
                "agent, which has to infer the case from what it observes and cannot buy "
                "lottery tickets, can only get less."]
        if baseline_iqm is not None:
            bar = (1.0 - target) * baseline_iqm
            out += [f"* Against issue 12's own reference, the IQM over the 5 train-tuned "
                    f"seeds x 16 cases ({baseline_iqm:.3f}), the target is an IQM of at most "
                    f"{bar:.3f}. The chosen seed alone already scores {_iqm(jf):.3f} "
                    f"({_pct(removed(baseline_iqm, _iqm(jf)))} below the reference: model "
                    "selection on val-v0 is worth that much); the best per-case oracle "
                    f"scores {_iqm(jb):.3f} ({_iqm(jb_s):.3f} smoothed), "
                    f"{_pct(removed(baseline_iqm, _iqm(jb)))} below the reference. An agent "
                    f"scheduling around the chosen gains has to capture "
                    f"{_pct((_iqm(jf) - bar) / (_iqm(jf) - _iqm(jb)))} of the hindsight "
                    f"improvement ({_pct((_iqm(jf_s) - bar) / (_iqm(jf_s) - _iqm(jb_s)))} of "
                    f"the smoothed one) to reach {bar:.3f}; to beat the chosen gains "
                    f"themselves by 10 % it needs {_pct(target / max(r_iqm, 1e-12))} "
                    f"({_pct(target / max(r_iqm_s, 1e-12))} smoothed)."]
        fl = [(c, r["floor"]["J"], r["fixed"]["parts"]["tracking_mm"]
               + r["fixed"]["parts"]["sync_mm"], r["floor"]["jumps"],
               r["floor"]["demand_peak_speed"], float(np.mean(r["floor"]["v_dn"])))
              for c, r in whole.items() if "floor" in r]
        steps = [x for x in fl if x[3] > 0]
        smooth = [x for x in fl if x[3] == 0]
        if steps and smooth:
            share = float(np.mean([x[1] / x[2] for x in steps]))
            out += [f"* The flow limit: on the {len(steps)} cases with demand steps, the "
                    f"rate-limited follower's floor is {_pct(share)}"
                    " of the fixed gains' tracking + sync on average ("
                    + ", ".join(f"{x[0]} {_pct(x[1] / x[2])}" for x in steps) + "): that "
                    "much of their J is the lag of a piston that cannot move faster than "
                    f"~{np.mean([x[5] for x in fl]):.2f} m/s (retracting) with its valve fully "
                    f"open, which no gains can remove. On the {len(smooth)} smooth cases the "
                    "demand never asks more than "
                    f"{max(x[4] for x in smooth):.3f} m/s, a fraction of that speed, and the "
                    "floor is only the follower's one-tick lag ("
                    + ", ".join(f"{x[0]} {_pct(x[1] / x[2])}" for x in smooth)
                    + " of the fixed gains' tracking + sync): their J is controller error, "
                    "not a flow limit."]
    for c, res in quick.items():
        if "residual" not in res:
            continue
        gain_best = min(res[m]["J"] for m in oracle_methods(res) if m != "residual")
        line = (f"* Residual valve commands with hindsight ({c}, short case): J "
                f"{res['residual']['J']:.3f} against {gain_best:.3f} for the best gain "
                f"oracle and {res['fixed']['J']:.3f} for the fixed gains"
                + (f", flow-limit floor {res['floor']['J']:.3f}" if "floor" in res else ""))
        if "floor" in res and gain_best > res["floor"]["J"]:
            closed = (gain_best - res["residual"]["J"]) / (gain_best - res["floor"]["J"])
            line += (f": the valves, driven with hindsight, close {_pct(closed)} of the gap "
                     "between the best gains and the flow-limit floor, so that part of J is "
                     "set by the controller's structure (a PI on each pair cannot command "
                     "what the valve could do), not by the valve's flow limit")
        out += [line + " (" + _still_improving(res["residual"]) + ")."]
    return [*out, ""]


def write_report(results_dir: Path, *, suite: str, main: dict[str, dict[str, Any]],
                 whole: dict[str, dict[str, Any]], quick_suite: str,
                 quick: dict[str, dict[str, Any]], choice: FixedChoice, settings: Settings,
                 command: str, schedule_case: str | None,
                 baseline_iqm: float | None = None) -> Path:
    """Write ``oracle.md``, ``oracle.csv`` and the figures under ``results_dir/oracle``.

    Parameters
    ----------
    main : dict
        case id -> method -> result, the cases with every oracle (``suite``).
    whole : dict
        case id -> method -> result, every case of ``suite`` with fixed and oracle fixed.
    quick : dict
        case id -> method -> result on ``quick_suite`` (residual cases); may be empty.
    schedule_case : str or None
        The case whose schedules are drawn (None: the one the schedules improve most).
    baseline_iqm : float or None
        IQM over (every train-tuned candidate x every case of ``suite``), issue 12's
        reference.

    Returns
    -------
    Path
        The markdown file.
    """
    results_dir = Path(results_dir)
    fig_dir = results_dir / "oracle"
    fig_dir.mkdir(parents=True, exist_ok=True)
    write_csv(results_dir / "oracle.csv", {suite: {**whole, **main},
                                           **({quick_suite: quick} if quick else {})})
    figs = []
    if main:
        plot_costs(fig_dir / "costs.png", main, f"{suite}: hindsight oracles")
        plot_convergence(fig_dir / "convergence.png", main)
        figs += ["costs.png", "convergence.png"]
        if schedule_case is None:
            schedule_case = max(main, key=lambda c: removed(
                main[c]["fixed"]["J"], min(main[c][m]["J"] for m in main[c]
                                           if m.startswith("schedule-K"))))
        plot_schedule(fig_dir / "schedule.png", suite, schedule_case, main[schedule_case],
                      choice.gains)
        figs.append("schedule.png")
    if quick:
        plot_costs(fig_dir / "costs_quick.png", quick, f"{quick_suite}: with residual valve "
                   "commands")
        figs.append("costs_quick.png")

    everything = [r for tab in (main, whole, quick) for res in tab.values()
                  for r in res.values()]
    total_s = sum(r.get("wall_s", 0.0) for r in
                  {id(r): r for r in everything}.values())
    names = layout_for(CONTROLLER, LAYOUT).names
    L: list[str] = []
    L += ["# How much can any gain scheduler win? Hindsight oracles on the test suite", "",
          f"Generated by `{command}` ({total_s / 60:.0f} min of compute on this 2-core "
          "machine, shared with other jobs; cached per case and method under `--out`).",
          "Module and definitions: `agents/oracle.py` (its docstring says what each number "
          "means). Issue 12 asks a GainScheduling-v0 agent to beat the train-tuned fixed "
          "gains by 10 % in J on `test-v0`; these oracles know each test case in advance "
          "and are tuned on it alone, so they are *achievable-with-hindsight* figures: an "
          "upper bound on what a causal controller of the same structure can win, up to "
          "the local search's optimality.", ""]
    L += ["## Setup", "",
          f"* Fixed gains: `{choice.name}` of the CMA-ES runs on `train-v0` (lowest "
          "`val-v0` J among "
          + ", ".join(f"{n} {v:.4f}" for n, v in choice.val_costs.items()) + "): "
          + ", ".join(f"{n} = {g:.4g}" for n, g in zip(names, choice.gains, strict=True))
          + ".",
          f"* Oracle fixed: CMA-ES on the case alone over the 4 normalised gains (full "
          f"layout bounds), {settings.fixed_budget} rollouts, popsize "
          f"{settings.fixed_popsize}, warm start at the fixed gains.",
          "* Oracle schedule K: CMA-ES over K equal piecewise-constant segments of the 4 "
          f"GainScheduling-v0 actions (gains = fixed * {settings.max_scale:g} ** a, "
          "a in [-1, 1], clipped to the layout bounds, decisions every 50 ms), played "
          "through the native vector env (`suite_case` resets); budgets "
          + ", ".join(f"K={k}: {settings.schedule_budget[k]} rollouts (popsize "
                      f"{settings.schedule_popsize[k]})" for k in settings.segments)
          + ". The first batch holds the fixed gains (all zeros: the warm start), the "
          "oracle-fixed gains as the nearest constant schedule within the bounds, and every "
          "coarser schedule's solution; CMA-ES starts at the best of them.",
          "* Smoothed J: the mean J of "
          f"{settings.smooth_n} copies of a solution moved by {settings.smooth_eps:g} (in "
          "normalised gains or actions; relative gain changes of ~1e-6). J of this plant "
          "is not continuous in the gains: on the step cases a change of 1e-8 in one gain "
          "moves J by a few percent (a piston sticks or slips one tick earlier and the rest "
          "of the run differs), so a search on one case also buys lottery tickets. The "
          "smoothed J is what the structure (gains, schedule) is worth; `removed` compares "
          "J, `removed (smoothed)` the smoothed J of both sides.",
          "* Flow-limit floor: tracking + sync of a rate-limited follower (each leg and each "
          "pair difference moving toward its demand at the largest speed the case's plant "
          "reaches with the valve fully open, acceleration ignored, no preview): an "
          "optimistic floor of the lag that no error-driven controller, whatever its gains "
          "or their schedule, can avoid.",
          "* Limits of the bound: the searches are local (CMA-ES from the fixed gains) and "
          "optimise the raw J; the schedules have K segments while the env decides every "
          "50 ms (compare K = 8 with K = 20 for what finer schedules add). Where a search "
          "was still improving when its budget ran out (the convergence figure), its figure "
          "is conservative: more rollouts would remove more, never less.", ""]

    L += reading_lines(main, whole, quick, baseline_iqm=baseline_iqm)
    if main:
        methods = ["fixed", *oracle_methods(next(iter(main.values())))]
        L += [f"## Per case ({suite})", "",
              "J (lower is better); `removed` = 1 - J(best oracle) / J(fixed).", "",
              "| case | " + " | ".join(method_label(m) for m in methods)
              + " | best | removed | removed (smoothed) | floor |",
              "|---" * (len(methods) + 5) + "|"]
        fr, frs = [], []
        for c, res in main.items():
            b = best_oracle(res)
            r_raw = removed(res["fixed"]["J"], res[b]["J"])
            r_sm = removed(res["fixed"]["smoothed_J"], res[b]["smoothed_J"])
            fr.append(r_raw)
            frs.append(r_sm)
            L.append(f"| {c} | " + " | ".join(_fmt(res[m]["J"]) if m in res else "—"
                                              for m in methods)
                     + f" | {method_label(b)} | {_pct(r_raw)} | {_pct(r_sm)} | "
                     + (_fmt(res["floor"]["J"]) if "floor" in res else "—") + " |")
        mean_fixed = np.mean([res["fixed"]["J"] for res in main.values()])
        mean_best = np.mean([res[best_oracle(res)]["J"] for res in main.values()])
        L += ["", f"Over these {len(main)} cases the best oracle removes "
              f"{_pct(float(np.mean(fr)))} of J on average per case "
              f"({_pct(float(np.mean(frs)))} smoothed), and {_pct(removed(mean_fixed, mean_best))} "
              f"of their mean J ({mean_fixed:.3f} -> {mean_best:.3f}).", ""]
        L += ["### The parts of J", "",
              "tracking and sync in mm, chatter x 0.1 and end-stop fraction x 10 as they "
              "enter J; fixed -> best oracle, and the flow-limit floor.", "",
              "| case | tracking | sync | 0.1 chatter | 10 end-stop | floor tracking | "
              "floor sync |", "|---|---|---|---|---|---|---|"]
        for c, res in main.items():
            f, b = res["fixed"]["parts"], res[best_oracle(res)]["parts"]
            fl = res.get("floor", {})
            L.append(f"| {c} | {f['tracking_mm']:.3f} -> {b['tracking_mm']:.3f} | "
                     f"{f['sync_mm']:.3f} -> {b['sync_mm']:.3f} | "
                     f"{0.1 * f['chatter']:.4f} -> {0.1 * b['chatter']:.4f} | "
                     f"{10 * f['end_stop_fraction']:.3f} -> {10 * b['end_stop_fraction']:.3f}"
                     f" | {fl.get('tracking_mm', float('nan')):.3f} | "
                     f"{fl.get('sync_mm', float('nan')):.3f} |")
        L += ["", "Search effort per case: "
              + "; ".join(f"{c}: " + ", ".join(
                  f"{method_label(m)} {res[m]['evaluations']} rollouts "
                  f"{res[m]['wall_s']:.0f} s" for m in oracle_methods(res))
                  for c, res in main.items()) + ".", ""]

    if whole:
        L += [f"## The whole suite: fixed vs oracle fixed gains ({suite})", "",
              "| case | fixed J | smoothed | oracle fixed J | smoothed | removed | removed "
              "(smoothed) | best J of any oracle run | flow-limit floor |",
              "|---|---|---|---|---|---|---|---|---|"]
        jf, jo, jb, jl = [], [], [], []
        for c, res in whole.items():
            f_sm, o_sm = res["fixed"]["smoothed_J"], res["oracle-fixed"]["smoothed_J"]
            best_any = min([res["oracle-fixed"]["J"]]
                           + ([main[c][best_oracle(main[c])]["J"]] if c in main else []))
            jf.append(res["fixed"]["J"])
            jo.append(res["oracle-fixed"]["J"])
            jb.append(best_any)
            L.append(f"| {c} | {_fmt(res['fixed']['J'])} | {_fmt(res['fixed']['smoothed_J'])}"
                     f" | {_fmt(res['oracle-fixed']['J'])} | "
                     f"{_fmt(res['oracle-fixed']['smoothed_J'])} | "
                     f"{_pct(removed(res['fixed']['J'], res['oracle-fixed']['J']))} | "
                     f"{_pct(removed(f_sm, o_sm))}"
                     f" | {_fmt(best_any)} | "
                     + (_fmt(res["floor"]["J"]) if "floor" in res else "—") + " |")
            jl.append(res["floor"]["J"] if "floor" in res else np.nan)
        L += [f"| **mean** | {np.mean(jf):.3f} | | {np.mean(jo):.3f} | | "
              f"{_pct(removed(np.mean(jf), np.mean(jo)))} | | {np.mean(jb):.3f} | "
              f"{np.mean(jl):.3f} |",
              f"| **IQM over cases** | {_iqm(jf):.3f} | | {_iqm(jo):.3f} | | "
              f"{_pct(removed(_iqm(jf), _iqm(jo)))} | | {_iqm(jb):.3f} | {_iqm(jl):.3f} |",
              "",
              f"The IQM of the target (issue 12: interquartile mean over 5 seeds x 16 cases) "
              f"trims the four highest and four lowest of these 16 cases; for the single "
              f"chosen fixed gain vector it is {_iqm(jf):.3f}. With the best oracle per case "
              f"(oracle fixed, or the best schedule where one was run) it is "
              f"{_iqm(jb):.3f}: {_pct(removed(_iqm(jf), _iqm(jb)))} of it removed with "
              "hindsight.", ""]
        check = [abs(res["fixed"]["env_J"] - res["fixed"]["J"]) / res["fixed"]["J"]
                 for res in whole.values() if "env_J" in res["fixed"]]
        if check:
            L += [f"Consistency check: the fixed gains played through GainScheduling-v0 "
                  f"(action 0 throughout, episode J rebuilt from the interval infos) give "
                  f"`evaluate_suite`'s J on every case to a relative {max(check):.1e}.", ""]

    if main:
        L += ["## Flow limit: how fast can a leg follow?", "",
              "Largest piston speed with the valve fully open on the case's plant (open "
              "loop over the whole stroke) against the demand's largest leg speed between "
              "jumps; `jumps` counts the demand's steps (> 1 mm in one tick).", "",
              "| case | demand peak speed, m/s | jumps | extend max, m/s | retract max, m/s |"
              " floor J | fixed tracking + sync | floor share |",
              "|---|---|---|---|---|---|---|---|"]
        for c, res in main.items():
            fl = res.get("floor")
            if fl is None:
                continue
            f = res["fixed"]["parts"]
            ts = f["tracking_mm"] + f["sync_mm"]
            L.append(f"| {c} | {fl['demand_peak_speed']:.3f} | {fl['jumps']} | "
                     f"{np.mean(fl['v_up']):.3f} | {np.mean(fl['v_dn']):.3f} | "
                     f"{fl['J']:.3f} | {ts:.3f} | {_pct(fl['J'] / ts)} |")
        L.append("")

    if quick:
        qm = ["fixed", *oracle_methods(next(iter(quick.values())))]
        L += [f"## Residual valve commands with hindsight ({quick_suite})", "",
              "The same oracles on short cases, plus piecewise-linear residual valve "
              f"commands (knots every {settings.knot_s:g} s, residual scale "
              f"{settings.residual_scale:g}: any command in [-1, 1] is reachable) added to "
              f"the fixed-gain controller through ValveControl-v0, {settings.residual_budget}"
              " rollouts.", "",
              "| case | " + " | ".join(method_label(m) for m in qm) + " | floor |",
              "|---" * (len(qm) + 2) + "|"]
        for c, res in quick.items():
            L.append(f"| {c} | " + " | ".join(
                f"{_fmt(res[m]['J'])} ({_fmt(res[m]['smoothed_J'])})" if m in res else "—"
                for m in qm) + " | " + (_fmt(res["floor"]["J"]) if "floor" in res else "—")
                + " |")
        L += ["", "J (smoothed J in brackets).", ""]
        for c, res in quick.items():
            if "residual" in res:
                p = res["residual"]["parts"]
                L += [f"* {c}: residual oracle J {res['residual']['J']:.3f} = tracking "
                      f"{p['tracking_mm']:.3f} + sync {p['sync_mm']:.3f} + 0.1 x chatter "
                      f"{p['chatter']:.4f} + 10 x end-stop {p['end_stop_fraction']:.3f}; "
                      f"fixed {res['fixed']['J']:.3f}, floor "
                      + (f"{res['floor']['J']:.3f}" if "floor" in res else "—") + "; "
                      + _still_improving(res["residual"]) + "."]
        L.append("")

    L += ["## Figures", ""] + [f"![{f}](oracle/{f})" for f in figs] + [""]
    md = results_dir / "oracle.md"
    md.write_text("\n".join(L))
    return md


# --- command line --------------------------------------------------------------------------
DEFAULT_CASES = ("heave-steps", "paper-single-0.5", "roll", "pitch-square", "roll-pitch",
                 "random-smooth-a")


#: the largest --seed: CMA-ES seeds itself with seed + 1, below 2**32 (numpy's legacy seeding)
MAX_SEED = 2**32 - 2


class OracleArgsError(ValueError):
    """A bad command-line value of ``python -m agents.oracle`` (exit status 2)."""


def _ints(text: str, flag: str = "--segments", lo: int = 1) -> tuple[int, ...]:
    """The comma-separated whole numbers ``text`` of ``flag``, each >= ``lo``."""
    values = []
    for item in text.split(","):
        if not item.strip():
            continue
        try:
            value = int(item)
        except ValueError:
            raise OracleArgsError(f"{flag} {text!r}: {item.strip()!r} is not a whole "
                                  "number") from None
        if value < lo:
            raise OracleArgsError(f"{flag} {text!r}: {value} must be >= {lo}")
        values.append(value)
    if not values:
        raise OracleArgsError(f"{flag} {text!r} holds no number")
    return tuple(values)


def check_args(args: argparse.Namespace) -> tuple[Settings, list[str], list[str]]:
    """Every argument of ``main``, checked before anything is evaluated or written.

    Returns
    -------
    settings : Settings
    cases : list of str
        The case ids of ``--cases`` in ``--suite``.
    residual_cases : list of str
        The case ids of ``--residual-cases`` in ``--quick-suite`` (empty for 'none').

    Raises
    ------
    OracleArgsError
        A value that is not a whole number, a count < 1 (a population < 2), lists of
        different lengths, repeated segments, a seed outside [0, MAX_SEED], an unknown
        suite or case, a --schedule-case that is not one of --cases, a --fixed-dir
        without valid cooperative/shared gains, an --out or --results that cannot be a
        folder.
    """
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.toml_files import check_output_dir

    segments = _ints(args.segments)
    budgets = _ints(args.schedule_budget, "--schedule-budget")
    pops = _ints(args.schedule_popsize, "--schedule-popsize", lo=2)
    if not (len(segments) == len(budgets) == len(pops)):
        raise OracleArgsError("--segments, --schedule-budget and --schedule-popsize need "
                              "one value each per schedule")
    if len(set(segments)) != len(segments):
        raise OracleArgsError(f"--segments {args.segments!r} repeats a value")
    for flag, value in (("--fixed-budget", args.fixed_budget),
                        ("--residual-budget", args.residual_budget)):
        if value < 1:
            raise OracleArgsError(f"{flag} = {value} must be >= 1")
    if not 0 <= args.seed <= MAX_SEED:
        raise OracleArgsError(f"--seed = {args.seed} must be in [0, {MAX_SEED}]")
    try:
        for flag in ("--suite", "--quick-suite", "--val-suite"):
            get_suite(getattr(args, flag[2:].replace("-", "_")))
        suite = get_suite(args.suite)
        cases = [suite.case_ids[case_index(suite, c.strip())]
                 for c in args.cases.split(",") if c.strip()]
        if not cases:
            raise OracleArgsError(f"--cases {args.cases!r} names no case")
        quick = get_suite(args.quick_suite)
        residual = [] if args.residual_cases.strip().lower() == "none" else [
            quick.case_ids[case_index(quick, c.strip())]
            for c in args.residual_cases.split(",") if c.strip()]
        if args.schedule_case is not None and args.schedule_case not in cases:
            raise OracleArgsError(f"--schedule-case {args.schedule_case!r} is not one of "
                                  f"--cases: {', '.join(cases)}")
        load_fixed_candidates(args.fixed_dir)
        check_output_dir(args.out, "--out", OracleArgsError)
        check_output_dir(args.results, "--results", OracleArgsError)
    except (ParameterError, FileNotFoundError) as exc:
        raise OracleArgsError(str(exc)) from None
    except ValueError as exc:  # case_index, load_fixed_candidates
        raise OracleArgsError(str(exc)) from None
    settings = Settings(seed=args.seed, fixed_budget=args.fixed_budget,
                        segments=tuple(sorted(segments)),
                        schedule_budget=dict(zip(segments, budgets, strict=True)),
                        schedule_popsize=dict(zip(segments, pops, strict=True)),
                        residual_budget=args.residual_budget)
    return settings, cases, residual


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m agents.oracle``."""
    p = argparse.ArgumentParser(prog="python -m agents.oracle", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", default="test-v0")
    p.add_argument("--cases", default=",".join(DEFAULT_CASES),
                   help="comma-separated case ids (or indices) that get every oracle")
    p.add_argument("--whole-suite", action=argparse.BooleanOptionalAction, default=True,
                   help="fixed and oracle fixed gains on every case of --suite too")
    p.add_argument("--quick-suite", default="test-v0-quick")
    p.add_argument("--residual-cases", default="paper-single-0.5",
                   help="cases of --quick-suite for the residual oracle ('none' to skip)")
    p.add_argument("--fixed-dir", type=Path, default=Path("runs/bench/runs/cooperative-shared"),
                   help="folder of the cmaes-s*/best_gains.json of the train-tuned gains")
    p.add_argument("--val-suite", default="val-v0")
    p.add_argument("--segments", default="1,8,20")
    p.add_argument("--schedule-budget", default="360,3000,4000",
                   help="rollouts per schedule search, one per --segments entry")
    p.add_argument("--schedule-popsize", default="12,32,32")
    p.add_argument("--fixed-budget", type=int, default=480)
    p.add_argument("--residual-budget", type=int, default=6000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--schedule-case", default=None,
                   help="case whose schedule is drawn (default: the most improved)")
    p.add_argument("--out", type=Path, default=Path("runs/oracle"))
    p.add_argument("--results", type=Path, default=Path("results"))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the oracles the arguments ask for (reusing cached results) and write the report.

    Returns the exit status: 0, or 2 for a bad argument (one line on stderr, nothing
    evaluated or written; :func:`check_args`)."""
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()

    def log(line: str) -> None:
        print(f"{time.perf_counter() - t0:7.0f} s  {line}", flush=True)

    try:
        settings, cases, residual_cases = check_args(args)
    except OracleArgsError as exc:
        print(f"python -m agents.oracle: error: {exc}", file=sys.stderr)
        return 2
    candidates = load_fixed_candidates(args.fixed_dir)
    choice = choose_fixed(candidates, args.val_suite)
    from pneuma_gym.stats import iqm

    baseline_iqm = iqm(evaluate_suite(CONTROLLER, np.array([g for _, g in candidates]),
                                      args.suite, layout=LAYOUT).per_case)
    log(f"fixed gains: {choice.name} (val J " + ", ".join(
        f"{n} {v:.4f}" for n, v in choice.val_costs.items()) + ")")
    gain_methods = ["fixed", "oracle-fixed", *[f"schedule-K{k}" for k in settings.segments]]

    def run_all(study: Study, cases: Sequence[str], methods: Sequence[str]
                ) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for c in cases:
            i = case_index(study.suite, c)
            cid = get_suite(study.suite).case_ids[i]
            out[cid] = {m: study.run(i, m) for m in methods}
        return out

    study = Study(args.suite, choice.gains, args.out, settings, log)
    main_res = run_all(study, cases, [*gain_methods, "floor"])
    whole = (run_all(study, list(get_suite(args.suite).case_ids),
                     ["fixed", "oracle-fixed", "floor"])
             if args.whole_suite else {})
    study.close()
    quick: dict[str, dict[str, Any]] = {}
    if residual_cases:
        qstudy = Study(args.quick_suite, choice.gains, args.out, settings, log)
        quick = run_all(qstudy, residual_cases, [*gain_methods, "residual", "floor"])
        qstudy.close()
    command = "python -m agents.oracle " + " ".join(sys.argv[1:] if argv is None else argv)
    md = write_report(args.results, suite=args.suite, main=main_res, whole=whole,
                      quick_suite=args.quick_suite, quick=quick, choice=choice,
                      settings=settings, command=command.strip(),
                      schedule_case=args.schedule_case, baseline_iqm=baseline_iqm)
    log(f"wrote {md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
