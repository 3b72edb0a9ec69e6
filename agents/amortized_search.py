"""The searches of the amortised-tuner benchmark (:mod:`agents.amortized`): the best
correction of the fixed gains for one context (the labels of the supervised tuner, and the
per-case hindsight search), the best correction for a whole family of contexts (the
per-family gains), and the GainTuning-v0 observation of every case of a suite.

Every search is over the actions of ``GainTuning-v0`` in scale mode: gains ``fixed *
MAX_SCALE ** a`` for ``a`` in [-1, 1]^4, clipped to the layout's bounds, the very space
the RL tuners act in, so a label is an action a tuner could have chosen. Results are
cached one JSON file per context (or family) with the settings that made them, so an
interrupted run resumes where it stopped and a run of other settings is not mixed in.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.oracle_search import cma_search
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.protocol import Suite, evaluate_suite, get_suite

CONTROLLER, LAYOUT = "cooperative", "shared"
#: gains = fixed * MAX_SCALE ** action: GainTuning-v0's default max_scale
MAX_SCALE = 4.0
#: CMA-ES's initial step, in action units (0.25: gains x/÷ 1.4)
SIGMA0 = 0.25


@dataclass(frozen=True)
class SearchSettings:
    """What a cached search result was made with (a result of other settings is redone).

    Attributes
    ----------
    fixed : tuple of float
        The fixed gains (4,) of action 0.
    budget : int
        Points evaluated per search (each point: one rollout per context searched).
    popsize : int
        CMA-ES points per generation.
    seed : int
        CMA-ES seed.
    """

    fixed: tuple[float, ...]
    budget: int
    popsize: int
    seed: int = 0

    def key(self) -> dict[str, Any]:
        return {"fixed": [float(v) for v in self.fixed], "budget": self.budget,
                "popsize": self.popsize, "seed": self.seed, "max_scale": MAX_SCALE,
                "sigma0": SIGMA0}


def gains_of(fixed: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Physical gains (..., 4) of scale-mode actions (..., 4) around ``fixed`` (4,), as
    GainTuning-v0 computes them (clipped to the layout's bounds)."""
    layout = layout_for(CONTROLLER, LAYOUT)
    a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
    return np.clip(np.asarray(fixed, dtype=float) * MAX_SCALE ** a, layout.lower,
                   layout.upper)


def sub_suite(suite: str | Suite, indices: Sequence[int]) -> Suite:
    """The suite restricted to the cases ``indices`` (same seeds and randomisation; a
    sample ``"<generator>@N"`` is renamed ``"<generator>@<len(indices)>"``, the only name
    its check allows: the cases are still those of ``indices``)."""
    s = get_suite(suite)
    cases = tuple(s.cases[i] for i in indices)
    name = s.name if s.generator is None else f"{s.generator}@{len(cases)}"
    return dataclasses.replace(s, name=name, cases=cases)


def suite_j(gains: np.ndarray, suite: str | Suite) -> np.ndarray:
    """J (M, cases) of M physical gain vectors (M, 4) on every case of ``suite``."""
    return evaluate_suite(CONTROLLER, np.atleast_2d(gains), suite, layout=LAYOUT).per_case


def per_case_j(gains: np.ndarray, suite: str | Suite) -> np.ndarray:
    """J (C, cases) of per-case gains (C, cases, 4): candidate ``c`` plays
    ``gains[c, i]`` on case ``i`` (all C candidates of a case in one parallel call)."""
    g = np.asarray(gains, dtype=float)
    s = get_suite(suite)
    out = np.empty(g.shape[:2])
    for i in range(len(s.cases)):
        out[:, i] = suite_j(g[:, i], sub_suite(s, [i]))[:, 0]
    return out


def observations(suite: str) -> np.ndarray:
    """The GainTuning-v0 observation (cases, 20) of every case of the suite named
    ``suite``: what a tuner sees before it chooses the case's gains (plant and scenario
    features)."""
    import gymnasium as gym

    import pneuma_gym  # noqa: F401  (registers the envs)

    s = get_suite(suite)
    env = gym.make("PneumaGym/GainTuning-v0", controller=CONTROLLER, gain_layout=LAYOUT,
                   suite=suite)
    try:
        return np.array([env.reset(options={"suite_case": i})[0]
                         for i in range(len(s.cases))])
    finally:
        env.close()


def _cached(path: Path, settings: SearchSettings) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # a file cut short by a kill: search again
    return rec if rec.get("settings") == settings.key() else None


def _store(path: Path, rec: dict[str, Any]) -> dict[str, Any]:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(rec, indent=1) + "\n")
    tmp.replace(path)  # atomic: a kill leaves the old file or the new one
    return rec


def search(objective: Callable[[np.ndarray], np.ndarray], settings: SearchSettings
           ) -> dict[str, Any]:
    """CMA-ES over scale-mode actions in [-1, 1]^4 from action 0 (the fixed gains).

    Parameters
    ----------
    objective : callable
        (P, 4) actions -> (P,) J to minimise.
    settings : SearchSettings

    Returns
    -------
    dict
        ``action`` (4,), ``j`` (best J), ``j_fixed`` (J of action 0), ``evaluations``,
        ``wall_s``, ``settings``.
    """
    from agents.oracle_search import Costs

    def f(x: np.ndarray) -> Costs:
        j = objective(x)
        return Costs(j, {}, np.zeros(len(j), dtype=bool))

    res = cma_search(f, [np.zeros(4)], sigma0=SIGMA0, popsize=settings.popsize,
                     budget=settings.budget, seed=settings.seed)
    return {"action": [float(v) for v in res.x], "j": res.cost, "j_fixed": res.start_cost,
            "evaluations": res.evaluations, "wall_s": res.wall_s,
            "settings": settings.key()}


def context_search(suite: str | Suite, index: int, settings: SearchSettings,
                   cache: Path) -> dict[str, Any]:
    """The best action for case ``index`` of ``suite`` alone (cached in ``cache``)."""
    s = get_suite(suite)
    case_id = s.cases[index].case_id
    path = cache / f"{case_id}.json"
    rec = _cached(path, settings)
    if rec is not None:
        return rec
    one = sub_suite(s, [index])
    fixed = np.array(settings.fixed)
    rec = search(lambda x: suite_j(gains_of(fixed, x), one)[:, 0], settings)
    return _store(path, {"case": case_id, **rec})


def family_search(suite: str | Suite, family: str, indices: Sequence[int],
                  settings: SearchSettings, cache: Path) -> dict[str, Any]:
    """The best action for the mean J over the cases ``indices`` of ``suite`` (one
    family's contexts), cached in ``cache/<family>.json``."""
    path = cache / f"{family}.json"
    rec = _cached(path, settings)
    if rec is not None and rec.get("cases") == len(indices):
        return rec
    part = sub_suite(suite, indices)
    fixed = np.array(settings.fixed)
    rec = search(lambda x: suite_j(gains_of(fixed, x), part).mean(axis=1), settings)
    return _store(path, {"family": family, "cases": len(indices), **rec})
