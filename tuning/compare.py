"""The paper comparison: tune PID and cooperative alike, evaluate both and the hand-tuned
gains on randomised plants, tabulate the paper's quantities beside its reported values."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.paper import PAPER_REPORTED, QUANTITIES, markdown_table, paper_quantities
from pneuma_gym.params import resolve
from pneuma_gym.randomization import randomized_plants
from pneuma_gym.rollout import simulate
from pneuma_gym.toml_files import check_output_dir
from tuning.config import MAXIMA, ConfigError, TuneConfig
from tuning.run import RunResult, reference_case, tune


def compare(cfg: TuneConfig, n_eval_plants: int = 5, results_dir: Path | None = None,
            title: str = "Tuned PID vs tuned cooperative controller",
            command: str = "") -> str:
    """Tune both controllers with ``cfg`` (controller ignored), evaluate, write tables.

    Returns the Markdown report; writes ``compare.md`` and ``compare.csv`` to
    ``results_dir`` (default: ``cfg.out``).

    Parameters
    ----------
    cfg : TuneConfig
        The run configuration; its ``controller`` is ignored (both are tuned).
    n_eval_plants : int
        Randomised plants for the comparison, drawn from seed ``10000 + cfg.seed`` (never
        used in tuning).
    results_dir : pathlib.Path, optional
        Where ``compare.md`` and ``compare.csv`` go; ``cfg.out`` if None.
    title : str
        Heading of the report.
    command : str
        The command line that made it, quoted in the report.

    Returns
    -------
    str
        The Markdown report (also written to ``compare.md``).

    Raises
    ------
    ConfigError, ParameterError, ScenarioError
        See :func:`check_compare` (raised before anything is tuned or written).
    """
    out = Path(cfg.out)
    results_dir = results_dir or out
    check_compare(cfg, n_eval_plants, results_dir)
    runs: dict[str, RunResult] = {}
    for controller in ("pid", "cooperative"):
        c = dataclasses.replace(cfg, controller=controller, out=str(out / controller),
                                study_name="")
        runs[controller] = tune(c)
    base = resolve(cfg.plant)
    plants = randomized_plants(base, n_eval_plants, seed=10_000 + cfg.seed)
    solver = cfg.solver
    entries: dict[str, GainSet] = {
        "pid (hand-tuned)": hand_tuned("pid"),
        "pid (tuned)": runs["pid"].best,
        "cooperative (hand-tuned)": hand_tuned("cooperative"),
        "cooperative (tuned)": runs["cooperative"].best,
    }
    columns: dict[str, dict[str, list[float]]] = {}
    costs: dict[str, list[float]] = {}
    for name, gains in entries.items():
        per = [paper_quantities(ro) | {"J": ro.cost.total}
               for ro in (simulate(gains, scenario=cfg.scenarios[0], plant=p,
                                   seed=cfg.seed + i, solver=solver)
                          for i, p in enumerate(plants))]
        columns[name] = {k: [q[k] for q in per] for k in QUANTITIES}
        costs[name] = [q["J"] for q in per]
    paper = {"pid (tuned)": PAPER_REPORTED["pid"],
             "cooperative (tuned)": PAPER_REPORTED["cooperative"]}
    table = markdown_table(columns, paper)
    jrow = " | ".join(f"{np.mean(v):.3f} ± {np.std(v):.3f}" for v in costs.values())
    lines = [
        f"# {title}",
        "",
        *([f"Made by `{command}`.", ""] if command else []),
        f"Both controllers tuned by `{cfg.optimizer}` with budget {cfg.budget}, seed "
        f"{cfg.seed}, on {', '.join(cfg.scenarios)} / `{cfg.plant}` "
        f"({'nominal plant' if cfg.n_plants == 0 else f'{cfg.n_plants} randomised plants'}"
        f"); evaluated on {n_eval_plants} randomised plants (seed {10_000 + cfg.seed}, not "
        "used in tuning), mean ± std. "
        f"Solver: {'fast (1 ms steps, never split)' if cfg.fast else 'default'}.",
        "",
        "Tuned gains: " + "; ".join(f"{c}: {r.best.as_dict()} (J = {r.best_cost:.3f} in "
                                    f"{r.n_evaluations} evaluations, {r.wall_s:.0f} s)"
                                    for c, r in runs.items()),
        "",
        table,
        "",
        "| cost J | " + " | ".join(entries) + " |",
        "|---|" + "---|" * len(entries),
        f"| J | {jrow} |",
        "",
        "The paper's columns give what its text states (Sec. 5.2-5.3); '~' marks values "
        "read off the text, beta for PID derived from 'about half'.",
    ]
    report = "\n".join(lines) + "\n"
    results_dir.mkdir(parents=True, exist_ok=True)
    (results_dir / "compare.md").write_text(report)
    with (results_dir / "compare.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["entry", "plant", "J", *QUANTITIES])
        for name in entries:
            for i in range(n_eval_plants):
                w.writerow([name, i, f"{costs[name][i]:.6g}",
                            *(f"{columns[name][k][i]:.6g}" for k in QUANTITIES)])
    return report


def check_compare(cfg: TuneConfig, n_eval_plants: int, results_dir: Path) -> None:
    """Everything :func:`compare` needs, checked before the first of its two studies runs.

    Raises
    ------
    ConfigError
        ``n_eval_plants`` not a whole number in [1, 1000] (the ``n_plants`` limit of
        :data:`~tuning.config.MAXIMA`);
        a gains file as ``--warm-start`` (compare tunes both controllers, a file holds
        one's gains); an ``--out`` or ``--results`` that cannot be a folder.
    ParameterError, ScenarioError
        An unknown or invalid plant or scenario.
    """
    most = MAXIMA["n_plants"]
    if isinstance(n_eval_plants, bool) or not isinstance(n_eval_plants, int) or not (
            1 <= n_eval_plants <= most):
        raise ConfigError(f"--eval-plants = {n_eval_plants!r} must be a whole number in "
                          f"[1, {most}]")
    if cfg.warm_start not in ("hand-tuned", "none"):
        raise ConfigError(f"--warm-start {cfg.warm_start!r}: compare tunes both controllers "
                          "and a gains file holds one's; use 'hand-tuned' or 'none'")
    check_output_dir(cfg.out, "--out", ConfigError)
    check_output_dir(results_dir, "--results", ConfigError)
    reference_case(cfg)
