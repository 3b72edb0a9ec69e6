"""The paper's quantities (Huang et al. 2024, Sec. 5.2-5.3), measured on rollouts, side by
side with what the paper reports.

``python -m pneuma_gym.paper`` runs the hand-tuned PID and cooperative controllers on
``paper-heave`` with the ``paper-rig`` preset and writes ``results/paper_sanity.md`` and
the Fig. 7-9 style figures under ``results/paper_sanity/``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pneuma_gym import metrics

#: Quantity key -> (label, unit, scale from SI to the unit).
QUANTITIES: dict[str, tuple[str, str, float]] = {
    "h_rms": ("RMS error of h", "mm", 1e3),
    "h_max": ("max error of h", "mm", 1e3),
    "alpha_max": ("max alpha error", "rad", 1.0),
    "beta_max": ("max beta error", "rad", 1.0),
    "h_settling": ("worst settling time of h", "s", 1.0),
    "h_sse": ("worst steady-state error of h", "mm", 1e3),
    "beta_sse": ("beta error at the end of each step", "rad", 1.0),
    "pair_diff_max": ("max pairwise difference error", "mm", 1e3),
    "pair_avg_iae": ("IAE of the pair average errors (sum A+B+C)", "mm s", 1e3),
}

#: What the paper reports (Sec. 5.2, 5.3 and Figs. 7-9; read off the text, not the plots).
#: beta for PID is derived from "about half that in the PID controller".
PAPER_REPORTED: dict[str, dict[str, float]] = {
    "pid": {"alpha_max": 0.01, "beta_max": 0.06, "pair_diff_max": 0.010},
    "cooperative": {"alpha_max": 0.01, "beta_max": 0.03, "pair_diff_max": 0.005},
}


def paper_quantities(ro) -> dict[str, float]:
    """The :data:`QUANTITIES` of a :class:`~pneuma_gym.rollout.Rollout`, SI units.

    Parameters
    ----------
    ro : pneuma_gym.rollout.Rollout
        A closed-loop rollout (anything with ``t``, ``pose``, ``pose_demand`` and
        ``pair_errors()``), normally on ``paper-heave``.

    Returns
    -------
    dict[str, float]
        One value per key of :data:`QUANTITIES`, in SI units (m, rad, s, m s); the settling
        time is ``inf`` if a step of h did not settle, NaN without steps.
    """
    pose, pdem = ro.pose, ro.pose_demand
    e_h = pdem[:, 2] - pose[:, 2]
    steps = metrics.step_metrics(ro.t, pose[:, 2], pdem[:, 2])
    beta_end = [abs(pdem[i1 - 1, 1] - pose[i1 - 1, 1])
                for i0, i1 in metrics.segment_steps(ro.t, pdem[:, 2])]
    pe = ro.pair_errors()
    return {
        "h_rms": float(metrics.rms(e_h, ro.t)),
        "h_max": float(metrics.max_abs(e_h)),
        "alpha_max": float(metrics.max_abs(pdem[:, 0] - pose[:, 0])),
        "beta_max": float(metrics.max_abs(pdem[:, 1] - pose[:, 1])),
        "h_settling": max((s.settling_time_s for s in steps), default=float("nan")),
        "h_sse": max((s.steady_state_error for s in steps), default=float("nan")),
        "beta_sse": max(beta_end, default=float("nan")),
        "pair_diff_max": float(np.max(np.abs(pe["difference"]))),
        "pair_avg_iae": float(np.sum(metrics.iae(ro.t, pe["average"]))),
    }


def _fmt(value: float, scale: float) -> str:
    if not np.isfinite(value):
        return "did not settle" if value == np.inf else "n/a"
    v = value * scale
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def _mean_std(mean: float, std: float) -> str:
    """'mean ± std' with three significant digits on the mean, std to the same decimals."""
    mag = np.floor(np.log10(abs(mean))) if mean != 0 else 0
    dec = int(max(0, 2 - mag))
    return f"{mean:.{dec}f} ± {std:.{dec}f}"


def markdown_table(columns: Mapping[str, Mapping[str, float | Sequence[float]]],
                   paper: Mapping[str, Mapping[str, float]] | None = None,
                   paper_heads: Mapping[str, str] | None = None) -> str:
    """A Markdown table: one row per quantity, one column per entry of ``columns``.

    A value may be a float or a sequence of per-plant values (shown as mean +- std).
    ``paper`` maps a column name to the paper's values, shown in an extra column.

    Parameters
    ----------
    columns : Mapping[str, Mapping[str, float or Sequence[float]]]
        Column name (e.g. ``"pid"``) -> quantity key -> value in SI units, or a sequence of
        per-plant values (shown as mean +- std; non-finite entries counted as "did not
        settle").
    paper : Mapping[str, Mapping[str, float]], optional
        Column name -> the paper's values (e.g. :data:`PAPER_REPORTED`), shown as ``~value``
        in an extra column after that column.
    paper_heads : Mapping[str, str], optional
        Column name -> the heading of its paper column (default ``"<name> (paper)"``).

    Returns
    -------
    str
        The table, one row per quantity of :data:`QUANTITIES`, values in the table's units.
    """
    heads = ["quantity", "unit"]
    for name in columns:
        heads.append(name)
        if paper and name in paper:
            heads.append((paper_heads or {}).get(name, f"{name} (paper)"))
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for key, (label, unit, scale) in QUANTITIES.items():
        row = [label, unit]
        for name, vals in columns.items():
            v = vals.get(key, float("nan"))
            if isinstance(v, (list, tuple, np.ndarray)):
                arr = np.asarray(v, dtype=float)
                if np.all(np.isfinite(arr)):
                    row.append(_mean_std(arr.mean() * scale, arr.std() * scale))
                else:
                    row.append(f"{int(np.sum(~np.isfinite(arr)))}/{arr.size} did not settle")
            else:
                row.append(_fmt(float(v), scale))
            if paper and name in paper:
                pv = paper[name].get(key)
                row.append("~" + _fmt(pv, scale) if pv is not None else "—")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: simulate both hand-tuned controllers and write the comparison.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (``--out`` folder, default ``results``; ``--seed`` sensor-noise seed);
        ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        Exit status 0. Writes ``<out>/paper_sanity.md`` and the figures under
        ``<out>/paper_sanity/``, and prints the table.
    """
    from pneuma_gym.rollout import simulate

    parser = argparse.ArgumentParser(prog="python -m pneuma_gym.paper", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results"),
                        help="results folder (default: results)")
    parser.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    args = parser.parse_args(argv)
    ros = {c: simulate(c, scenario="paper-heave", plant="paper-rig", seed=args.seed)
           for c in ("pid", "cooperative")}
    cols = {c: paper_quantities(ro) for c, ro in ros.items()}
    table = markdown_table(cols, PAPER_REPORTED)
    gains = "; ".join(f"{c}: {ro.gains.as_dict()}" for c, ro in ros.items())
    text = (
        "# Paper sanity: hand-tuned PID vs cooperative controller\n\n"
        "Scenario `paper-heave` (alpha = beta = 0, h square +-30 mm at 0.1 Hz, 20 s), plant "
        f"`paper-rig`, sensor seed {args.seed}, default solver. Hand-tuned gains "
        f"(`pneuma_gym/controllers/defaults.py`): {gains}.\n\n"
        "Regenerate with `python -m pneuma_gym.paper`. The paper's column gives the values "
        "its text states (Sec. 5.2-5.3); beta for PID is derived from 'about half'.\n\n"
        f"{table}\n\n"
        + "\n".join(f"- {c}: J = {ro.cost.total:.3f} (tracking {ro.cost.tracking_mm:.3f} mm, "
                    f"sync {ro.cost.sync_mm:.3f} mm)" for c, ro in ros.items())
        + "\n"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "paper_sanity.md").write_text(text)
    figs = ros["cooperative"].plot(args.out / "paper_sanity", compare=ros["pid"])
    print(text)
    print("figures:", ", ".join(str(p) for p in figs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
