"""Gain schedules and residual valve commands played through the native vector envs.

An open-loop action sequence per row is played on one suite case through
``GainScheduling-v0`` or ``ValveControl-v0`` (:func:`play`, J rebuilt from the interval
infos); a schedule is K piecewise-constant segments of the env's gain actions
(:class:`ScheduleObjective`), a residual piecewise-linear knots of valve commands
(:class:`ResidualObjective`); :func:`oracle_schedule` and :func:`oracle_residual` tune them
on one case with :func:`~agents.oracle_search.cma_search`. What the numbers mean:
:mod:`agents.oracle`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

import pneuma_gym  # noqa: F401  (registers the environments)
from agents.oracle_search import CONTROLLER, LAYOUT, PARTS, Costs, SearchResult, cma_search
from pneuma_gym.cost import CostWeights
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.protocol import Suite, get_suite
from pneuma_gym.run_inputs import sample_demand

SCHEDULE_ENV = "PneumaGym/GainScheduling-v0"
VALVE_ENV = "PneumaGym/ValveControl-v0"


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


# --- the objectives -----------------------------------------------------------------------------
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
