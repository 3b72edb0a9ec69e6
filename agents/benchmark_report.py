"""The report of ``python -m agents.benchmark``: ``agents.md``, ``agents.csv`` and the
learning-curve figure, in the statistics of the tuner benchmark (:mod:`pneuma_gym.stats`).

Scores are per (training seed, test case) J. Each agent's J is also divided, case by
case, by the J of the fixed gains it works around (below 1: the agent is better) and by
the hand-tuned gains' J (the normalisation of ``results/benchmark.md``, so agents and
tuners sit in one table).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agents.benchmark_plan import DEFAULT_TARGET, TASKS, AgentPlan
from pneuma_gym import protocol
from pneuma_gym.stats import difference_ci, iqm, iqm_ci, probability_of_improvement

if TYPE_CHECKING:
    from agents.benchmark_records import AgentRun, FixedBaseline

REPS = 2000


def ci(scores: np.ndarray) -> tuple[float, float, float]:
    """(IQM, lower, upper) of a (runs, cases) matrix, 95 % stratified bootstrap, as the
    tuner benchmark's tables give them."""
    return iqm_ci(scores, reps=REPS, seed=0)


def fmt(v: tuple[float, float, float], digits: int = 3) -> str:
    return f"{v[0]:.{digits}f} [{v[1]:.{digits}f}, {v[2]:.{digits}f}]"


def score_matrix(runs: list[AgentRun], task: str, algo: str) -> np.ndarray:
    """(seeds, test cases) J of one (task, algo)."""
    return np.array([r.test_j for r in runs if (r.task, r.algo) == (task, algo)])


def agent_rows(plan: AgentPlan, fixed: FixedBaseline, runs: list[AgentRun]
               ) -> list[dict[str, object]]:
    """One row per (task, algo): J, J / fixed, J / hand-tuned with intervals,
    improvement over the fixed gains, P(better than fixed), steps and wall time."""
    base = fixed.test_j[fixed.selected]
    rows = []
    for task in plan.tasks:
        for algo in plan.algos:
            j = score_matrix(runs, task, algo)
            if j.size == 0:
                continue
            ratio = ci(j / base)
            its = [r for r in runs if (r.task, r.algo) == (task, algo)]
            rows.append({
                "task": task, "algo": algo, "seeds": j.shape[0], "test_j": ci(j),
                "over_fixed": ratio, "over_hand": ci(j / fixed.hand_test_j),
                "improvement": (1.0 - ratio[0], 1.0 - ratio[2], 1.0 - ratio[1]),
                "ratio_scores": j / base,
                "p_better": probability_of_improvement(j, base[None]),
                "timesteps": int(np.median([r.timesteps for r in its])),
                "wall_s": float(np.median([r.wall_s for r in its])),
            })
    return rows


def target_verdict(row: dict[str, object], target: float = DEFAULT_TARGET) -> str:
    """Whether a row meets its target: an IQM J at least ``target`` (a fraction: 0.10 is
    10 %) lower than the fixed gains', the 95 % interval of the improvement above zero."""
    imp = row["improvement"]
    met = imp[0] >= target and imp[1] > 0.0
    return (f"{100 * target:.0f} % target {'met' if met else 'not met'}: improvement "
            f"{100 * imp[0]:.1f} % [{100 * imp[1]:.1f}, {100 * imp[2]:.1f}] (target >= "
            f"{100 * target:.0f} %, interval above 0)")


def lowest_agent(rows: list[dict[str, object]]) -> str:
    """The agent of the lowest IQM J / fixed gains, and whether it is clearly lowest: the
    95 % stratified-bootstrap interval of its IQM difference to the next agent excludes
    zero ("lower than the next"), or not ("no clear difference from the next")."""
    ranked = sorted(rows, key=lambda r: r["over_fixed"][0])
    best = ranked[0]
    text = f"{best['task']}/{best['algo']}, {fmt(best['over_fixed'])} of the fixed gains' J"
    if len(ranked) == 1:
        return text
    nxt = ranked[1]
    d = difference_ci(best["ratio_scores"], nxt["ratio_scores"], iqm, reps=REPS, seed=0)
    other = (f"the next, {nxt['task']}/{nxt['algo']} {nxt['over_fixed'][0]:.3f}: "
             f"{d.interval(3)}")
    return text + (f"; lower than {other}" if d.clear else
                   f"; no clear difference from {other}")


def tuner_rows(csv_path: Path, test_suite: str, controller: str = "cooperative",
               layout: str = "shared") -> list[dict[str, object]]:
    """The tuner benchmark's rows of ``controller``/``layout`` at its largest budget, from
    its CSV (``results/benchmark.csv``): (method, IQM of J / hand-tuned with interval).
    Empty when the file is absent or scored other cases than ``test_suite``'s.

    Raises
    ------
    ValueError
        A file that exists but cannot be read, is not UTF-8 CSV or lacks the tuner
        benchmark's columns (naming the file)."""
    if "\x00" not in str(csv_path) and not csv_path.exists():
        return []
    from pneuma_gym.toml_files import decode_error, open_text

    need = {"controller", "layout", "case", "budget", "method", "seed", "test_j_over_hand"}
    what = "tuner benchmark CSV"
    with open_text(csv_path, what, ValueError) as f:
        try:
            reader = csv.DictReader(f)
            if not need <= set(reader.fieldnames or ()):
                raise ValueError(f"{what} {str(csv_path)!r} lacks the columns "
                                 f"{', '.join(sorted(need - set(reader.fieldnames or ())))}")
            rows = [r for r in reader
                    if (r["controller"], r["layout"]) == (controller, layout)]
        except UnicodeDecodeError as exc:
            raise decode_error(csv_path, what, ValueError, exc) from None
        except csv.Error as exc:
            raise ValueError(f"{what} {str(csv_path)!r} is not valid CSV: {exc}") from None
    if {r["case"] for r in rows} != set(protocol.get_suite(test_suite).case_ids):
        return []
    try:
        top = max(int(r["budget"]) for r in rows)
        for r in rows:
            float(r["test_j_over_hand"])
    except (TypeError, ValueError):
        raise ValueError(f"{what} {str(csv_path)!r}: a budget or test_j_over_hand is not "
                         "a number") from None
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method
               and int(r["budget"]) in (top, 0)]
        seeds = sorted({r["seed"] for r in sel})
        cases = list(dict.fromkeys(r["case"] for r in sel))
        m = np.array([[float(next(r["test_j_over_hand"] for r in sel
                                  if r["seed"] == s and r["case"] == c)) for c in cases]
                      for s in seeds])
        out.append({"method": method, "budget": top if method != "hand-tuned" else 0,
                    "over_hand": ci(m)})
    return out


def write_csv(plan: AgentPlan, fixed: FixedBaseline, runs: list[AgentRun],
              path: Path) -> None:
    """Every (task, algo, seed, case) score, and the fixed gains' per seed."""
    cases = protocol.get_suite(plan.test_suite).case_ids
    base = fixed.test_j[fixed.selected]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task", "algo", "seed", "case", "test_j", "test_j_over_fixed",
                    "test_j_over_hand", "timesteps", "wall_s"])
        studies = plan.fixed.studies(plan.train_suite)
        for study, js in zip(studies, fixed.test_j, strict=True):
            algo = "cmaes" if study.suite == plan.train_suite else f"cmaes on {study.suite}"
            for c, j, b, h in zip(cases, js, base, fixed.hand_test_j, strict=True):
                w.writerow(["fixed", algo, study.seed, c, f"{j:.6g}", f"{j / b:.6g}",
                            f"{j / h:.6g}", study.budget, ""])
        for r in runs:
            for c, j, b, h in zip(cases, r.test_j, base, fixed.hand_test_j, strict=True):
                w.writerow([r.task, r.algo, r.seed, c, f"{j:.6g}", f"{j / b:.6g}",
                            f"{j / h:.6g}", r.timesteps, f"{r.wall_s:.1f}"])


def write_fixed(plan: AgentPlan, fixed: FixedBaseline, path: Path) -> None:
    """The selected fixed gains with their validation and test J (``make bench`` reads the
    validation J as the target of ``train_s_to_fixed``)."""
    g = fixed.gains[fixed.selected]
    path.write_text(json.dumps({
        "controller": g.controller, "layout": g.layout, "gains": g.as_dict(),
        "cmaes_seed": plan.fixed.studies(plan.train_suite)[fixed.selected].seed,
        "tuned_on": plan.fixed.studies(plan.train_suite)[fixed.selected].suite,
        "train_suite": plan.train_suite,
        "val_suite": plan.val_suite, "val_j": float(fixed.val_j[fixed.selected].mean()),
        "test_suite": plan.test_suite,
        "test_j": float(fixed.test_j[fixed.selected].mean()),
    }, indent=2) + "\n")


def _study_groups(plan: AgentPlan) -> list[tuple[str, int, tuple[int, ...]]]:
    """(suite, budget, seeds) of the plan's fixed-gain studies."""
    own = [(plan.train_suite, plan.fixed.budget, plan.fixed.seeds)] if plan.fixed.seeds else []
    return own + list(plan.fixed.extra)


def curve_band(runs: list[AgentRun], fixed_val: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Learning curve of one (task, algo): timesteps, and IQM with 95 % band of the
    validation J / fixed-gain validation J over (seeds, val cases) at each point (the
    points every seed reached)."""
    n = min(len(r.curve) for r in runs)
    steps = np.array([np.median([r.curve[k, 0] for r in runs]) for k in range(n)])
    mid, lo, hi = (np.empty(n) for _ in range(3))
    for k in range(n):
        m = np.array([r.curve[k, 1:] / fixed_val for r in runs])
        mid[k], lo[k], hi[k] = ci(m)
    return steps, mid, lo, hi


def plot_curves(plan: AgentPlan, fixed: FixedBaseline, runs: list[AgentRun],
                path: Path) -> None:
    """One panel per task: validation J / fixed gains against environment steps, one
    line per algorithm with its 95 % band; the fixed gains at 1, the task's target below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(plan.tasks), figsize=(4.6 * len(plan.tasks), 3.6),
                             squeeze=False)
    fixed_val = fixed.val_j[fixed.selected]
    for ax, task in zip(axes[0], plan.tasks, strict=True):
        for algo in plan.algos:
            its = [r for r in runs if (r.task, r.algo) == (task, algo) and len(r.curve)]
            if not its:
                continue
            steps, mid, lo, hi = curve_band(its, fixed_val)
            (line,) = ax.plot(steps, mid, marker="o", ms=3, label=algo)
            ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
        ax.axhline(1.0, color="k", lw=1, label="fixed gains (CMA-ES)")
        ax.axhline(1.0 - plan.target(task), color="k", lw=1, ls="--", label="target")
        ax.set_title(f"{task}: {TASKS[task].env_id.split('/')[-1]}", fontsize=10)
        ax.set_xscale("log")
        ax.set_xlabel("environment steps (log scale)")
        ax.set_ylabel(f"{plan.val_suite} J / fixed gains (IQM, 95 % CI)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(plan: AgentPlan, fixed: FixedBaseline, runs: list[AgentRun],
                 results: Path, command: str = "", wall_s: float = 0.0,
                 tuner_csv: Path | None = None) -> Path:
    """Write ``agents.md``, ``agents.csv`` and ``agents/learning_curves.png`` into
    ``results``; return the path of ``agents.md``."""
    results.mkdir(parents=True, exist_ok=True)
    (results / "agents").mkdir(exist_ok=True)
    write_csv(plan, fixed, runs, results / "agents.csv")
    write_fixed(plan, fixed, results / "agents" / "fixed_gains.json")
    plot_curves(plan, fixed, runs, results / "agents" / "learning_curves.png")
    rows = agent_rows(plan, fixed, runs)
    fixed_row = ci(fixed.test_j[fixed.selected][None])
    sel = fixed.selected_label
    lines = [
        f"# Agents on the benchmark protocol ({plan.name})", "",
        f"Made by `{command}` in {wall_s / 60:.1f} min (this run; finished trainings "
        "reused from an earlier run take no time). The trainings took "
        f"{sum(r.wall_s for r in runs) / 60:.0f} min in all (their own wall times, "
        "validation evaluations included; test scoring and the fixed gains' studies "
        "not).", "",
        f"Trained on `{plan.train_suite}`, each training's checkpoint selected on "
        f"`{plan.val_suite}` (best validation J of {plan.evaluations} evaluations), "
        f"reported on `{plan.test_suite}` ({fixed.test_j.shape[1]} cases), seeds "
        f"{', '.join(map(str, plan.seeds))}. Every agent works on the cooperative "
        "controller around the same fixed gains: the best on "
        f"`{plan.val_suite}` of the CMA-ES studies "
        + " and ".join(f"on `{suite}` ({budget} evaluations, seeds "
                       f"{', '.join(map(str, seeds))})"
                       for suite, budget, seeds in _study_groups(plan))
        + f": here {sel}. Statistics: IQM over (seed, test case) with 95 % "
        "stratified-bootstrap intervals; P(better) is the probability that an agent's "
        "run scores a lower J than the fixed gains on the same case (docs/agents.md).", "",
        "## Headline", "",
    ]
    for r in rows:
        lines.append(f"- {r['task']}/{r['algo']}: test J / fixed gains "
                     f"{fmt(r['over_fixed'])}; {target_verdict(r, plan.target(r['task']))}.")
    if rows:
        lines.append(f"- lowest test J of all agents: {lowest_agent(rows)}.")
    lines += ["", "## Agents against the fixed gains", "",
              "| task | algorithm | seeds | env steps | wall s (median) | test J, IQM [95 % CI] "
              "| J / fixed gains | improvement | P(better than fixed) |",
              "|---|---|---|---|---|---|---|---|---|",
              f"| fixed gains | {sel} | 1 | — | — | {fmt(fixed_row)} | "
              "1.000 | — | 0.50 |"]
    for r in rows:
        imp = r["improvement"]
        lines.append(
            f"| {r['task']} | {r['algo']} | {r['seeds']} | {r['timesteps']} | "
            f"{r['wall_s']:.0f} | {fmt(r['test_j'])} | {fmt(r['over_fixed'])} | "
            f"{100 * imp[0]:.1f} % [{100 * imp[1]:.1f}, {100 * imp[2]:.1f}] | "
            f"{r['p_better']:.2f} |")
    tuners = tuner_rows(tuner_csv, plan.test_suite) if tuner_csv is not None else []
    lines += ["", "## Combined: tuners and agents, cooperative controller", "",
              "Test J divided case by case by the hand-tuned gains' J (IQM [95 % CI]), the "
              "normalisation of `results/benchmark.md`"
              + (f" (tuner rows from `{tuner_csv}`)." if tuners else
                 f"; no tuner rows: no tuner benchmark CSV of `{plan.test_suite}`."), "",
              "| method | J / hand-tuned |", "|---|---|"]
    for t in tuners:
        budget = f" ({t['budget']} evaluations)" if t["budget"] else ""
        lines.append(f"| tuner: {t['method']}{budget} | {fmt(t['over_hand'])} |")
    lines.append("| CMA-ES gains of the agents' studies (all seeds) | "
                 f"{fmt(ci(fixed.test_j / fixed.hand_test_j))} |")
    lines.append(f"| fixed gains the agents work around ({sel}) | "
                 f"{fmt(ci(fixed.test_j[fixed.selected][None] / fixed.hand_test_j))} |")
    for r in rows:
        lines.append(f"| agent: {r['task']}/{r['algo']} | {fmt(r['over_hand'])} |")
    lines += ["", "## Learning curves", "",
              "![learning curves](agents/learning_curves.png)", "",
              f"Validation J ({plan.val_suite}) divided case by case by the fixed gains', "
              "IQM over (seed, case) with the 95 % band, against environment steps.", ""]
    path = results / "agents.md"
    path.write_text("\n".join(lines))
    return path
