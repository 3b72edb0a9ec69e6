"""The paper comparison: tune PID and cooperative alike, evaluate both and the hand-tuned
gains on randomised plants, tabulate the paper's quantities beside its reported values.

The two studies are ordinary runs (:func:`tuning.run.tune`) in ``<out>/pid`` and
``<out>/cooperative``; both are checked (inputs and run folders) before the first starts.
The paper's reported values are for its own hand-adjusted controllers, so they stand
beside the hand-tuned columns, headed "paper (hand-adjusted PID)" and so on.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.paper import PAPER_REPORTED, QUANTITIES, markdown_table, paper_quantities
from pneuma_gym.params import resolve
from pneuma_gym.randomization import randomized_plants
from pneuma_gym.rollout import simulate
from pneuma_gym.toml_files import check_output_dir
from tuning.config import MAXIMA, ConfigError, TuneConfig, cases_label
from tuning.run import RunResult, check_inputs, search_time_s, tune
from tuning.run_folder import check_folder_owner, check_run_folder

#: the compared gains: column name -> (controller, tuned?)
ENTRIES: dict[str, tuple[str, bool]] = {
    "PID hand-tuned": ("pid", False),
    "PID tuned": ("pid", True),
    "cooperative hand-tuned": ("cooperative", False),
    "cooperative tuned": ("cooperative", True),
}
#: hand-tuned column -> (heading of the paper's column beside it, PAPER_REPORTED key)
PAPER_COLUMNS: dict[str, tuple[str, str]] = {
    "PID hand-tuned": ("paper (hand-adjusted PID)", "pid"),
    "cooperative hand-tuned": ("paper (hand-adjusted cooperative)", "cooperative"),
}


def study_configs(cfg: TuneConfig) -> dict[str, TuneConfig]:
    """The two studies of a comparison: ``cfg`` for each controller, in ``<out>/<name>``.

    Parameters
    ----------
    cfg : TuneConfig
        The comparison's configuration (its ``controller`` and ``study_name`` are not
        used).

    Returns
    -------
    dict
        ``"pid"`` and ``"cooperative"`` -> the run configuration of each.
    """
    return {c: dataclasses.replace(cfg, controller=c, out=str(Path(cfg.out) / c),
                                   study_name="") for c in ("pid", "cooperative")}


def compare(cfg: TuneConfig, n_eval_plants: int = 5, results_dir: Path | None = None,
            title: str = "Tuned PID vs tuned cooperative controller",
            command: str = "", *, force: bool = False,
            notify: Callable[[str], None] | None = None) -> str:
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
    force : bool
        Passed to :func:`tuning.run.tune` for both studies: a study folder of other
        settings is moved aside instead of refused.
    notify : callable, optional
        Gets the runs' messages (compiling, moved folders).

    Returns
    -------
    str
        The Markdown report (also written to ``compare.md``).

    Raises
    ------
    ConfigError, ParameterError, ScenarioError
        See :func:`check_compare` (raised before anything is tuned or written).
    """
    results_dir = results_dir or Path(cfg.out)
    configs = check_compare(cfg, n_eval_plants, results_dir, force)
    runs: dict[str, RunResult] = {c: tune(sub, force=force, notify=notify)
                                  for c, sub in configs.items()}
    base = resolve(cfg.plant)
    plants = randomized_plants(base, n_eval_plants, seed=10_000 + cfg.seed)
    solver = cfg.solver
    entries: dict[str, GainSet] = {
        name: runs[c].best if tuned else hand_tuned(c) for name, (c, tuned) in ENTRIES.items()}
    columns: dict[str, dict[str, list[float]]] = {}
    costs: dict[str, list[float]] = {}
    for name, gains in entries.items():
        per = [paper_quantities(ro) | {"J": ro.cost.total}
               for ro in (simulate(gains, scenario=cfg.scenarios[0], plant=p,
                                   seed=cfg.seed + i, solver=solver)
                          for i, p in enumerate(plants))]
        columns[name] = {k: [q[k] for q in per] for k in QUANTITIES}
        costs[name] = [q["J"] for q in per]
    paper = {name: PAPER_REPORTED[key] for name, (_, key) in PAPER_COLUMNS.items()}
    table = markdown_table(columns, paper,
                           {name: head for name, (head, _) in PAPER_COLUMNS.items()})
    jrow = " | ".join(f"{np.mean(v):.3f} ± {np.std(v):.3f}" for v in costs.values())
    tuned_on = cases_label(configs["pid"])
    lines = [
        f"# {title}",
        "",
        *([f"Made by `{command}`.", ""] if command else []),
        f"Both controllers tuned by `{cfg.optimizer}` with budget {cfg.budget}, seed "
        f"{cfg.seed}, on {', '.join(cfg.scenarios)} / `{cfg.plant}` "
        f"({'nominal plant' if cfg.n_plants == 0 else f'{cfg.n_plants} randomised plants'}"
        f"); evaluated on {n_eval_plants} randomised plants (seed {10_000 + cfg.seed}, not "
        f"used in tuning) on {cfg.scenarios[0]}, mean ± std. "
        f"Solver: {'fast (1 ms steps, never split)' if cfg.fast else 'default'}.",
        "",
        "Tuned gains (study J: the tuning objective, the mean over "
        f"{tuned_on}; search time from the trials' timestamps, compilation excluded): "
        + "; ".join(f"{c}: {_gains_text(r.best)} (study J = {r.best_cost:.3f} after "
                    f"{r.n_evaluations} evaluations, {search_time_s(r.history):.0f} s)"
                    for c, r in runs.items()),
        "",
        table,
        "",
        f"| cost J on the {n_eval_plants} evaluation plants | " + " | ".join(entries) + " |",
        "|---|" + "---|" * len(entries),
        f"| J | {jrow} |",
        "",
        "The paper's columns give what its text states (Sec. 5.2-5.3) for its own "
        "hand-adjusted controllers on its rig; '~' marks values read off the text, beta "
        "for PID derived from 'about half'.",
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


def _gains_text(gains: GainSet) -> str:
    """``Kp = 101.5 1/m, ...``: the gains to four significant digits, with their units."""
    units = {spec.name: spec.unit for spec in gains.gain_layout.specs}
    return ", ".join(f"{k} = {v:.4g} {units[k]}" for k, v in gains.as_dict().items())


def check_compare(cfg: TuneConfig, n_eval_plants: int, results_dir: Path,
                  force: bool = False) -> dict[str, TuneConfig]:
    """Everything :func:`compare` needs, checked before the first of its two studies runs.

    Returns
    -------
    dict
        The two studies' configurations (:func:`study_configs`).

    Raises
    ------
    ConfigError
        ``n_eval_plants`` not a whole number in [1, 1000] (the ``n_plants`` limit of
        :data:`~tuning.config.MAXIMA`);
        a gains file as ``--warm-start`` (compare tunes both controllers, a file holds
        one's gains); an ``--out`` or ``--results`` that cannot be a folder, an ``--out``
        of another command's outputs or of unrelated files; a study
        folder ``<out>/pid`` or ``<out>/cooperative`` of other settings (unless
        ``force``).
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
    check_folder_owner(cfg.out, "compare")
    configs = study_configs(cfg)
    for sub in configs.values():
        check_inputs(sub)
    for sub in configs.values():
        check_run_folder(sub, force, hint=f"pneuma-tune compare with the settings of "
                                          f"{Path(sub.out) / 'config.toml'}")
    return configs
