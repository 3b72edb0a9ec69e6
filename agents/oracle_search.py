"""The CMA-ES search of the hindsight oracles (:mod:`agents.oracle`) and what it searches.

The suite's cases and the train-tuned fixed gains (:func:`choose_fixed`), J and its parts
of P rollouts of one case (:class:`Costs`), CMA-ES in the box [-1, 1]^n
(:func:`cma_search`), the smoothed J of a solution (:func:`perturbed`) and the oracle
fixed gains, tuned on one case alone (:func:`oracle_fixed`). What every number means:
:mod:`agents.oracle`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.protocol import Suite, evaluate_suite, get_suite

CONTROLLER = "cooperative"
LAYOUT = "shared"
#: parts of J that the interval envs report per interval (effort has weight 0 by default)
PARTS = ("tracking_mm", "sync_mm", "chatter", "end_stop_fraction")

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


# --- the fixed-gain oracle ---------------------------------------------------------------------
def oracle_fixed(suite: str, index: int, fixed: np.ndarray, *, budget: int = 480,
                 popsize: int = 12, sigma0: float = 0.15, seed: int = 0,
                 progress: Callable[[str], None] | None = None) -> SearchResult:
    """CMA-ES over the normalised gains (4,) in [-1, 1] on case ``index`` alone, warm
    started at ``fixed`` (physical (4,)); ``x`` of the result is normalised
    (:meth:`~pneuma_gym.controllers.gains.GainLayout.from_normalized`)."""
    f = FixedObjective(suite, index)
    return cma_search(f, [f.layout.to_normalized(fixed)], sigma0=sigma0, popsize=popsize,
                      budget=budget, seed=seed, progress=progress)
