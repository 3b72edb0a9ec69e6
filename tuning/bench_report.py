"""Tables and figures of ``pneuma-tune bench`` (``benchmark.md``, ``benchmark.csv``,
``benchmark/*.png``).

Statistics follow Agarwal et al. (2021), :mod:`pneuma_gym.stats`: over the (seed, test
case) scores of a method, the interquartile mean (IQM) with a 95 % stratified-bootstrap
confidence interval (seeds resampled within each case), and the probability that a run of
the method has a lower J than the hand-tuned gains on the same case. Scores are the test
J per case, and the same J normalised by the hand-tuned J of that case (1 = as good as
hand-tuned, lower is better), which puts short and long, easy and hard cases on one scale.
A sentence states a difference (the headline's lowest method against the next, the
sweep's tuned asynchrony of the two controllers) only where the 95 % bootstrap interval
of that difference excludes zero (:func:`pneuma_gym.stats.difference_ci`), and says "no
clear difference" otherwise.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np

from pneuma_gym.stats import (
    Difference,
    difference_ci,
    iqm,
    iqm_ci,
    performance_profile,
    probability_of_improvement,
)
from tuning.bench import BenchResult, RunKey, SweepPoint, TestScores
from tuning.bench_plan import in_sample

#: J within this factor of the best found by any method counts as "reached"
WITHIN = 1.05
REPS = 2000


def _ci(scores: np.ndarray) -> tuple[float, float, float]:
    return iqm_ci(scores, reps=REPS, seed=0)


def _fmt_ci(v: tuple[float, float, float], digits: int = 3) -> str:
    return f"{v[0]:.{digits}f} [{v[1]:.{digits}f}, {v[2]:.{digits}f}]"


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


def best_known(res: BenchResult, controller: str, layout: str) -> float:
    """The lowest train J any method found for ``controller`` and ``layout``."""
    return min(r.best_train[res.plan.max_budget] for k, r in res.runs.items()
               if (k.controller, k.layout) == (controller, layout))


def tuner_rows(res: BenchResult, controller: str) -> list[dict[str, object]]:
    """One row per (layout, method, budget) of ``controller``, hand-tuned first."""
    plan = res.plan
    rows: list[dict[str, object]] = []
    shared = res.tests[(controller, "shared")]
    hand = shared.hand[None, :]
    rows.append({"layout": "shared", "method": "hand-tuned", "budget": 0,
                 "test_j": _ci(hand), "test_norm": (1.0, 1.0, 1.0),
                 "p_better": 0.5, "train_j": shared.hand_train, "evals": "—",
                 "wall_s": 0.0})
    for (ctrl, layout), scores in res.tests.items():
        if ctrl != controller:
            continue
        target = WITHIN * best_known(res, controller, layout)
        optimizers = plan.optimizers if layout == "shared" else plan.per_loop
        for opt in optimizers:
            keys = [RunKey(controller, layout, opt, s) for s in plan.seeds]
            runs = [res.runs[k] for k in keys]
            reached = [n for n in (r.evals_to(target) for r in runs) if n is not None]
            evals = (f"{_median(reached):.0f} ({len(reached)}/{len(runs)})" if reached
                     else f"not reached (0/{len(runs)})")
            for b in plan.budgets:
                test = scores.tuned[(opt, b)]
                rows.append({
                    "layout": layout, "method": opt, "budget": b,
                    "test_j": _ci(test), "test_norm": _ci(test / scores.hand[None, :]),
                    "p_better": probability_of_improvement(test, scores.hand[None, :]),
                    "train_j": _median([r.best_train[b] for r in runs]),
                    "evals": evals, "wall_s": _median([r.wall_s[b] for r in runs])})
    return rows


def early_stops(res: BenchResult, controller: str) -> str:
    """A sentence naming the runs of ``controller`` that stopped before the budget."""
    short = {}
    for k, r in res.runs.items():
        if k.controller == controller and r.n_evaluations < res.plan.max_budget:
            short.setdefault((k.layout, k.optimizer), []).append(r.n_evaluations)
    if not short:
        return f"Every study used its {res.plan.max_budget} evaluations."
    parts = [f"{opt} ({layout}: {', '.join(map(str, sorted(n)))} evaluations)"
             for (layout, opt), n in sorted(short.items())]
    return ("Studies that stopped by themselves before the budget (their optimiser "
            "converged; a larger budget finds nothing more): " + "; ".join(parts) + ".")


def tuner_table(res: BenchResult, controller: str) -> str:
    """Markdown table 1 for one controller."""
    j = "J" if in_sample(res.plan) else "test J"  # in-sample: J on the cases tuned on
    lines = [
        f"| layout | method | budget | {j}, IQM [95 % CI] | {j} / hand-tuned, IQM "
        "[95 % CI] | P(better than hand-tuned) | evaluations to within 5 % of best "
        "(median, runs reaching) | wall s (median) |",
        "|---|---|---|---|---|---|---|---|"]
    for r in tuner_rows(res, controller):
        budget = "—" if r["budget"] == 0 else str(r["budget"])
        lines.append(f"| {r['layout']} | {r['method']} | {budget} | {_fmt_ci(r['test_j'])} | "
                     f"{_fmt_ci(r['test_norm'])} | {r['p_better']:.2f} | {r['evals']} | "
                     f"{r['wall_s']:.1f} |")
    return "\n".join(lines)


def family_table(res: BenchResult) -> str:
    """Markdown table 2: controllers by scenario family."""
    lines = ["| family | controller | gains | cases x gain sets | J | tracking mm | sync mm | "
             "max pairwise difference error mm | worst settling time s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for f in sorted(res.families, key=lambda f: (f.group, f.controller, f.gains)):
        settle = "—" if f.worst_settling_s is None else (
            "not settled" if not np.isfinite(f.worst_settling_s)
            else f"{f.worst_settling_s:.3f}")
        lines.append(f"| {f.group} | {f.controller} | {f.gains} | {f.n} | {f.cost:.3f} | "
                     f"{f.tracking_mm:.3f} | {f.sync_mm:.3f} | {f.max_pair_diff_mm:.2f} | "
                     f"{settle} |")
    return "\n".join(lines)


def sweep_table(res: BenchResult) -> str:
    """Markdown table 3: the heterogeneity sweep."""
    by = {(p.controller, p.level): p for p in res.sweep}
    levels = sorted({p.level for p in res.sweep})
    lines = ["| scatter (x paper-rig) | PID hand-tuned: max async mm | PID tuned: max async mm"
             " | cooperative hand-tuned: max async mm | cooperative tuned: max async mm | "
             "tuned async, cooperative / PID | tuned J, PID | tuned J, cooperative |",
             "|---|---|---|---|---|---|---|---|"]
    for lv in levels:
        pid, coop = by.get(("pid", lv)), by.get(("cooperative", lv))
        if pid is None or coop is None:
            continue
        lines.append(
            f"| {lv:g} | {pid.hand_async_mm:.2f} | {pid.tuned_async_mm:.2f} ± "
            f"{pid.tuned_async_std_mm:.2f} | {coop.hand_async_mm:.2f} | "
            f"{coop.tuned_async_mm:.2f} ± {coop.tuned_async_std_mm:.2f} | "
            f"{coop.tuned_async_mm / max(pid.tuned_async_mm, 1e-12):.2f} | "
            f"{pid.tuned_cost:.3f} | {coop.tuned_cost:.3f} |")
    return "\n".join(lines)


def generalisation_table(res: BenchResult) -> str:
    """Markdown table 4: train J beside test J at the largest budget (means over seeds)."""
    plan = res.plan
    b = plan.max_budget
    lines = ["| controller | layout | method | train J (mean) | test J (mean) | test / train | "
             "train J / hand-tuned | test J / hand-tuned |",
             "|---|---|---|---|---|---|---|---|"]
    for (controller, layout), scores in res.tests.items():
        hand_train, hand_test = scores.hand_train, float(scores.hand.mean())
        if layout == "shared":
            lines.append(f"| {controller} | shared | hand-tuned | {hand_train:.3f} | "
                         f"{hand_test:.3f} | {hand_test / hand_train:.2f} | 1.00 | 1.00 |")
        optimizers = plan.optimizers if layout == "shared" else plan.per_loop
        for opt in optimizers:
            train = np.mean([res.runs[RunKey(controller, layout, opt, s)].best_train[b]
                             for s in plan.seeds])
            test = scores.tuned[(opt, b)].mean()
            lines.append(f"| {controller} | {layout} | {opt} | {train:.3f} | {test:.3f} | "
                         f"{test / train:.2f} | {train / hand_train:.2f} | "
                         f"{test / hand_test:.2f} |")
    return "\n".join(lines)


def write_csv(res: BenchResult, path: Path) -> None:
    """Long format: one row per controller, layout, method, budget, seed and test case."""
    plan = res.plan
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["controller", "layout", "method", "budget", "seed", "case", "test_j",
                    "test_j_over_hand", "failed", "train_j", "wall_s"])
        for (controller, layout), scores in res.tests.items():
            for c, case in enumerate(scores.case_ids):
                if layout == "shared":
                    w.writerow([controller, layout, "hand-tuned", 0, "", case,
                                f"{scores.hand[c]:.6g}", "1", 0,
                                f"{scores.hand_train:.6g}", "0"])
            for (opt, b), test in scores.tuned.items():
                for i, seed in enumerate(plan.seeds):
                    run = res.runs[RunKey(controller, layout, opt, seed)]
                    for c, case in enumerate(scores.case_ids):
                        w.writerow([controller, layout, opt, b, seed, case,
                                    f"{test[i, c]:.6g}", f"{test[i, c] / scores.hand[c]:.6g}",
                                    int(scores.failed[(opt, b)][i, c]),
                                    f"{run.best_train[b]:.6g}", f"{run.wall_s[b]:.3f}"])


def _figure(size: tuple[float, float], n: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(1, n, i + 1) for i in range(n)]


def plot_profiles(res: BenchResult, path: Path) -> None:
    """Performance profiles: fraction of (seed, test case) runs with J / hand-tuned J at
    or below tau, per method at the largest budget (shared layout), with 95 % bands."""
    plan = res.plan
    taus = np.linspace(0.0, 1.2, 121)
    fig, axes = _figure((6.0 * len(plan.controllers), 4.2), len(plan.controllers))
    for ax, controller in zip(axes, plan.controllers, strict=True):
        scores: TestScores = res.tests[(controller, "shared")]
        for opt in plan.optimizers:
            norm = scores.tuned[(opt, plan.max_budget)] / scores.hand[None, :]
            prof = performance_profile(norm, taus, reps=500, seed=0)
            (line,) = ax.plot(taus, prof.fraction, label=opt)
            ax.fill_between(taus, prof.lower, prof.upper, color=line.get_color(), alpha=0.15)
        ax.axvline(1.0, color="black", ls=":", lw=1, label="hand-tuned")
        ax.set_xlabel("test J / hand-tuned J of the case (tau)")
        ax.set_ylabel("fraction of runs with score <= tau")
        ax.set_title(f"{controller}, {plan.max_budget} evaluations, {plan.test}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def plot_convergence(res: BenchResult, path: Path) -> None:
    """Best train J so far against evaluations: median over seeds per method, with the
    range of the seeds shaded."""
    plan = res.plan
    fig, axes = _figure((6.0 * len(plan.controllers), 4.2), len(plan.controllers))
    for ax, controller in zip(axes, plan.controllers, strict=True):
        for opt in plan.optimizers:
            curves = np.full((len(plan.seeds), plan.max_budget), np.nan)
            for i, s in enumerate(plan.seeds):  # a run that stopped early ends early
                best = res.runs[RunKey(controller, "shared", opt, s)].best_so_far()
                curves[i, :min(best.size, plan.max_budget)] = best[:plan.max_budget]
            x = np.arange(1, plan.max_budget + 1)
            with warnings.catch_warnings():  # columns after every seed stopped are NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mid, lo, hi = (f(curves, axis=0) for f in (np.nanmedian, np.nanmin, np.nanmax))
            (line,) = ax.plot(x, mid, label=opt)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.12)
        ax.axhline(res.tests[(controller, "shared")].hand_train, color="black", ls=":",
                   lw=1, label="hand-tuned")
        ax.set_xscale("log")
        ax.set_xlabel("evaluations")
        ax.set_ylabel(f"best train J so far ({plan.train})")
        ax.set_title(controller)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def plot_sweep(res: BenchResult, path: Path) -> None:
    """Largest pairwise asynchrony and J against the branch scatter, both controllers."""
    fig, (ax_a, ax_j) = _figure((11.0, 4.2), 2)
    for controller, color in (("pid", "tab:blue"), ("cooperative", "tab:orange")):
        pts = sorted((p for p in res.sweep if p.controller == controller),
                     key=lambda p: p.level)
        if not pts:
            continue
        lv = [p.level for p in pts]
        ax_a.errorbar(lv, [p.tuned_async_mm for p in pts],
                      yerr=[p.tuned_async_std_mm for p in pts], color=color, marker="o",
                      capsize=3, label=f"{controller}, tuned")
        ax_a.plot(lv, [p.hand_async_mm for p in pts], color=color, ls="--", marker=".",
                  label=f"{controller}, hand-tuned")
        ax_j.plot(lv, [p.tuned_cost for p in pts], color=color, marker="o",
                  label=f"{controller}, tuned")
        ax_j.plot(lv, [p.hand_cost for p in pts], color=color, ls="--", marker=".",
                  label=f"{controller}, hand-tuned")
    ax_a.set_ylabel("max pairwise difference error, mm")
    ax_j.set_ylabel("J")
    for ax in (ax_a, ax_j):
        ax.set_xlabel("branch scatter, multiple of paper-rig's")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def headline_ranking(normalised: dict[str, np.ndarray]) -> str:
    """The lowest of several methods' normalised test J, and whether it is clearly lowest.

    Parameters
    ----------
    normalised : dict of str to ndarray (seeds, cases)
        Test J over the hand-tuned J, per method.

    Returns
    -------
    str
        ``"de (0.412 of hand-tuned J; no clear difference from the next, nsga2 0.414:
        -0.002 [-0.010, +0.006], 95 % CI)"``, or ``"... lower than the next, ... by ..."``
        when the stratified-bootstrap interval of the IQM difference excludes zero.
    """
    ranked = sorted(normalised, key=lambda m: iqm(normalised[m]))
    best = ranked[0]
    text = f"{best} ({iqm(normalised[best]):.3f} of hand-tuned J"
    if len(ranked) == 1:
        return text + ")"
    nxt = ranked[1]
    d = difference_ci(normalised[best], normalised[nxt], iqm, reps=REPS, seed=0)
    other = f"the next, {nxt} {iqm(normalised[nxt]):.3f}: {d.interval(3)}"
    return text + (f"; lower than {other})" if d.clear else
                   f"; no clear difference from {other})")


def _headline(res: BenchResult) -> list[str]:
    lines = []
    for controller in res.plan.controllers:
        scores = res.tests[(controller, "shared")]
        hand = scores.hand[None, :]
        parts = []
        for b in res.plan.budgets:
            normalised = {opt: scores.tuned[(opt, b)] / hand for opt in res.plan.optimizers
                          if (opt, b) in scores.tuned}
            if normalised:
                parts.append(f"{b} evaluations: {headline_ranking(normalised)}")
        where = "J on the suite's cases" if in_sample(res.plan) else "test J"
        lines.append(f"- **{controller}**: lowest {where} (IQM, normalised) at " +
                     "; ".join(parts) + ".")
    return lines


def sweep_difference(pid: SweepPoint, coop: SweepPoint) -> Difference | None:
    """Tuned asynchrony, cooperative minus PID, mm (mean over the runs), with its 95 %
    bootstrap interval over the tuning seeds; None without the runs' samples.

    A tuning seed is resampled whole, with all its sensor seeds: the sensor seeds of one
    set of gains share that set's luck, so resampling them apart would shrink the interval
    to the sensor noise and hide the spread between tuning seeds."""
    if not pid.tuned_async_runs_mm or not coop.tuned_async_runs_mm:
        return None
    per_seed = [np.array(p.tuned_async_runs_mm).mean(axis=1) for p in (coop, pid)]
    return difference_ci(per_seed[0], per_seed[1], np.mean, reps=REPS, seed=0)


def sweep_text(sweep: list[SweepPoint]) -> str:
    """The sweep's sentence: the ratio per level, and a difference between the tuned
    controllers' asynchrony only where its 95 % interval excludes zero ("no clear
    difference" elsewhere)."""
    by = {(p.controller, p.level): p for p in sweep}
    levels = [lv for lv in sorted({p.level for p in sweep})
              if ("pid", lv) in by and ("cooperative", lv) in by]
    if not levels:
        return ""

    def ratio(lv: float) -> float:
        return by[("cooperative", lv)].tuned_async_mm / by[("pid", lv)].tuned_async_mm

    ratios = ", ".join(f"{ratio(lv):.2f} at {lv:g}x" for lv in levels)
    groups: dict[str, list[str]] = {"less": [], "more": [], "none": [], "unknown": []}
    for lv in levels:
        d = sweep_difference(by[("pid", lv)], by[("cooperative", lv)])
        if d is None:
            groups["unknown"].append(f"{lv:g}x")
            continue
        kind = "none" if not d.clear else ("less" if d.value < 0 else "more")
        groups[kind].append(f"{lv:g}x ({d.interval(unit='mm')})")
    clauses = []
    if groups["less"]:
        clauses.append("less asynchrony with the cooperative controller at scatter "
                       + ", ".join(groups["less"]))
    if groups["more"]:
        clauses.append("more asynchrony with the cooperative controller at scatter "
                       + ", ".join(groups["more"]))
    if groups["none"]:
        clauses.append("no clear difference at scatter " + ", ".join(groups["none"]))
    if groups["unknown"]:
        clauses.append("no difference claimed at scatter " + ", ".join(groups["unknown"])
                       + " (the runs' samples were not kept, so there is no interval)")
    return (f"Tuned asynchrony, cooperative / PID: {ratios}. Cooperative minus PID, tuned "
            "(mean over runs, 95 % bootstrap interval over the tuning seeds): "
            + "; ".join(clauses) + ". (The paper reports about half the asynchrony on its "
            "rig.)")


def write_report(res: BenchResult, results: Path, command: str) -> Path:
    """Write ``benchmark.md``, ``benchmark.csv`` and the figures into ``results``."""
    plan = res.plan
    results.mkdir(parents=True, exist_ok=True)
    figs = results / "benchmark"
    figs.mkdir(exist_ok=True)
    write_csv(res, results / "benchmark.csv")
    plot_profiles(res, figs / "profiles.png")
    plot_convergence(res, figs / "convergence.png")
    if res.sweep:
        plot_sweep(res, figs / "heterogeneity.png")
    n_cases = len(next(iter(res.tests.values())).case_ids)
    where = (f"Tuned and reported on the {n_cases} cases of `{plan.train}` (fingerprint "
             f"`{_fingerprint(plan.train)}`, over the file and every file it names): the "
             "same cases, so the tuned J are in-sample (what the tuners reach on these "
             "trajectories and this plant, not how they generalise to others)"
             if in_sample(plan) else
             f"Tuned on `{plan.train}`, reported on `{plan.test}` ({n_cases} cases; "
             "docs/benchmark-protocol.md)")
    lines = [
        (f"# Benchmark: tuners and controllers on the suite file {plan.name}"
         if in_sample(plan) else
         f"# Benchmark: tuners and controllers on the frozen protocol ({plan.name})"),
        "",
        f"Made by `{command}` in {res.wall_s / 60:.1f} min (this run; finished studies "
        "reused from an earlier run take no time).",
        "",
        f"{where}. Budgets "
        f"{', '.join(map(str, plan.budgets))} evaluations; seeds "
        f"{', '.join(map(str, plan.seeds))}. Each study ran once at {plan.max_budget} "
        "evaluations and the smaller budgets are read off its history (exact for these "
        "optimisers: tuning/bench_plan.py). Statistics: IQM over (seed, test case) "
        "scores with 95 % stratified-bootstrap intervals, probability of a lower J than "
        "the hand-tuned gains on the same case (Agarwal et al. 2021; pneuma_gym/stats.py).",
        "",
        "## Headline",
        "",
        *_headline(res),
        "",
    ]
    for controller in plan.controllers:
        lines += [f"## 1. Tuners: {controller}", "", tuner_table(res, controller), "",
                  early_stops(res, controller), "",
                  "How to read it: the J columns are over every (seed, test case); below 1 in "
                  "the normalised column is better than the hand-tuned gains. "
                  "'Evaluations to within 5 %' counts, per seed, the evaluations until the "
                  "train J came within 5 % of the best train J any method found for this "
                  "controller and layout; wall s is the study's time at that budget.", ""]
    lines += ["![performance profiles](benchmark/profiles.png)",
              "![convergence](benchmark/convergence.png)", "",
              "## 2. Controllers by scenario family ("
              + ("the suite's cases" if in_sample(plan) else "test suite") + ")", "",
              family_table(res), "",
              "Hand-tuned gains and the CMA-ES gains of every seed at the largest budget, "
              "from full rollouts of each test case; means over cases and gain sets. "
              "Settling times are over the legs' step demands ('—': no steps in the "
              "family).", "",
              *_sweep_section(res), *_generalisation_section(res)]
    path = results / "benchmark.md"
    path.write_text("\n".join(lines))
    return path


def _fingerprint(suite: str) -> str:
    """The fingerprint of a suite (a suite file's covers the bytes of every file it names)."""
    from pneuma_gym.protocol.fingerprints import fingerprint

    return fingerprint(suite)


def _sweep_section(res: BenchResult) -> list[str]:
    """Section 3 of the report (a plan without a sweep says so)."""
    plan = res.plan
    head = ["## 3. Heterogeneity sweep: when does the cooperative controller pay?", ""]
    if not res.sweep:
        return [*head, "Not run for this plan: the sweep scatters paper-rig's branches, "
                "not the plant of these cases.", ""]
    return [*head,
            f"Branch scatter (friction, viscous, null offset, dead volume, valve flow "
            f"area) at multiples of paper-rig's; each controller tuned by CMA-ES "
            f"({plan.scatter_budget} evaluations, seeds "
            f"{', '.join(map(str, plan.scatter_seeds))}) on `{plan.scatter_scenario}`"
            + (f" ({plan.scatter_duration_s:g} s)" if plan.scatter_duration_s else "")
            + " on the scattered plant, then run with sensor seeds "
            f"{', '.join(map(str, plan.scatter_eval_seeds))}; max async = largest "
            "pairwise difference error (mean ± std over tuning seeds and sensor seeds).",
            "", sweep_table(res), "", sweep_text(res.sweep), "",
            "![heterogeneity](benchmark/heterogeneity.png)", ""]


def _generalisation_section(res: BenchResult) -> list[str]:
    """Section 4 of the report (an in-sample plan says there is nothing to compare)."""
    head = ["## 4. Generalisation: train J beside test J", ""]
    if in_sample(res.plan):
        return [*head, "Not measured: the plan tunes and reports on the same cases. Keep "
                "some of your trajectories out of the suite you tune on and bench them as "
                "a second suite file to see what carries over.", ""]
    return [*head, generalisation_table(res),
            "", "The train and test suites hold different scenarios, plants and seeds, "
            "and the test cases are longer and harder (the paper's 20 s tests), so J "
            "itself is higher on test even for the hand-tuned gains. The last two "
            "columns compare like with like: the improvement over the hand-tuned gains "
            "on train, and what is left of it on test.", ""]
