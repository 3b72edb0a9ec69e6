"""``pneuma-tune``: gain search, the paper comparison, the benchmark, and reading runs.

    pneuma-tune run --controller cooperative --optimizer cmaes --budget 300 --out runs/coop
    pneuma-tune run --config runs/coop/config.toml --budget 600   # resume and extend
    pneuma-tune show runs/coop                         # best gains, cost parts, state
    pneuma-tune export runs/coop --format toml --out runs/coop-gains.toml
    pneuma-tune list scenarios                         # also plants, optimizers, suites
    pneuma-tune suite new --scenarios a.csv b.csv --plant runs/fit/fitted_plant.toml \\
        --out my-suite.toml                            # then: run --suite my-suite.toml
    pneuma-tune compare --budget 300 --eval-plants 5 --out runs/demo   # make demo
    pneuma-tune compare --budget 1500 --n-plants 3 --eval-plants 10 \\
        --out runs/compare-full --results results      # results/compare.md
    pneuma-tune bench --suite quick --out runs/bench-quick
    pneuma-tune fit --log rig.csv --validate rig_check.csv --out runs/fit   # docs/fitting.md

An --out folder of the same settings is resumed; one of other settings is refused unless
--force (which moves its files into <out>/previous-<n>/). Ctrl-C during a run writes the
outputs of the finished evaluations and exits with status 130 (SIGTERM: the same, status
143); the same command resumes. A killed command (even SIGKILL) leaves no lock behind.
User errors (unknown flags or keys, bad values, missing files) print one line and exit
with status 2. A Dask cluster that stays away for --dask-timeout s prints one line and
exits with status 1; the same command resumes the study.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from pneuma_gym.errors import LogError, ParameterError, ScenarioError, did_you_mean
from tuning.config import (
    ClusterError,
    ConfigError,
    add_arguments,
    check_dask_address,
    resolve_config,
)

if TYPE_CHECKING:
    from tuning.run import RunResult

#: compare's flags that differ from run's
_COMPARE_DEFAULTS = {"out": "runs/compare"}
_COMPARE_HELPS = {
    "out": "folder of the two studies (<out>/pid, <out>/cooperative) and of compare.md "
           "and compare.csv (unless --results)",
    "warm_start": "initial gains of both studies: 'hand-tuned' or 'none'",
}
#: TOML keys a compare --config may not set: compare sets them itself
_COMPARE_REFUSED = {
    "controller": "compare tunes both controllers; drop the key",
    "study_name": "compare names its two studies from the settings; drop the key",
}
_FORCE_HELP = ("if --out holds a run of other settings, move its files (config, study "
               "journal, outputs, figures) into <out>/previous-<n>/ and start a new study "
               "there; nothing is deleted (default: refuse such a folder; a run of the same "
               "settings is resumed either way)")


def _notify(message: str) -> None:
    print(f"pneuma-tune: {message}", file=sys.stderr, flush=True)


def _summary(res: RunResult) -> str:
    """The printed summary of a run: the hand-tuned and best gains on the nominal plant
    and first scenario (what :func:`tuning.run.tune` already simulated), and the study's
    own best cost, labelled with what each figure is."""
    from tuning.config import cases_label
    from tuning.run import reference_label

    cfg = res.config
    lines = [f"on the {reference_label(cfg)} (one rollout each):",
             f"{'gains':12} {'J':>8} {'tracking_mm':>12} {'sync_mm':>9} {'chatter':>8}"]
    for name, ro in (("hand-tuned", res.hand_tuned_rollout), ("best", res.best_rollout)):
        c = ro.cost
        lines.append(f"{name:12} {c.total:8.4f} {c.tracking_mm:12.4f} {c.sync_mm:9.4f} "
                     f"{c.chatter:8.4f}")
    hand = ("" if res.hand_tuned_cost is None
            else f"; the hand-tuned gains on it: {res.hand_tuned_cost:.4f}")
    lines.append(f"study best J (the tuning objective, over {cases_label(cfg)}): "
                 f"{res.best_cost:.4f}{hand}")
    units = {s.name: s.unit for s in res.best.gain_layout.specs}
    lines.append("best gains: " + ", ".join(f"{k} = {v:.6g} {units[k]}"
                                            for k, v in res.best.as_dict().items()))
    compiled = (f" (+ {res.compile_s:.0f} s compiling the simulator, once)"
                if res.compile_s >= 1.0 else "")
    lines.append(f"{res.n_evaluations} evaluations in the study; this session "
                 f"{res.wall_s:.1f} s of search{compiled}; outputs in {res.run_dir}")
    return "\n".join(lines)


def _bench(args: argparse.Namespace, command: str) -> str:
    """Run ``pneuma-tune bench``; returns what it prints."""
    from pneuma_gym.toml_files import check_output_dir
    from tuning.bench import check_bench, run_bench, total_evaluations
    from tuning.bench_plan import get_plan

    plan = get_plan(args.suite)
    if args.dask_scheduler:
        check_dask_address(args.dask_scheduler)
    from tuning.objective import DASK_TIMEOUT_S

    timeout = DASK_TIMEOUT_S if args.dask_timeout is None else args.dask_timeout
    check_output_dir(args.out, "--out", ConfigError)  # before any study runs
    if args.results is not None:
        check_output_dir(args.results, "--results", ConfigError)
    replaced = check_bench(plan, args.out, args.dask_scheduler, force=args.force,
                           dask_timeout=timeout)
    if replaced:
        _notify(f"--force: {len(replaced)} study folders of other settings will be moved "
                "into their previous-<n>/ as their studies start again")
    from tuning.bench_report import write_report

    bar = None
    if args.progress:
        from tqdm import tqdm

        bar = tqdm(total=total_evaluations(plan), unit="eval", dynamic_ncols=True,
                   desc=f"bench {plan.name} (finished studies are reused)")
    try:
        res = run_bench(plan, args.out, args.dask_scheduler,
                        progress=bar.update if bar is not None else None, force=args.force,
                        dask_timeout=timeout, notify=_notify)
    finally:
        if bar is not None:
            bar.close()
    path = write_report(res, args.results or args.out, command)
    return (f"benchmark {plan.name}: {len(res.runs)} studies, {res.wall_s:.0f} s; tables in "
            f"{path}, figures in {path.parent / 'benchmark'}, studies in {args.out}")


def _fit(args: argparse.Namespace, command: str) -> str:
    """Run ``pneuma-tune fit``; returns what it prints."""
    from tuning.fit import run_fit
    from tuning.fit_config import FitConfig
    from tuning.fit_report import lowering, profile_mark, warnings

    cfg = resolve_config(args, cls=FitConfig)
    res = run_fit(cfg, command=command)
    conf = res.confidence
    lines = [f"{'parameter':30} {'start':>11} {'fitted':>11}  95 % interval"]
    start = res.space.base_values()
    for i, name in enumerate(conf.names):
        mark = ("" if conf.identifiable[i] else
                "  (identifiable if the model is right)" if conf.conditional[i] else
                "  (not identifiable; in a valley: "
                + (profile_mark(conf, i)[2:-1] or "profile").replace(
                    "profile", "profile interval", 1) + ")"
                if conf.valley is not None and conf.valley[i] else "  (not identifiable)")
        lines.append(f"{name:30} {start[i]:11.5g} {conf.values[i]:11.5g}  "
                     f"[{conf.low[i]:.5g}, {conf.high[i]:.5g}]{mark}")
    sigma = res.position_sigma * 1e6
    for kind, group in (("fitted on", res.fits), ("validated on", res.validations)):
        for f in group:
            rms = f.rms_fitted.get("x_um", float("nan"))
            lines.append(f"{kind} {f.name}: RMS position residual {rms:.2f} um "
                         f"({rms / sigma:.2f} x the {sigma:.3g} um noise level; start plant "
                         f"{f.rms_start.get('x_um', float('nan')):.2f} um)")
    if lowering(res):
        lines.append("not fitted, lowering the cost most when moved alone: " + ", ".join(
            f"{g.name} {g.start:.4g} -> {g.value:.4g} (cost {g.cost:.4g})"
            for g in lowering(res)[:3]))
    lines.append(f"cost {res.start_cost:.4g} -> {res.cost:.4g} in {res.n_evaluations} "
                 f"replays, {res.wall_s:.1f} s; outputs in {res.run_dir} (fitted_plant.toml, "
                 "fit_report.md)")
    lines += [f"warning: {w}" for w in warnings(res)]
    return "\n".join(lines)


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    parser = argparse.ArgumentParser(prog="pneuma-tune", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="tune one controller (a persistent, resumable study)")
    add_arguments(p_run)
    p_run.add_argument("--force", action="store_true", help=_FORCE_HELP)
    p_cmp = sub.add_parser("compare", help="tune PID and cooperative alike and compare them "
                                           "with the paper")
    add_arguments(p_cmp, exclude=tuple(_COMPARE_REFUSED), defaults=_COMPARE_DEFAULTS,
                  helps=_COMPARE_HELPS)
    p_cmp.add_argument("--eval-plants", type=int, default=5,
                       help="randomised plants for the comparison (default 5)")
    p_cmp.add_argument("--results", type=Path, default=None,
                       help="write compare.md/.csv here instead of --out (e.g. results)")
    p_cmp.add_argument("--force", action="store_true",
                       help=_FORCE_HELP.replace("--out holds", "<out>/pid or "
                                                "<out>/cooperative holds"))
    p_bench = sub.add_parser("bench", help="every tuner and both controllers on the frozen "
                                           "benchmark protocol (tables and figures)")
    p_bench.add_argument("--suite", default="quick", metavar="{quick,full,FILE.toml}",
                         help="benchmark plan: quick (~20 s, run by the tests), full "
                              "(results/benchmark.md, about an hour on 2 cores), or a suite "
                              "file of your own trajectories and plant (pneuma-tune suite "
                              "new): every tuner against the hand-tuned gains on its cases, "
                              "5 seeds, budgets 100 and 300 (default: quick)")
    p_bench.add_argument("--out", type=Path, default=Path("runs/bench"),
                         help="folder of the studies; a killed benchmark resumes from it "
                              "(default: runs/bench)")
    p_bench.add_argument("--results", type=Path, default=None,
                         help="write benchmark.md/.csv and figures here (default: --out)")
    p_bench.add_argument("--dask-scheduler", default="",
                         help="evaluate every study's batches on this Dask scheduler "
                              "(host:port); results identical to a local run")
    p_bench.add_argument("--dask-timeout", type=float, default=None,
                         help="s a batch waits in total for the Dask scheduler and a worker "
                              "to (re)appear before the benchmark stops (resumable) "
                              "(default: 300.0)")
    p_bench.add_argument("--force", action="store_true",
                         help=_FORCE_HELP.replace("--out holds", "a study folder of the "
                                                  "plan under --out holds").replace(
                             "<out>/previous-<n>/", "<study folder>/previous-<n>/"))
    p_bench.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                         help="show a progress bar (default: on)")
    p_show = sub.add_parser("show", help="a run's best gains (with units), cost and its "
                                         "parts, trials, state and settings")
    p_show.add_argument("run", type=Path, help="run folder (the --out of pneuma-tune run)")
    p_exp = sub.add_parser("export", help="write a run's best gains as JSON or TOML")
    p_exp.add_argument("run", type=Path, help="run folder (the --out of pneuma-tune run)")
    p_exp.add_argument("--format", default=None, metavar="{json,toml}",
                       help="json: the best_gains.json format (GainSet.load, "
                            "pneuma_gym.simulate); toml: the same keys (default: the "
                            "suffix of --out, else json)")
    p_exp.add_argument("--out", type=Path, default=None,
                       help="file to write (default: print to stdout); an existing file "
                            "is refused unless --force")
    p_exp.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p_list = sub.add_parser("list", help="the names --scenarios, --plant, --optimizer and "
                                         "--suite take, one line each")
    p_list.add_argument("what", metavar="{scenarios,plants,optimizers,suites}",
                        help="what to list")
    p_list.add_argument("files", nargs="*", metavar="SUITE_FILE",
                        help="with 'suites': suite files to show beside the registered "
                             "suites (cases, split, fingerprint)")
    p_suite = sub.add_parser("suite", help="suite files of your own trajectories and "
                                           "plants (docs/benchmark-protocol.md)")
    suite_sub = p_suite.add_subparsers(dest="suite_command", required=True)
    p_new = suite_sub.add_parser(
        "new", help="write a suite file with one case per scenario file",
        description="Write a suite file: one case per scenario file (its id the file's "
                    "stem), the plant given, split test by default, paths relative to "
                    "the suite file. Every file is read and checked before anything is "
                    "written. Formats: docs/trajectories.md.")
    p_new.add_argument("--scenarios", nargs="+", required=True, metavar="FILE",
                       help="CSV or TOML scenario files (docs/trajectories.md)")
    p_new.add_argument("--plant", default="paper-rig",
                       help="a preset or a plant TOML file, e.g. runs/fit/fitted_plant.toml "
                            "(default: paper-rig)")
    p_new.add_argument("--out", type=Path, required=True,
                       help="the suite file to write (.toml)")
    p_new.add_argument("--split", default="test", metavar="{train,val,test}",
                       help="the suite's split; its seeds come from the split's ranges "
                            "(default: test)")
    p_new.add_argument("--randomize", action="store_true",
                       help="give each case a plant seed: a v0 randomised draw around "
                            "--plant (default: the plant as it is)")
    p_new.add_argument("--description", default="", help="one line on the suite")
    p_new.add_argument("--force", action="store_true", help="replace an existing --out")
    from tuning.fit_config import FitConfig

    p_fit = sub.add_parser("fit", help="fit plant parameters to measured logs "
                                       "(docs/fitting.md): fitted_plant.toml and a report",
                           description="Identify plant parameters from measured logs: a "
                                       "global search over the named parameters, a "
                                       "least-squares polish, 95 % intervals, correlations "
                                       "and residuals (docs/fitting.md). Writes "
                                       "fitted_plant.toml, fit_report.md, fit_summary.json "
                                       "and figures/ into --out; the same command resumes.")
    add_arguments(p_fit, cls=FitConfig)
    return parser, {"run": p_run, "compare": p_cmp, "bench": p_bench, "show": p_show,
                    "export": p_exp, "list": p_list, "fit": p_fit, "suite": p_new}


def _export(args: argparse.Namespace) -> str | None:
    """``pneuma-tune export``: the text to print, or None after writing ``--out``."""
    from tuning.show import export_text, load_run, write_export

    fmt = args.format
    if fmt is None:
        suffix = args.out.suffix.lstrip(".").lower() if args.out is not None else ""
        fmt = suffix if suffix in ("json", "toml") else "json"
    from tuning.show import FORMATS

    if fmt not in FORMATS:  # before reading the run
        from pneuma_gym.errors import unknown_choice

        raise ConfigError(unknown_choice("--format", fmt, FORMATS))
    text = export_text(load_run(args.run), fmt)
    if args.out is None:
        return text.rstrip("\n")
    path = write_export(text, args.out, args.force)
    print(f"wrote the best gains of {args.run} to {path} ({fmt})", file=sys.stderr)
    return None


def _interrupted_message(args: argparse.Namespace, exc: KeyboardInterrupt) -> str:
    """The line a command prints when Ctrl-C or SIGTERM stopped it: what it kept, and
    how to go on."""
    from tuning.interrupts import terminated
    from tuning.run import RunInterrupted

    command = args.command
    what = "terminated (SIGTERM)" if terminated() else "interrupted"
    head = f"pneuma-tune {command}: {what}"
    study = ""
    if isinstance(exc, RunInterrupted):
        study = f" after {exc.n_evaluations} of {exc.budget} evaluations of {exc.run_dir}"
        if exc.written:
            study += f" (wrote {', '.join(exc.written)} from them)"
    if command == "run":
        if isinstance(exc, RunInterrupted) and exc.written:
            return (f"{head} after {exc.n_evaluations} of {exc.budget} evaluations; wrote "
                    f"{', '.join(exc.written)} from them in {exc.run_dir}; run the same "
                    "command again to resume")
        return (f"{head}; finished evaluations are kept in the study (run the same command "
                "again to resume)")
    if command == "compare":
        out = (exc.run_dir.parent if isinstance(exc, RunInterrupted)
               else Path(args.out or _COMPARE_DEFAULTS["out"]))
        return (f"{head}{study}; the finished evaluations of both studies are kept in "
                f"{out / 'pid'} and {out / 'cooperative'}; run the same command again to "
                "resume (compare.md is written once both are done)")
    if command == "bench":
        return (f"{head}{study}; finished studies and evaluations are kept in {args.out}; "
                "run the same command again to resume (the tables are written at the end)")
    if command == "fit":
        out = getattr(args, "out", None) or "the --out folder"
        return (f"{head}; the finished replays are kept in the study of {out}; run the same "
                "command again to resume (fitted_plant.toml and the report are written at "
                "the end)")
    if command == "export":
        return f"{head}; nothing was written"
    return f"{head}; nothing was changed"


def main(argv: list[str] | None = None) -> int:
    """The ``pneuma-tune`` command: ``run``, ``compare``, ``bench``, ``show``, ``export``,
    ``list``, ``fit``, ``suite new``.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        Exit status: 0 on success, 2 for a configuration, parameter or scenario error (the
        message, with the valid choices, goes to stderr), 1 when the Dask cluster stayed
        away for ``--dask-timeout`` s (one line on stderr; the study is resumable), 130
        after Ctrl-C and 143 after SIGTERM (handled alike: the outputs of the finished
        evaluations are written, the same command resumes; one line on stderr says what
        the command kept, :func:`_interrupted_message`).
    """
    parser, subs = _parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        flags = [o for a in subs[args.command]._actions for o in a.option_strings]
        bad = next((e for e in extra if e.startswith("-")), extra[0])
        print(f"pneuma-tune {args.command}: error: unknown argument {bad!r}"
              f"{did_you_mean(bad.split('=')[0], flags)}; see pneuma-tune {args.command} "
              "--help", file=sys.stderr)
        return 2
    shown = argv if argv is not None else sys.argv[1:]
    from tuning.interrupts import sigterm_as_interrupt

    try:
        with sigterm_as_interrupt():  # SIGTERM is handled as Ctrl-C (tuning.interrupts)
            return _command(args, shown)
    except BrokenPipeError:  # `pneuma-tune show RUN | head`: the reader has what it wanted
        _quiet_stdout()
        return 0


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that Python's flush at exit after a closed pipe
    prints no second BrokenPipeError (the recipe of the ``signal`` module's docs)."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _command(args: argparse.Namespace, shown: list[str]) -> int:
    """Run the parsed command; its exit status (see :func:`main`)."""
    try:
        if args.command == "bench":
            print(_bench(args, "pneuma-tune " + " ".join(shown)))
        elif args.command == "fit":
            print(_fit(args, "pneuma-tune " + " ".join(shown)))
        elif args.command == "show":
            from tuning.show import load_run, show_text

            print(show_text(load_run(args.run)))
        elif args.command == "export":
            text = _export(args)
            if text is not None:
                print(text)
        elif args.command == "list":
            from tuning.show import list_text

            print(list_text(args.what, args.files))
        elif args.command == "suite":
            from tuning.suites import new_suite

            path, suite = new_suite(args.scenarios, args.plant, args.out, split=args.split,
                                    randomize=args.randomize, description=args.description,
                                    force=args.force)
            print(f"wrote {path}: {len(suite)} {suite.split} cases "
                  f"({', '.join(suite.case_ids)}); use it as --suite {path}")
        elif args.command == "run":
            from tuning.run import tune

            res = tune(resolve_config(args), force=args.force, notify=_notify)
            print(_summary(res))
        else:
            from tuning.compare import compare

            cfg = resolve_config(args, _COMPARE_DEFAULTS, _COMPARE_REFUSED)
            results = args.results or Path(cfg.out)
            report = compare(cfg, args.eval_plants, results,
                             command="pneuma-tune " + " ".join(shown), force=args.force,
                             notify=_notify)
            print(report)
            kept = "config, best gains, history" + (", figures" if cfg.figures else "")
            print(f"\nwrote {results / 'compare.md'} and {results / 'compare.csv'}; the two "
                  f"studies ({kept}) are in "
                  f"{Path(cfg.out) / 'pid'} and {Path(cfg.out) / 'cooperative'}")
    except (ConfigError, ParameterError, ScenarioError, LogError, FileNotFoundError) as exc:
        print(f"pneuma-tune: error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"pneuma-tune: error: {exc}; the finished evaluations are kept in the study "
              "(and in history.csv): run the same command again to resume", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        from tuning.interrupts import exit_status

        print(_interrupted_message(args, exc), file=sys.stderr)
        return exit_status()
    return 0


if __name__ == "__main__":
    sys.exit(main())
