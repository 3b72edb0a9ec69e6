"""Paper-style figures of a closed-loop rollout (Huang et al. 2024, Figs. 6-9).

>>> import tempfile
>>> from pneuma_gym import scenarios
>>> from pneuma_gym.rollout import simulate
>>> heave = scenarios.get_scenario("paper-heave", duration_s=2.0)
>>> coop, pid = simulate("cooperative", scenario=heave), simulate("pid", scenario=heave)
>>> [path.name for path in paper_figures(coop, tempfile.mkdtemp(), compare=pid)]
['tracking.png', 'pose.png', 'pair_average.png', 'pair_difference.png', 'valves.png']

Every function returns a :class:`matplotlib.figure.Figure` and, given ``path``, also
writes it (PNG at :data:`DPI` unless the suffix says otherwise). Figures are built on
:class:`matplotlib.figure.Figure` with an Agg canvas, so the global pyplot backend is
never touched (works headless, does not disturb an interactive session) and nothing is
registered with pyplot (no figure leak in loops). matplotlib is imported lazily.

The figures read a rollout through :class:`RolloutLike`, the attributes they use, which
:class:`pneuma_gym.rollout.Rollout` provides; this module does not import the rollout
module (which imports this one to draw ``Rollout.plot``).

Units: time s, leg positions and height mm, angles rad (as in the paper), pressures
bar absolute, valve commands and spool positions as fractions of full travel (-1..1).
Errors are ``demand - actual`` (``RolloutLike.error``); pair errors are those of
``RolloutLike.pair_errors`` (pairs A = (1, 2), B = (2, 3), C = (3, 1)).

With ``compare`` the second rollout is overlaid in a different colour and line style;
both must share the time grid (same number of samples and sample times), else
:class:`ValueError`. ``ro`` is drawn solid blue, ``compare`` dashed orange on top of it
(so both stay visible where they coincide); demands are black dotted.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from pneuma_gym.params import PlantParams


class CostLike(Protocol):
    """What the figures read of a rollout's cost: whether the rollout failed."""

    @property
    def failed(self) -> bool:
        """True if the rollout left the physical bounds and stopped early."""
        ...


class RolloutLike(Protocol):
    """What the figures read of a rollout (:class:`pneuma_gym.rollout.Rollout` has it).

    Arrays have ``n`` recorded samples; ``(n, 3)`` arrays have one column per cylinder
    (or per pose channel alpha, beta, h, or per pair A, B, C).
    """

    @property
    def t(self) -> np.ndarray:
        """(n,) sample times, s."""
        ...

    @property
    def demand(self) -> np.ndarray:
        """(n, 3) leg demands from mid-stroke, m."""
        ...

    @property
    def pose_demand(self) -> np.ndarray:
        """(n, 3) pose demand (alpha rad, beta rad, h m)."""
        ...

    @property
    def x(self) -> np.ndarray:
        """(n, 3) leg positions from mid-stroke, m."""
        ...

    @property
    def command(self) -> np.ndarray:
        """(n, 3) applied valve commands, -1..1."""
        ...

    @property
    def spool(self) -> np.ndarray:
        """(n, 3) spool positions, -1..1."""
        ...

    @property
    def p_cap(self) -> np.ndarray:
        """(n, 3) cap-chamber pressures, Pa absolute."""
        ...

    @property
    def p_rod(self) -> np.ndarray:
        """(n, 3) rod-chamber pressures, Pa absolute."""
        ...

    @property
    def p_line(self) -> np.ndarray:
        """(n,) supply pressure, Pa absolute."""
        ...

    @property
    def pose(self) -> np.ndarray:
        """(n, 3) pose (alpha rad, beta rad, h m) of the measured legs."""
        ...

    @property
    def error(self) -> np.ndarray:
        """(n, 3) tracking errors demand - position, m."""
        ...

    @property
    def controller(self) -> str:
        """Controller name, used as the legend label."""
        ...

    @property
    def scenario(self) -> str:
        """Scenario name, shown in the title."""
        ...

    @property
    def seed(self) -> int:
        """Seed of the rollout (labels two rollouts of the same controller)."""
        ...

    @property
    def plant(self) -> PlantParams:
        """Plant parameters."""
        ...

    @property
    def plant_name(self) -> str:
        """Preset or file name of the plant (shown in the titles)."""
        ...

    @property
    def cost(self) -> CostLike:
        """Cost record; only ``failed`` is read."""
        ...

    @property
    def info(self) -> Mapping[str, Any]:
        """Extra information; ``failed_at_s`` (s) is shown for a failed rollout."""
        ...

    def pair_errors(self) -> dict[str, np.ndarray]:
        """``{"average": (n, 3), "difference": (n, 3)}`` pair errors, m.

        Returns
        -------
        dict[str, numpy.ndarray]
            ``"average"`` (e_i + e_j)/2 and ``"difference"`` e_i - e_j, each (n, 3) for pairs
            A, B, C, m.
        """
        ...


__all__ = [
    "DPI",
    "FILES",
    "CostLike",
    "RolloutLike",
    "pair_average_figure",
    "pair_difference_figure",
    "paper_figures",
    "pose_figure",
    "tracking_figure",
    "valve_figure",
]

DPI = 110
"""Resolution of the PNGs written by :func:`paper_figures`."""

FILES = ("tracking.png", "pose.png", "pair_average.png", "pair_difference.png", "valves.png")
"""File names written by :func:`paper_figures`, in order."""

PAIRS = (("A", 1, 2), ("B", 2, 3), ("C", 3, 1))

_DEMAND = {"color": "black", "linestyle": ":", "linewidth": 1.3, "zorder": 3}
_STYLES = (
    {"color": "tab:blue", "linestyle": "-", "linewidth": 1.4, "zorder": 2},
    {"color": "tab:orange", "linestyle": "--", "linewidth": 1.2, "zorder": 2.5},
)
_SIZE_3 = (9.0, 7.5)     # three stacked panels
_SIZE_3X2 = (13.0, 7.5)  # three rows, two columns
_STEP_M = 1e-3           # a demand jump above this in one sample counts as a step, m


# --------------------------------------------------------------------------- helpers


@dataclass(frozen=True)
class _Run:
    ro: RolloutLike
    label: str
    style: dict


def _runs(ro: RolloutLike, compare: RolloutLike | None,
          labels: tuple[str, str] | None = None) -> list[_Run]:
    """The rollouts to draw, with labels (``labels``, or from the controllers and seeds)
    and styles; checks the shared time grid."""
    if compare is None:
        return [_Run(ro, labels[0] if labels else ro.controller, _STYLES[0])]
    t0, t1 = np.asarray(ro.t), np.asarray(compare.t)
    if t0.shape != t1.shape or not np.allclose(t0, t1, rtol=0.0, atol=1e-9):
        raise ValueError(
            f"compare must be on the same time grid as the rollout: {ro.controller!r} has "
            f"{_grid(t0)}, compare {compare.controller!r} has {_grid(t1)}; simulate both "
            "on the same scenario, duration and record_every (a failed rollout is "
            "truncated)")
    a, b = ro.controller, compare.controller
    if labels is not None:
        a, b = labels
    elif a == b:
        a, b = f"{a} (seed {ro.seed})", f"{b} (seed {compare.seed})"
        if ro.seed == compare.seed:
            a, b = ro.controller, f"{compare.controller} (compare)"
    return [_Run(ro, a, _STYLES[0]), _Run(compare, b, _STYLES[1])]


def _grid(t: np.ndarray) -> str:
    if t.size == 0:
        return "no samples"
    dt = (t[1] - t[0]) if t.size > 1 else float("nan")
    return f"{t.size} samples over {t[0]:g}..{t[-1]:g} s (dt {dt:g} s)"


def _title(what: str, runs: list[_Run]) -> str:
    ctrl = " vs ".join(r.label for r in runs)
    scen = sorted({r.ro.scenario for r in runs}, key=[r.ro.scenario for r in runs].index)
    plant = sorted({r.ro.plant_name for r in runs},
                   key=[r.ro.plant_name for r in runs].index)
    title = f"{what}: {ctrl}  |  scenario {' / '.join(scen)}  |  plant {' / '.join(plant)}"
    failed = [f"{r.label} FAILED (state out of bounds) at {_failed_at(r.ro)}"
              for r in runs if r.ro.cost.failed]
    if failed:
        title += "\n" + "; ".join(failed)
    return title


def _failed_at(ro: RolloutLike) -> str:
    at = ro.info.get("failed_at_s")
    return f"{at:.3f} s" if isinstance(at, (int, float)) else "an unknown time"


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    """A Figure with an Agg canvas (no pyplot, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    return fig, axes


def _finish(fig: Figure, axes: np.ndarray, title: str, path: str | Path | None) -> Figure:
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    first = axes[0, 0]
    t_end = max((ln.get_xdata()[-1] for ln in first.get_lines() if len(ln.get_xdata())),
                default=None)
    if t_end is not None and t_end > 0:
        first.set_xlim(0.0, float(t_end))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        _save(fig, path)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _legend(ax: Axes) -> None:
    ax.legend(loc="best", fontsize=7, framealpha=0.85)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e)))) if e.size else float("nan")


def _steady_mask(ro: RolloutLike) -> np.ndarray | None:
    """Samples in the second half of each constant-demand segment (None: no steps)."""
    d = np.asarray(ro.demand)
    if d.shape[0] < 3:
        return None
    jumps = np.flatnonzero(np.any(np.abs(np.diff(d, axis=0)) > _STEP_M, axis=1)) + 1
    if jumps.size == 0 or jumps.size > d.shape[0] // 20:   # no steps, or a fast signal
        return None
    edges = np.concatenate([[0], jumps, [d.shape[0]]])
    mask = np.zeros(d.shape[0], dtype=bool)
    for a, b in pairwise(edges):
        mask[(a + b) // 2 : b] = True
    return mask


def _zoom_limit(runs: list[_Run], series: list[np.ndarray]) -> float:
    """Half-range of a y-zoom that shows the finer details of ``series`` (one per run)."""
    mask = _steady_mask(runs[0].ro)
    vals = []
    for s in series:
        s = np.abs(s[np.isfinite(s)] if mask is None else s[mask[: s.size]])
        if s.size:
            vals.append(np.max(s) if mask is not None else np.percentile(s, 90))
    lim = 1.3 * max(vals, default=0.0)
    return lim if lim > 0 else 1.0


# --------------------------------------------------------------------------- figures


def tracking_figure(ro: RolloutLike, compare: RolloutLike | None = None, *,
                    path: str | Path | None = None,
                    labels: tuple[str, str] | None = None) -> Figure:
    """Fig. 6 / 7a style: demand and actual position of each cylinder (mm vs s).

    Three stacked panels (cylinders 1, 2, 3); per panel the demand of ``ro`` (black dotted;
    ``compare``'s too if it differs) and the actual position of each rollout, labelled by
    controller and labelled ``ro.controller`` (its data is exactly ``ro.x[:, c] * 1e3``);
    the panel title gives each rollout's RMS tracking error.

    Parameters
    ----------
    ro : RolloutLike
        The rollout (a :class:`pneuma_gym.rollout.Rollout`).
    compare : RolloutLike, optional
        A second rollout on the same time grid, overlaid dashed.
    path : str or pathlib.Path, optional
        Where to write the figure (PNG at :data:`DPI` unless the suffix says otherwise;
        folders are created).
    labels : tuple of str, optional
        Legend labels of ``ro`` and ``compare`` (default: their controllers, with the
        seeds where those tell them apart).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).

    Raises
    ------
    ValueError
        If ``compare`` is not on the time grid of ``ro``.
    """
    runs = _runs(ro, compare, labels)
    fig, axes = _figure(3, 1, _SIZE_3)
    for c in range(3):
        ax = axes[c, 0]
        ax.plot(ro.t, ro.demand[:, c] * 1e3, label="demand", **_DEMAND)
        if compare is not None and not np.allclose(compare.demand, ro.demand):
            ax.plot(compare.t, compare.demand[:, c] * 1e3, label=f"demand ({runs[1].label})",
                    color="grey", linestyle=":", linewidth=1.3, zorder=3)
        for r in runs:
            ax.plot(r.ro.t, r.ro.x[:, c] * 1e3, label=r.label, **r.style)
        rms = ", ".join(f"{r.label} {_rms(r.ro.error[:, c]) * 1e3:.2f}" for r in runs)
        ax.set_title(f"cylinder {c + 1}   (RMS error, mm: {rms})", fontsize=9)
        ax.set_ylabel(f"$x_{c + 1}$ (mm)")
        _legend(ax)
    return _finish(fig, axes, _title("Leg tracking", runs), path)


def pose_figure(ro: RolloutLike, compare: RolloutLike | None = None, *,
                path: str | Path | None = None) -> Figure:
    """Fig. 7 style: height h (mm), Euler angles alpha, beta (rad), demand and actual.

    Left column: demand and actual pose by forward kinematics; right column: pose error
    demand - actual in the same units, with its RMS in the legend.

    Parameters
    ----------
    ro : RolloutLike
        The rollout (a :class:`pneuma_gym.rollout.Rollout`).
    compare : RolloutLike, optional
        A second rollout on the same time grid, overlaid dashed.
    path : str or pathlib.Path, optional
        Where to write the figure (PNG at :data:`DPI` unless the suffix says otherwise;
        folders are created).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).

    Raises
    ------
    ValueError
        If ``compare`` is not on the time grid of ``ro``.
    """
    runs = _runs(ro, compare)
    fig, axes = _figure(3, 2, _SIZE_3X2)
    order = ((2, "h", "mm", 1e3), (0, r"\alpha", "rad", 1.0), (1, r"\beta", "rad", 1.0))
    poses = [r.ro.pose for r in runs]
    for row, (i, sym, unit, k) in enumerate(order):
        ax, ax_e = axes[row]
        ax.plot(ro.t, ro.pose_demand[:, i] * k, label="demand", **_DEMAND)
        for r, pose in zip(runs, poses, strict=True):
            ax.plot(r.ro.t, pose[:, i] * k, label=r.label, **r.style)
        ax.set_ylabel(f"${sym}$ ({unit})")
        ax.set_title(f"${sym}$: demand and actual", fontsize=9)
        _legend(ax)
        ax_e.axhline(0.0, color="black", linewidth=0.6)
        fmt = ".2f" if unit == "mm" else ".2e"
        for r, pose in zip(runs, poses, strict=True):
            e = (r.ro.pose_demand[:, i] - pose[:, i]) * k
            ax_e.plot(r.ro.t, e, label=f"{r.label} (RMS {_rms(e):{fmt}} {unit})", **r.style)
        ax_e.set_ylabel(f"$e_{{{sym}}}$ ({unit})")
        ax_e.set_title(f"${sym}$ error (demand - actual)", fontsize=9)
        _legend(ax_e)
    return _finish(fig, axes, _title("Platform pose", runs), path)


def _pair_figure(ro: RolloutLike, compare: RolloutLike | None, kind: str, zoom: bool,
                 path: str | Path | None) -> Figure:
    runs = _runs(ro, compare)
    errs = [r.ro.pair_errors()[kind] * 1e3 for r in runs]
    cols = 2 if zoom else 1
    fig, axes = _figure(3, cols, _SIZE_3X2 if zoom else _SIZE_3)
    word = "average" if kind == "average" else "difference"
    for p, (name, i, j) in enumerate(PAIRS):
        sym = (f"(e_{i} + e_{j})/2" if kind == "average" else f"e_{i} - e_{j}")
        panels = [axes[p, 0]] + ([axes[p, 1]] if zoom else [])
        for q, ax in enumerate(panels):
            ax.axhline(0.0, color="black", linewidth=0.6)
            for r, e in zip(runs, errs, strict=True):
                label = f"{r.label} (RMS {_rms(e[:, p]):.2f} mm)"
                ax.plot(r.ro.t, e[:, p], label=label, **r.style)
            ax.set_ylabel(f"${sym}$ (mm)")
            if q == 0:
                ax.set_title(f"pair {name}: cylinders {i} and {j}, {word} error", fontsize=9)
            else:
                lim = _zoom_limit(runs, [e[:, p] for e in errs])
                ax.set_ylim(-lim, lim)
                ax.set_title(f"pair {name}: zoom (y +-{lim:.2g} mm)", fontsize=9)
            _legend(ax)
    what = "Pair average error" if kind == "average" else "Pair difference error"
    return _finish(fig, axes, _title(what, runs), path)


def pair_average_figure(ro: RolloutLike, compare: RolloutLike | None = None, *,
                        path: str | Path | None = None) -> Figure:
    """Fig. 8 style: average error (e_i + e_j)/2 of pairs A, B, C (mm).

    Left column full range; right column a y-zoom ("local zoom-in to show the finer
    details"): +-1.3 x the largest error in the second half of each constant-demand
    segment (90th percentile of |error| for scenarios without steps).

    Parameters
    ----------
    ro : RolloutLike
        The rollout (a :class:`pneuma_gym.rollout.Rollout`).
    compare : RolloutLike, optional
        A second rollout on the same time grid, overlaid dashed.
    path : str or pathlib.Path, optional
        Where to write the figure (PNG at :data:`DPI` unless the suffix says otherwise;
        folders are created).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).

    Raises
    ------
    ValueError
        If ``compare`` is not on the time grid of ``ro``.
    """
    return _pair_figure(ro, compare, "average", True, path)


def pair_difference_figure(ro: RolloutLike, compare: RolloutLike | None = None, *,
                           path: str | Path | None = None) -> Figure:
    """Fig. 9 style: difference error e_i - e_j of pairs A, B, C (mm).

    Parameters
    ----------
    ro : RolloutLike
        The rollout (a :class:`pneuma_gym.rollout.Rollout`).
    compare : RolloutLike, optional
        A second rollout on the same time grid, overlaid dashed.
    path : str or pathlib.Path, optional
        Where to write the figure (PNG at :data:`DPI` unless the suffix says otherwise;
        folders are created).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).

    Raises
    ------
    ValueError
        If ``compare`` is not on the time grid of ``ro``.
    """
    return _pair_figure(ro, compare, "difference", False, path)


def valve_figure(ro: RolloutLike, *, path: str | Path | None = None) -> Figure:
    """Valve commands and chamber pressures of each cylinder.

    Left column: applied command u and spool position (-1..1); right column: cap- and
    rod-chamber pressures and the supply pressure, bar absolute, with atmosphere dashed.

    Parameters
    ----------
    ro : RolloutLike
        The rollout (a :class:`pneuma_gym.rollout.Rollout`).
    path : str or pathlib.Path, optional
        Where to write the figure (folders are created).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).
    """
    runs = _runs(ro, None)
    fig, axes = _figure(3, 2, _SIZE_3X2)
    p_atm = ro.plant.supply.atmospheric_pressure / 1e5
    for c in range(3):
        ax, ax_p = axes[c]
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.plot(ro.t, ro.command[:, c], color="tab:blue", linewidth=0.9, label="command u")
        ax.plot(ro.t, ro.spool[:, c], color="tab:red", linewidth=0.9, linestyle="--",
                label="spool")
        ax.set_ylim(-1.08, 1.08)
        ax.set_ylabel(f"cylinder {c + 1} (-)")
        ax.set_title(f"cylinder {c + 1}: valve command and spool (fraction of travel)",
                     fontsize=9)
        _legend(ax)
        ax_p.plot(ro.t, ro.p_line / 1e5, color="grey", linewidth=1.0, label="supply")
        ax_p.plot(ro.t, ro.p_cap[:, c] / 1e5, color="tab:green", linewidth=1.0,
                  label="cap chamber")
        ax_p.plot(ro.t, ro.p_rod[:, c] / 1e5, color="tab:purple", linewidth=1.0,
                  label="rod chamber")
        ax_p.axhline(p_atm, color="black", linewidth=0.8, linestyle="--", label="atmosphere")
        ax_p.set_ylabel("pressure (bar abs)")
        ax_p.set_title(f"cylinder {c + 1}: chamber pressures", fontsize=9)
        _legend(ax_p)
    return _finish(fig, axes, _title("Valves and pressures", runs), path)


def paper_figures(ro: RolloutLike, folder: str | Path,
                  compare: RolloutLike | None = None) -> list[Path]:
    """Write the five figures :data:`FILES` (Figs. 6-9 style plus valves) into a folder.

    Parameters
    ----------
    ro : RolloutLike
        The rollout (a :class:`pneuma_gym.rollout.Rollout`).
    folder : str or pathlib.Path
        Output folder, created if missing; PNGs at :data:`DPI`.
    compare : RolloutLike, optional
        A second rollout on the same time grid, overlaid in all but ``valves.png``.

    Returns
    -------
    list of pathlib.Path
        The five files written, in the order of :data:`FILES`.

    Raises
    ------
    ValueError
        If ``compare`` is not on the time grid of ``ro`` (checked before anything is
        written).
    """
    _runs(ro, compare)  # validate before writing anything
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    makers = (
        lambda: tracking_figure(ro, compare),
        lambda: pose_figure(ro, compare),
        lambda: pair_average_figure(ro, compare),
        lambda: pair_difference_figure(ro, compare),
        lambda: valve_figure(ro),
    )
    paths = []
    for name, make in zip(FILES, makers, strict=True):
        fig = make()
        paths.append(_save(fig, folder / name))
        fig.clear()
    return paths
