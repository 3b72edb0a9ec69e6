"""``pneuma-tune``: gain search and the paper comparison.

    pneuma-tune run --controller cooperative --optimizer cmaes --budget 300 --out runs/coop
    pneuma-tune run --config runs/coop/config.toml          # resume: same study, same folder
    pneuma-tune compare --budget 200 --fast --out runs/compare
    pneuma-tune compare --budget 1500 --results results      # the committed full version
    pneuma-tune fit --log rig.csv --out runs/fit              # fit the plant to a rig's log

User errors (unknown flags or keys, bad values, missing files) print one line and exit
with status 2. A Dask cluster that stays away for ``--dask-timeout`` s prints one line and
exits with status 1; the same command resumes the study.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from pneuma_gym.errors import LogError, ParameterError, ScenarioError, did_you_mean
from tuning.config import ClusterError, ConfigError, add_arguments, resolve_config

if TYPE_CHECKING:
    from tuning.run import RunResult


def _summary(res: RunResult) -> str:
    """The printed summary of a run: the hand-tuned and best gains on the nominal plant
    and first scenario (what :func:`tuning.run.tune` already simulated), and the study's
    own best cost, labelled with what each figure is."""
    from tuning.run import cases_label, reference_label

    cfg = res.config
    lines = [f"on the {reference_label(cfg)}:",
             f"{'gains':12} {'J':>8} {'tracking_mm':>12} {'sync_mm':>9} {'chatter':>8}"]
    for name, ro in (("hand-tuned", res.hand_tuned_rollout), ("best", res.best_rollout)):
        c = ro.cost
        lines.append(f"{name:12} {c.total:8.4f} {c.tracking_mm:12.4f} {c.sync_mm:9.4f} "
                     f"{c.chatter:8.4f}")
    lines.append(f"study best J (the tuning objective, over {cases_label(cfg)}): "
                 f"{res.best_cost:.4f}")
    lines.append(f"best gains: {res.best.as_dict()}")
    lines.append(f"{res.n_evaluations} evaluations in the study; this session "
                 f"{res.wall_s:.1f} s; outputs in {res.run_dir}")
    return "\n".join(lines)


def _bench(args: argparse.Namespace, command: str) -> str:
    """Run ``pneuma-tune bench``; returns what it prints."""
    from pneuma_gym.toml_files import check_output_dir
    from tuning.bench import run_bench, total_evaluations
    from tuning.bench_plan import get_plan
    from tuning.bench_report import write_report

    plan = get_plan(args.suite)
    check_output_dir(args.out, "--out", ConfigError)  # before any study runs
    if args.results is not None:
        check_output_dir(args.results, "--results", ConfigError)
    bar = None
    if args.progress:
        from tqdm import tqdm

        bar = tqdm(total=total_evaluations(plan), unit="eval", dynamic_ncols=True,
                   desc=f"bench {plan.name} (finished studies are reused)")
    try:
        res = run_bench(plan, args.out, args.dask_scheduler,
                        progress=bar.update if bar is not None else None)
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

    cfg = resolve_config(args, FitConfig)
    res = run_fit(cfg, command=command)
    conf = res.confidence
    lines = [f"{'parameter':30} {'start':>11} {'fitted':>11}  95 % interval"]
    start = res.space.base_values()
    for i, name in enumerate(conf.names):
        mark = "" if conf.identifiable[i] else "  (not identifiable)"
        lines.append(f"{name:30} {start[i]:11.5g} {conf.values[i]:11.5g}  "
                     f"[{conf.low[i]:.5g}, {conf.high[i]:.5g}]{mark}")
    sigma = res.position_sigma * 1e6
    for kind, group in (("fitted on", res.fits), ("validated on", res.validations)):
        for f in group:
            rms = f.rms_fitted.get("x_um", float("nan"))
            lines.append(f"{kind} {f.name}: RMS position residual {rms:.2f} um "
                         f"({rms / sigma:.2f} x the {sigma:.3g} um noise level; start plant "
                         f"{f.rms_start.get('x_um', float('nan')):.2f} um)")
    lines.append(f"cost {res.start_cost:.4g} -> {res.cost:.4g} in {res.n_evaluations} "
                 f"replays, {res.wall_s:.1f} s; outputs in {res.run_dir} (fitted_plant.toml, "
                 "fit_report.md)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """The ``pneuma-tune`` command: ``run`` one study or ``compare`` both controllers.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        Exit status: 0 on success, 2 for a configuration, parameter or scenario error (the
        message, with the valid choices, goes to stderr), 1 when the Dask cluster stayed
        away for ``--dask-timeout`` s (one line on stderr; the study is resumable).
    """
    parser = argparse.ArgumentParser(prog="pneuma-tune", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="tune one controller (a persistent, resumable study)")
    add_arguments(p_run)
    p_cmp = sub.add_parser("compare", help="tune PID and cooperative alike and compare them "
                                           "with the paper")
    add_arguments(p_cmp)
    p_cmp.add_argument("--eval-plants", type=int, default=5,
                       help="randomised plants for the comparison (default 5)")
    p_cmp.add_argument("--results", type=Path, default=None,
                       help="also write compare.md/.csv here (e.g. results)")
    p_bench = sub.add_parser("bench", help="every tuner and both controllers on the frozen "
                                           "benchmark protocol (tables and figures)")
    p_bench.add_argument("--suite", default="quick", metavar="{quick,full}",
                         help="benchmark plan: quick (~1 min, run by the tests) or full "
                              "(results/benchmark.md, about an hour on 2 cores) "
                              "(default: quick)")
    p_bench.add_argument("--out", type=Path, default=Path("runs/bench"),
                         help="folder of the studies; a killed benchmark resumes from it "
                              "(default: runs/bench)")
    p_bench.add_argument("--results", type=Path, default=None,
                         help="write benchmark.md/.csv and figures here (default: --out)")
    p_bench.add_argument("--dask-scheduler", default="",
                         help="evaluate every study's batches on this Dask scheduler "
                              "(host:port); results identical to a local run")
    p_bench.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                         help="show a progress bar (default: on)")
    from tuning.fit_config import FitConfig

    p_fit = sub.add_parser("fit", help="fit plant parameters to measured logs "
                                       "(docs/fitting.md): fitted_plant.toml and a report",
                           description="Identify plant parameters from measured logs: a "
                                       "global search over the named parameters, a "
                                       "least-squares polish, 95 % intervals, correlations "
                                       "and residuals (docs/fitting.md). Writes "
                                       "fitted_plant.toml, fit_report.md, fit_summary.json "
                                       "and figures/ into --out; the same command resumes.")
    add_arguments(p_fit, FitConfig)
    args, extra = parser.parse_known_args(argv)
    if extra:
        sub_parser = {"run": p_run, "compare": p_cmp, "bench": p_bench,
                      "fit": p_fit}[args.command]
        flags = [o for a in sub_parser._actions for o in a.option_strings]
        bad = next((e for e in extra if e.startswith("-")), extra[0])
        print(f"pneuma-tune {args.command}: error: unknown argument {bad!r}"
              f"{did_you_mean(bad.split('=')[0], flags)}; see pneuma-tune {args.command} "
              "--help", file=sys.stderr)
        return 2
    try:
        if args.command == "bench":
            shown = argv if argv is not None else sys.argv[1:]
            print(_bench(args, "pneuma-tune " + " ".join(shown)))
            return 0
        if args.command == "fit":
            shown = argv if argv is not None else sys.argv[1:]
            print(_fit(args, "pneuma-tune " + " ".join(shown)))
            return 0
        cfg = resolve_config(args)
        if args.command == "run":
            from tuning.run import tune

            res = tune(cfg)
            print(_summary(res))
        else:
            from tuning.compare import compare

            shown = argv if argv is not None else sys.argv[1:]
            results = args.results or Path(cfg.out)
            report = compare(cfg, args.eval_plants, results,
                             command="pneuma-tune " + " ".join(shown))
            print(report)
            print(f"\ntables in {results / 'compare.md'} and {results / 'compare.csv'}; "
                  f"the two studies in {Path(cfg.out) / 'pid'} and "
                  f"{Path(cfg.out) / 'cooperative'}")
    except (ConfigError, ParameterError, ScenarioError, LogError, FileNotFoundError) as exc:
        print(f"pneuma-tune: error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"pneuma-tune: error: {exc}; the finished evaluations are kept in the study "
              "(and in history.csv): run the same command again to resume", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pneuma-tune: interrupted; finished evaluations are kept in the study "
              "(run the same command again to resume)", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
