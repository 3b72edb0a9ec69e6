"""The figures and the Pareto table of a run folder.

* ``convergence.png``: every evaluation's J (the tuning objective) and the best so far,
  with the hand-tuned gains' J on the same objective as a reference line; the y axis
  spans the bulk of the evaluations, and those above it (failed rollouts among them) are
  drawn as markers on its edge, counted in the legend.
* ``pareto.csv`` / ``pareto.png`` (nsga2): the non-dominated evaluations of tracking
  against synchronisation error, each distinct point once with its trial numbers and
  physical gains; the axes span a robust range of the evaluations (quartiles plus three
  interquartile ranges) and points beyond it are drawn on the edge, counted in the legend.
* ``tuned_vs_hand_tuned.png``: the best and the hand-tuned gains tracking the reference
  case (first scenario, nominal plant), both on one axis per cylinder.

Only matplotlib's object API (Agg canvas) is used: no pyplot, no global backend change.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pneuma_gym.controllers.gains import GainLayout

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from pneuma_gym.rollout import Rollout
    from tuning.config import TuneConfig
    from tuning.search import Record

#: J of a failed rollout is 1000 x (2 - fraction completed): at least this much
FAILED_COST = 1e3


def _axes(size: tuple[float, float]) -> tuple[object, Axes]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(111)


def robust_upper(values: np.ndarray, floor: float | None = None) -> float:
    """An upper axis limit that the bulk of ``values`` fits under and outliers do not set.

    Parameters
    ----------
    values : numpy.ndarray
        (n,) finite values, n >= 1.
    floor : float, optional
        The limit is at least this (e.g. the largest value that must stay visible).

    Returns
    -------
    float
        min(max, Q3 + 3 IQR), at least ``floor``.
    """
    q1, q3 = np.percentile(values, [25, 75])
    hi = min(float(values.max()), float(q3 + 3.0 * (q3 - q1)))
    return max(hi, floor) if floor is not None else hi


def plot_convergence(path: Path, hist: list[Record], cfg: TuneConfig,
                     hand_tuned_cost: float | None = None) -> int:
    """Plot every evaluation's J and the best so far against the number of evaluations.

    Parameters
    ----------
    path : pathlib.Path
        PNG to write (``convergence.png``).
    hist : list of Record
        The evaluations, in trial order (not empty).
    cfg : TuneConfig
        The resolved run configuration (for the title).
    hand_tuned_cost : float, optional
        J of the hand-tuned gains on the same objective: a horizontal reference line.

    Returns
    -------
    int
        How many evaluations lie above the y axis (drawn as markers on its edge).
    """
    from tuning.config import cases_label

    costs = np.array([r.cost for r in hist])
    n = np.arange(1, len(costs) + 1)
    fig, ax = _axes((7, 4))
    finite = costs[costs < FAILED_COST]
    best = np.minimum.accumulate(costs)
    lo = float(min(finite.min(), hand_tuned_cost or np.inf)) if finite.size else 0.0
    hi = (robust_upper(finite, max(best[min(len(best) - 1, 2)], hand_tuned_cost or 0.0))
          if finite.size else FAILED_COST)
    top = hi + 0.05 * (hi - lo) if hi > lo else hi * 1.05 + 1e-9
    shown = costs <= top
    ax.plot(n[shown], costs[shown], ".", ms=3, alpha=0.4, label="evaluation")
    clipped = int((~shown).sum())
    if clipped:
        ax.plot(n[~shown], np.full(clipped, top), "^", ms=4, color="tab:red", clip_on=False,
                label=f"{clipped} evaluation(s) above the axis (J up to {costs.max():.4g}"
                      f"{'; failed rollouts' if np.any(costs >= FAILED_COST) else ''})")
    ax.plot(n, np.minimum(best, top), "-", lw=2, label="best so far")
    if hand_tuned_cost is not None:
        ax.axhline(hand_tuned_cost, color="k", ls="--", lw=1,
                   label=f"hand-tuned gains (J = {hand_tuned_cost:.4f})")
    bottom = lo - 0.05 * (top - lo) if top > lo else 0.95 * lo
    ax.set_ylim(bottom, top)
    ax.set_xlabel("evaluations")
    ax.set_ylabel(f"cost J (mean over {cases_label(cfg)})")
    ax.set_title(f"{cfg.optimizer}: {cfg.controller}/{cfg.layout} on "
                 + (cfg.suite if cfg.suite else f"{', '.join(cfg.scenarios)}, {cfg.plant}"),
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return clipped


def pareto_front(hist: list[Record]) -> list[list[Record]]:
    """The non-dominated evaluations of (tracking_mm, sync_mm), failed ones left out, each
    distinct point once: a list of groups of records at the same point (first trial
    first), sorted by tracking error.

    Parameters
    ----------
    hist : list of Record
        The evaluations.

    Returns
    -------
    list of list of Record
        One group per distinct front point.
    """
    ok = [r for r in hist if not r.failed]
    if not ok:
        return []
    pts = np.array([[r.parts["tracking_mm"], r.parts["sync_mm"]] for r in ok])
    front = [i for i in range(len(pts))
             if not np.any(np.all(pts <= pts[i], axis=1) & np.any(pts < pts[i], axis=1))]
    groups: dict[tuple[float, float], list[Record]] = {}
    for i in sorted(front, key=lambda i: (pts[i, 0], ok[i].number)):
        groups.setdefault((float(pts[i, 0]), float(pts[i, 1])), []).append(ok[i])
    return [sorted(g, key=lambda r: r.number) for g in groups.values()]


def write_pareto(run_dir: Path, hist: list[Record], layout: GainLayout) -> int:
    """Write ``pareto.csv`` and ``pareto.png`` of a two-objective run.

    ``pareto.csv``: one row per distinct non-dominated point, by tracking error: the first
    trial at it, tracking_mm, sync_mm, J, the physical gains (column = gain name), and the
    other trials at the same point (space-separated, usually none).

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder.
    hist : list of Record
        The evaluations; failed ones are left out.
    layout : GainLayout
        Maps the normalised gains to physical units.

    Returns
    -------
    int
        How many evaluations lie beyond the figure's axes (drawn on their edges).
    """
    groups = pareto_front(hist)
    with (run_dir / "pareto.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["trial", "tracking_mm", "sync_mm", "cost", *layout.names,
                    "same_point_trials"])
        for g in groups:
            r = g[0]
            w.writerow([r.number, f"{r.parts['tracking_mm']:.9g}",
                        f"{r.parts['sync_mm']:.9g}", f"{r.cost:.9g}",
                        *(f"{v:.9g}" for v in layout.from_normalized(r.z)),
                        " ".join(str(o.number) for o in g[1:])])
    pts = np.array([[r.parts["tracking_mm"], r.parts["sync_mm"]] for r in hist
                    if not r.failed]).reshape(-1, 2)
    fp = np.array([[g[0].parts["tracking_mm"], g[0].parts["sync_mm"]]
                   for g in groups]).reshape(-1, 2)
    fig, ax = _axes((6, 4.5))
    clipped = 0
    if len(pts):
        lo = pts.min(axis=0)
        hi = np.array([robust_upper(pts[:, j], float(np.median(fp[:, j])) if len(fp)
                                    else None) for j in range(2)])
        span = np.where(hi > lo, hi - lo, np.maximum(np.abs(hi), 1e-9))
        top = hi + 0.04 * span
        out = np.any(pts > top, axis=1)
        clipped = int(out.sum())
        ax.plot(pts[~out, 0], pts[~out, 1], ".", alpha=0.3, label="evaluations")
        if clipped:
            edge = np.minimum(pts[out], top)
            ax.plot(edge[:, 0], edge[:, 1], "x", ms=5, color="tab:gray", clip_on=False,
                    label=f"{clipped} evaluation(s) beyond the axes, drawn on the edge")
        front_edge = np.minimum(fp, top)
        ax.plot(front_edge[:, 0], front_edge[:, 1], "o-", color="tab:red",
                label=f"Pareto front ({len(fp)} distinct points)")
        ax.set_xlim(lo[0] - 0.04 * span[0], top[0])
        ax.set_ylim(lo[1] - 0.04 * span[1], top[1])
    ax.set_xlabel("tracking error (mm)")
    ax.set_ylabel("pairwise difference error (mm)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run_dir / "pareto.png", dpi=100)
    return clipped


def plot_tuned_vs_hand_tuned(path: Path, best: Rollout, hand: Rollout, where: str) -> Path:
    """The best and the hand-tuned gains on the reference case, one axis per cylinder.

    Parameters
    ----------
    path : pathlib.Path
        PNG to write (``tuned_vs_hand_tuned.png``).
    best, hand : Rollout
        The two rollouts, on the same scenario, plant and seed.
    where : str
        The reference case in words (the figure's subtitle).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from pneuma_gym.plots import tracking_figure

    fig = tracking_figure(best, hand, labels=("tuned", "hand-tuned"))
    fig.suptitle(f"Tuned (J = {best.cost.total:.4f}) vs hand-tuned (J = "
                 f"{hand.cost.total:.4f}) {best.controller} gains on the {where}", fontsize=10)
    fig.savefig(path, dpi=100)
    return path
