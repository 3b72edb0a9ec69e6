"""The oracle report: ``oracle.md``, ``oracle.csv`` and the figures from a study's records.

:func:`write_report` renders the cached results of :class:`~agents.oracle_study.Study`
(case id -> method -> record); :func:`reading_lines` writes its summary sentences. Nothing
here runs a search. See :mod:`agents.oracle` for what each number means.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.oracle_search import CONTROLLER, LAYOUT, PARTS, FixedChoice, case_index
from agents.oracle_study import Settings
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.protocol import get_suite
from pneuma_gym.run_inputs import sample_demand
from pneuma_gym.stats import Difference, stratified_bootstrap_ci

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


def mean_over_cases(values: np.ndarray) -> Difference:
    """The mean of per-case fractions (n_cases,) -- NaN cases left out -- against zero,
    with its 95 % bootstrap interval over the cases (:func:`pneuma_gym.stats.
    stratified_bootstrap_ci`, the cases as runs of one task)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Difference(float("nan"), float("nan"), float("nan"))
    lo, hi = stratified_bootstrap_ci(v, np.mean, reps=2000, seed=0)
    return Difference(float(v.mean()), lo, hi)


def _ci_text(d: Difference) -> str:
    return f"[{_pct(d.lower)}, {_pct(d.upper)}]"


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
    target's reference), if known."""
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
        m_raw, m_sm = mean_over_cases(raw), mean_over_cases(sm)
        m_const, m_sched = mean_over_cases(const_part), mean_over_cases(sched_part)
        smoothed = (f"{_pct(m_sm.value)} {_ci_text(m_sm)} in smoothed J, i.e. without the "
                    "lottery of the gains' chaotic sensitivity" if m_sm.clear else
                    f"in smoothed J, i.e. without the lottery of the gains' chaotic "
                    f"sensitivity, no clear difference from the fixed gains "
                    f"({_pct(m_sm.value)} {_ci_text(m_sm)})")
        lead = (f"the best oracle removes {_pct(m_raw.value)} {_ci_text(m_raw)} of the fixed "
                "gains' J per case on average**" if m_raw.clear else
                "the best oracle shows no clear difference from the fixed gains' J per case on "
                f"average** ({_pct(m_raw.value)} {_ci_text(m_raw)})")
        time_part = (f"varying the gains over time (the best schedule against that constant) "
                     f"removes a further {_pct(m_sched.value)} {_ci_text(m_sched)} of what is "
                     "left" if m_sched.clear else
                     "varying the gains over time (the best schedule against that constant) "
                     "shows no clear difference from the best constant gains "
                     f"({_pct(m_sched.value)} {_ci_text(m_sched)} of what is left)")
        const_text = (f"remove {_pct(m_const.value)} {_ci_text(m_const)} of the smoothed J "
                      "on average" if m_const.clear else
                      "show no clear difference from the fixed gains in smoothed J "
                      f"({_pct(m_const.value)} {_ci_text(m_const)})")
        out += [f"* **With hindsight, on the {len(rows)} cases with every oracle, {lead} "
                f"(from {_pct(float(raw.min()))} to {_pct(float(raw.max()))}; {smoothed}). "
                "Per case: " + ", ".join(
                    f"{c} {_pct(r)} ({_pct(q)} smoothed)" for c, r, q, _, _ in rows) + ".",
                "* The best constant gains (oracle fixed, or the best constant schedule "
                f"within the env's bounds) {const_text}; {time_part} (per case: "
                + ", ".join(f"{c} {_pct(q)}" for c, _, _, _, q in rows) + "). Intervals: "
                "95 % bootstrap over the cases."]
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
            out += [f"* Against the target's own reference, the IQM over the 5 train-tuned "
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
        IQM over (every train-tuned candidate x every case of ``suite``), the target's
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
          "means). The agents' target is a GainScheduling-v0 agent that beats the "
          "train-tuned fixed gains by 10 % in J on `test-v0`; these oracles know each test "
          "case in advance and are tuned on it alone, so they are "
          "*achievable-with-hindsight* figures: an upper bound on what a causal controller "
          "of the same structure can win, up to the local search's optimality.", ""]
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
              f"The IQM of the target (interquartile mean over 5 seeds x 16 cases) "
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
