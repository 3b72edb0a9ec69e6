"""The report of ``python -m agents.amortized``: ``amortized.md``, ``amortized.csv`` and
two figures (per-case improvement against the hindsight oracle's; the supervised tuner
against the number of labelled contexts).

Every method's test J is divided, case by case, by the fixed gains' J (below 1: better).
A row's figure is the IQM over (seed, case) of that ratio, with two 95 % intervals: the
stratified bootstrap over seeds (the protocol's; a single point for a deterministic
method) and the bootstrap over cases (how much the figure depends on which 16 cases were
drawn). "Captured" is the row's improvement as a fraction of the hindsight oracle's.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agents.benchmark_plan import DEFAULT_TARGET, TUNER_TARGET
from pneuma_gym.protocol import get_suite
from pneuma_gym.stats import (
    case_bootstrap_ci,
    case_difference_ci,
    iqm,
    iqm_ci,
    probability_of_improvement,
)

if TYPE_CHECKING:
    from agents.amortized_records import AmortizedResults

REPS = 2000
#: the contextual RL tuner's target (>= 8 % lower IQM J than the fixed gains, interval > 0)
#: and the residual agent's (10 %): the agent benchmark's plans judge them alike
TARGET = TUNER_TARGET
RESIDUAL_TARGET = DEFAULT_TARGET
ORACLE = "hindsight oracle (results/oracle.csv)"
SEARCH = "per-case search (hindsight)"


def ratio_rows(res: AmortizedResults) -> list[dict[str, object]]:
    """One row per method: IQM of J / fixed with both intervals, improvement, P(better),
    the fraction of the oracle's improvement captured, the time to gains."""
    base = res.test_j["fixed gains"][0]
    oracle_key = ORACLE if ORACLE in res.test_j else SEARCH
    oracle_imp = 1.0 - iqm(res.test_j[oracle_key] / base)
    rows = []
    for name, j in res.test_j.items():
        r = j / base
        mid, lo, hi = iqm_ci(r, reps=REPS, seed=0)
        clo, chi = case_bootstrap_ci(r, reps=REPS, seed=0)
        imp = 1.0 - mid
        rows.append({"method": name, "runs": j.shape[0], "ratio": (mid, lo, hi),
                     "case_ci": (clo, chi), "improvement": imp, "scores": r,
                     "p_better": probability_of_improvement(j, base[None]),
                     "captured": imp / oracle_imp if oracle_imp > 0 else float("nan"),
                     "time": res.seconds_to_gains.get(name, "")})
    return rows


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _lower_or_higher(improvement: float) -> str:
    """``"8.1 % lower"`` or ``"0.6 % higher"``: an improvement as a change of J."""
    return (f"{100 * improvement:.1f} % lower" if improvement >= 0
            else f"{-100 * improvement:.1f} % higher")


def change_from_fixed(mid: float, intervals: list[tuple[float, float]]) -> str:
    """A J / fixed ratio as a sentence: ``"2.7 % lower J than the fixed gains"`` (or
    higher) only where every 95 % interval of the ratio excludes 1, else ``"no clear
    difference from the fixed gains (IQM 0.998 of their J)"``."""
    if all(hi < 1.0 for _, hi in intervals) or all(lo > 1.0 for lo, _ in intervals):
        return f"{_lower_or_higher(1 - mid)} J than the fixed gains"
    return f"no clear difference from the fixed gains (IQM {mid:.3f} of their J)"


def target_line(row: dict[str, object]) -> str:
    """Whether an RL row meets the target (>= 8 %, both intervals above 0)."""
    mid, lo, hi = row["ratio"]
    clo, chi = row["case_ci"]
    met = 1 - mid >= TARGET and hi < 1.0 and chi < 1.0
    return (f"{row['method']}: {change_from_fixed(mid, [(lo, hi), (clo, chi)])} "
            f"(improvement, seeds: [{_pct(1 - hi)}, {_pct(1 - lo)}], cases: "
            f"[{_pct(1 - chi)}, {_pct(1 - clo)}]); the {100 * TARGET:.0f} % target "
            f"{'is met' if met else 'is not met'}")


def comparison(a: dict[str, object], b: dict[str, object]) -> str:
    """A sentence comparing two rows: a difference only where the 95 % interval of the
    IQM difference of J / fixed excludes zero (paired bootstrap over the test cases, so
    that two deterministic methods get an interval too)."""
    d = case_difference_ci(a["scores"], b["scores"], iqm, reps=REPS, seed=0)
    if not d.clear:
        return (f"no clear difference between the {a['method']} and the {b['method']} "
                f"({d.interval(3)} in J / fixed, over cases)")
    better, worse = (a, b) if d.value < 0 else (b, a)
    return (f"lower J for the {better['method']} than for the {worse['method']} "
            f"({a['method']} minus {b['method']}: {d.interval(3)} in J / fixed, over "
            "cases)")


def write_csv(res: AmortizedResults, path: Path) -> None:
    """Every (method, run, case) test J with the fixed gains' and the oracle's."""
    cases = get_suite(res.extra["test_suite"]).cases
    base = res.test_j["fixed gains"][0]
    oracle = res.test_j.get(ORACLE, res.test_j[SEARCH])[0]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "run", "case", "family", "test_j", "fixed_j",
                    "j_over_fixed", "oracle_j"])
        for name, j in res.test_j.items():
            for k, row in enumerate(j):
                for c, v, b, o in zip(cases, row, base, oracle, strict=True):
                    w.writerow([name, k, c.case_id, c.family, f"{v:.6g}", f"{b:.6g}",
                                f"{v / b:.6g}", f"{o:.6g}"])


def plot_per_case(res: AmortizedResults, path: Path) -> None:
    """Per test case: each method's improvement over the fixed gains (mean over runs)
    against the hindsight oracle's improvement on that case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = res.test_j["fixed gains"][0]
    oracle = res.test_j.get(ORACLE, res.test_j[SEARCH])[0]
    x = 100 * (1 - oracle / base)
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    markers = iter("osD^v<>pXh*")
    for name, j in res.test_j.items():
        if name in ("fixed gains", ORACLE):
            continue
        y = 100 * (1 - (j / base).mean(axis=0))
        ax.scatter(x, y, label=name, marker=next(markers, "o"), s=28, alpha=0.8)
    top = max(1.0, float(np.nanmax(x)) * 1.1)
    ax.plot([0, top], [0, top], "k--", lw=1, label="as much as the oracle")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("hindsight oracle's improvement on the case, % of the fixed gains' J")
    ax.set_ylabel("method's improvement, % (mean over seeds)")
    ax.set_title(f"per-case improvement over the fixed gains ({res.extra['test_suite']})",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_contexts(res: AmortizedResults, path: Path) -> None:
    """The supervised tuner's test improvement (IQM, case-bootstrap band) against the
    number of labelled contexts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = res.test_j["fixed gains"][0]
    n = [c["contexts"] for c in res.curve]
    mids, los, his = [], [], []
    for c in res.curve:
        r = c["test_j"][None] / base
        lo, hi = case_bootstrap_ci(r, reps=REPS, seed=0)
        mids.append(100 * (1 - iqm(r)))
        los.append(100 * (1 - hi))
        his.append(100 * (1 - lo))
    fig, ax = plt.subplots(figsize=(5.6, 3.8))
    ax.plot(n, mids, marker="o", label="supervised tuner (observation features)")
    ax.fill_between(n, los, his, alpha=0.2)
    ax.axhline(100 * TARGET, color="k", ls="--", lw=1, label="target of the RL tuner")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("labelled training contexts (log scale)")
    ax.set_ylabel("test improvement over fixed gains, % (IQM)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def agents_csv_ratio(path: Path, task: str, algo: str) -> tuple[float, float, float] | None:
    """IQM [95 % CI] of ``test_j_over_fixed`` of (task, algo) in an ``agents.csv`` of
    ``python -m agents.benchmark``; None when the file or the rows are absent."""
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if (r["task"], r["algo"]) == (task, algo)]
    if not rows:
        return None
    seeds = sorted({r["seed"] for r in rows})
    m = np.array([[float(r["test_j_over_fixed"]) for r in rows if r["seed"] == s]
                  for s in seeds])
    return iqm_ci(m, reps=REPS, seed=0)


def _residual_lines(res: AmortizedResults) -> list[str]:
    """The residual PPO on train-proc-v0 beside the train-v0 one (results/agents.csv)."""
    base = res.test_j["fixed gains"][0]
    j = np.array([r.test_j for r in res.runs if (r.task, r.algo) == ("residual", "ppo")])
    if j.size == 0:
        return []
    mid, lo, hi = iqm_ci(j / base, reps=REPS, seed=0)
    clo, chi = case_bootstrap_ci(j / base, reps=REPS, seed=0)
    lines = ["## The residual agent on the procedural distribution", "",
             f"`ValveControl-v0` residual PPO trained on `train-proc-v0` ({j.shape[0]} "
             f"seeds), around the same fixed gains: test J / fixed gains "
             f"{mid:.3f} [{lo:.3f}, {hi:.3f}] (cases: [{clo:.3f}, {chi:.3f}]): "
             f"{change_from_fixed(mid, [(lo, hi), (clo, chi)])}; the target of "
             f"{100 * RESIDUAL_TARGET:.0f} % "
             f"{'is met' if 1 - mid >= RESIDUAL_TARGET and hi < 1 else 'is not met'}."]
    old = res.extra.get("residual_train_v0")
    if old is not None:
        lines.append(f"Trained on `train-v0` (8 contexts; `results/agents.md`, around "
                     f"its own fixed gains) the same agent scores {old[0]:.3f} "
                     f"[{old[1]:.3f}, {old[2]:.3f}] of its fixed gains' J.")
    lines += ["", f"The agent plan's own report: `{res.agents_report}`.", ""]
    return lines


def write_report(res: AmortizedResults, results: Path) -> Path:
    """Write ``amortized.md``, ``amortized.csv`` and ``amortized/*.png``; return the path
    of ``amortized.md``."""
    results.mkdir(parents=True, exist_ok=True)
    (results / "amortized").mkdir(exist_ok=True)
    write_csv(res, results / "amortized.csv")
    plot_per_case(res, results / "amortized" / "per_case.png")
    plot_contexts(res, results / "amortized" / "contexts.png")
    rows = ratio_rows(res)
    by = {r["method"]: r for r in rows}
    plan, fixed = res.plan, res.fixed
    test_suite = res.extra["test_suite"]
    val_suite = res.extra["val_suite"]
    groups: dict[str, float] = {}
    for label, v in zip(fixed.labels, fixed.val_j.mean(axis=1), strict=True):
        suite = label.split(" on ", 1)[1]
        groups[suite] = min(groups.get(suite, np.inf), float(v))
    lines = [
        "# Amortised gain tuners: one forward pass against a study per case", "",
        f"Made by `{res.command}` ({res.wall_s / 60:.1f} min this run; cached searches and "
        "trainings are read back). Statistics: IQM over (seed, case) of test J divided "
        "case by case by the fixed gains' J, with the 95 % stratified-bootstrap interval "
        "over seeds (the protocol's; a point for a deterministic method) and the 95 % "
        "bootstrap interval over cases; P(better): probability that a run scores lower J "
        "than the fixed gains on the same case. Module: `agents/amortized.py`.", "",
        "## Setup", "",
        f"* **Fixed gains**: the CMA-ES study of lowest `{val_suite}` mean J among "
        + "; ".join(f"`{s}` (best val J {v:.4f})" for s, v in groups.items())
        + f": {fixed.selected_label}, gains "
        + ", ".join(f"{k} {v:.4g}" for k, v in fixed.gains[fixed.selected].as_dict().items())
        + ". Every method below corrects them as `fixed * 4 ** a`, a in [-1, 1]^4 "
          "(GainTuning-v0's scale mode).",
        f"* **Labels**: {len(res.labels.j)} contexts of `{plan.label_suite}`, one CMA-ES "
        f"search each ({plan.label_budget} rollouts, population {plan.label_popsize}, from "
        f"the fixed gains); the search lowers their J by "
        f"{_pct(1 - iqm((res.labels.j / res.labels.j_fixed)[None]))} (IQM).",
        f"* **Per-family gains**: one search per family ({plan.family_budget} points, each "
        f"the mean J over the family's first {plan.family_contexts} labelled contexts).",
        f"* **Supervised tuner**: ridge regression of the labels on the 20 observation "
        f"features (degree {res.supervised.tuner.degree}, penalty "
        f"{res.supervised.tuner.ridge:g}, chosen among degrees {plan.degrees} x penalties "
        f"{plan.ridges} by `{val_suite}` IQM J / fixed, {res.supervised.val_score:.3f}); "
        f"*family given*: the same with the family's indicator as 8 more features "
        f"(degree {res.privileged.tuner.degree}, penalty {res.privileged.tuner.ridge:g}).",
        f"* **RL tuners**: GainTuning-v0 in scale mode, reward -ln J, trained on fresh "
        f"`train-proc-v0` draws, checkpoint of lowest `{val_suite}` mean J "
        f"(`{res.agents_report}`).",
        f"* **Per-case search**: the labels' search run on each `{test_suite}` case itself "
        "(hindsight); the **hindsight oracle** is `results/oracle.csv`'s oracle-fixed J "
        "(480 rollouts over the full gain bounds, tuned around other fixed gains).", "",
        "## Headline", "",
    ]
    for name in (k for k in res.test_j if k.startswith("RL tuner")):
        lines.append(f"- {target_line(by[name])}.")
    rl = [by[k] for k in res.test_j if k.startswith("RL tuner")]
    sup = by["supervised tuner"]
    if rl:
        best_rl = min(rl, key=lambda r: r["ratio"][0])
        lines.append(f"- Supervised against the best RL tuner: {comparison(sup, best_rl)}.")
    lines.append(f"- Supervised against per-family gains: "
                 f"{comparison(sup, by['per-family gains'])}.")
    lines.append(f"- The supervised tuner captures {_pct(sup['captured'])} of the hindsight "
                 f"oracle's improvement ({_pct(sup['improvement'])} of "
                 f"{_pct(by.get(ORACLE, by[SEARCH])['improvement'])}), in one forward pass"
                 + ("" if sup["case_ci"][1] < 1.0 else
                    f"; its interval over cases, [{sup['case_ci'][0]:.3f}, "
                    f"{sup['case_ci'][1]:.3f}] of the fixed gains' J, includes no change")
                 + ".")
    lines += ["", "## Methods on the test suite", "",
              f"`{test_suite}`, {res.test_j['fixed gains'].shape[1]} cases.", "",
              "| method | runs | J / fixed, IQM [95 % CI over seeds] | 95 % CI over cases "
              "| improvement | P(better) | oracle's improvement captured | time to gains "
              "for a new case |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mid, lo, hi = r["ratio"]
        clo, chi = r["case_ci"]
        lines.append(f"| {r['method']} | {r['runs']} | {mid:.3f} [{lo:.3f}, {hi:.3f}] | "
                     f"[{clo:.3f}, {chi:.3f}] | {_pct(r['improvement'])} | "
                     f"{r['p_better']:.2f} | {_pct(r['captured'])} | {r['time']} |")
    lines += ["", "![per-case improvement](amortized/per_case.png)", "",
              "Each point is one test case: the method's improvement over the fixed gains "
              "(mean over seeds) against the hindsight oracle's on that case.", ""]
    lines += _limits(res, by)
    lines += _residual_lines(res)
    path = results / "amortized.md"
    path.write_text("\n".join(lines))
    return path


def _limits(res: AmortizedResults, by: dict[str, dict[str, object]]) -> list[str]:
    """What limits the tuners: features (the family given) and the number of contexts."""
    base = res.test_j["fixed gains"][0]
    lines = ["## What limits the amortised tuners", "",
             f"* **Features.** Given the case's family as well, the supervised tuner "
             f"scores {by['supervised, family given']['ratio'][0]:.3f} of the fixed gains' "
             f"J against {by['supervised tuner']['ratio'][0]:.3f}; "
             f"{comparison(by['supervised, family given'], by['supervised tuner'])}. "
             f"Its labels are the per-context optimum found by search; the same search on "
             f"the test cases themselves reaches {by[SEARCH]['ratio'][0]:.3f}: that is "
             "the room a tuner of perfect features would have, up to the search's noise.",
             "* **Contexts.** The supervised tuner fitted on the first n labelled contexts "
             "(degree and penalty re-selected on validation for each n):", "",
             "| contexts | val IQM J / fixed | test IQM J / fixed [95 % CI over cases] |",
             "|---|---|---|"]
    for c in res.curve:
        r = c["test_j"][None] / base
        lo, hi = case_bootstrap_ci(r, reps=REPS, seed=0)
        lines.append(f"| {c['contexts']} | {c['val_iqm_over_fixed']:.3f} | "
                     f"{iqm(r):.3f} [{lo:.3f}, {hi:.3f}] |")
    lines += ["", "![contexts](amortized/contexts.png)", ""]
    return lines
