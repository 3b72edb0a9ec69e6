"""Hindsight oracles: how much J can any gain scheduler win over the best fixed gains?

The agents' target asks an RL gain scheduler (``PneumaGym/GainScheduling-v0``, cooperative
controller, shared layout, gains ``base * max_scale ** action`` every 50 ms) to beat the
CMA-ES-tuned fixed gains on ``test-v0`` by at least 10 % in J. Before training agents, this
module measures how much there is to win at all, with *hindsight*: every oracle below
knows the test case (its demand, plant and sensor noise) in advance and is optimised on
that one case. Per test case it reports the tuning cost J (:mod:`pneuma_gym.cost`; per-time
means, so lower is better and cases of any length compare) of

* **fixed** -- the fixed gains tuned by CMA-ES on ``train-v0`` (of the five seeds under
  ``--fixed-dir``, the one with the lowest ``val-v0`` J), played on the case: the number
  to beat.
* **oracle fixed** -- CMA-ES over the 4 normalised gains on that single case, warm
  started at the fixed gains: the best a per-episode contextual tuner (GainTuning-v0)
  could reach on it.
* **oracle schedule K** -- CMA-ES over a piecewise-constant schedule of the 4 gains with K
  equal segments over the episode (4 K parameters), each the env's action (log
  multipliers, ``gains = base * max_scale ** a``, a in [-1, 1], gains then clipped to the
  layout's bounds, exactly as the env bounds them; base = the fixed gains), played
  through the native vector env ``GainScheduling-v0`` (one CMA-ES generation = one
  vectorised episode, every row reset to the case with ``options={"suite_case": i}``).
  K = 1 is the best constant gains *within the env's bounds* (the oracle fixed gains may
  lie outside them). Warm start at the fixed gains (all zeros); the first batch also holds
  the oracle-fixed gains as the nearest constant schedule within the bounds and every
  coarser schedule's solution, and CMA-ES starts its mean at the best of them, so a finer
  schedule is never credited with less than a coarser one or than constant gains found.
* **oracle residual** (optional, a short case) -- CMA-ES over piecewise-linear residual
  valve commands added to the tuned controller's commands (``ValveControl-v0``,
  ``mode="residual"``, residual scale 2 so that any valve command in [-1, 1] is
  reachable): with hindsight, what the valves could do beyond any gains, i.e. whether the
  valve's flow limit or the controller structure bounds J.
* **flow-limit floor** -- tracking + sync of a rate-limited follower: each leg (and each
  pair difference) moving toward its demand at the largest speed the case's plant reaches
  with the valve fully open (measured open loop over the whole stroke), ignoring
  acceleration, reacting to the demand of the current control tick (so it lags smooth
  demands by one 1 ms tick). No error-driven controller on this plant -- whatever its gains
  or their schedule -- can track the demand's steps faster, so it is an optimistic floor of
  the irreducible tracking lag. (A controller with a preview of the demand could start
  moving before a step and so halve that step's lag; the residual oracle, which knows the
  case, could in principle go below the floor.)

All figures are *achievable with hindsight*: each is the cost of an actual rollout of that
schedule / those gains / those residuals on the case, found by a local search. They bound
from above what a causal scheduler of the same structure can win: a case is deterministic,
so whatever a policy observes, its gains over the episode are one open-loop schedule, and
the best schedule chosen knowing the case is at least as good -- up to the search's
optimality (a better optimiser could find more, never less) and to the schedule's
resolution (K segments; the env decides every 50 ms, i.e. 200 segments on a 10 s case, so
the bound for it is the limit of growing K, which the step from K = 8 to K = 20 shows).
J's parts (tracking, sync, chatter, end-stop) are reported beside J.

**Smoothed J.** J of this plant is not continuous in the gains: a relative change of 1e-8
of one gain can move J of a step case by a few percent (a piston sticks or slips one tick
earlier and the rest of the run differs). A search on one case therefore also finds lucky
points that no policy could aim at. Each result is also re-evaluated as the mean J of
``smooth_n`` copies moved by ``smooth_eps`` (:func:`perturbed`): the J of the structure
without the luck, which is what "removed (smoothed)" compares.

Everything is deterministic given ``--seed`` (CMA-ES seeds, fixed episodes; the kernels'
results do not depend on the thread count).

    python -m agents.oracle --cases heave-steps,roll --out runs/oracle --results results \\
        --fixed-dir /work/main/runs/bench/runs/cooperative-shared

Each (suite, case, method) result is cached as JSON under ``--out``; a rerun with the same
settings reuses it, so the work can be split over several invocations.
"""


from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.oracle_floor import flow_limit_floor, full_opening_speeds, rate_limited_iae
from agents.oracle_report import (
    GAIN_METHODS,
    LABELS,
    best_oracle,
    method_label,
    oracle_methods,
    plot_convergence,
    plot_costs,
    plot_schedule,
    reading_lines,
    removed,
    write_csv,
    write_report,
)
from agents.oracle_schedules import (
    SCHEDULE_ENV,
    VALVE_ENV,
    ResidualObjective,
    ScheduleObjective,
    constant_action_for,
    make_residual_env,
    make_schedule_env,
    n_decisions,
    oracle_residual,
    oracle_schedule,
    piecewise_constant,
    piecewise_linear,
    play,
    schedule_gains,
)
from agents.oracle_search import (
    CONTROLLER,
    LAYOUT,
    PARTS,
    Costs,
    FixedChoice,
    FixedObjective,
    SearchResult,
    case_index,
    choose_fixed,
    cma_search,
    fixed_gain_costs,
    load_fixed_candidates,
    oracle_fixed,
    perturbed,
    single_case_suite,
)
from agents.oracle_study import Settings, Study
from pneuma_gym.protocol import evaluate_suite, get_suite

# --- command line --------------------------------------------------------------------------
DEFAULT_CASES = ("heave-steps", "paper-single-0.5", "roll", "pitch-square", "roll-pitch",
                 "random-smooth-a")


#: the largest --seed: CMA-ES seeds itself with seed + 1, below 2**32 (numpy's legacy seeding)
MAX_SEED = 2**32 - 2


class OracleArgsError(ValueError):
    """A bad command-line value of ``python -m agents.oracle`` (exit status 2)."""


def _ints(text: str, flag: str = "--segments", lo: int = 1) -> tuple[int, ...]:
    """The comma-separated whole numbers ``text`` of ``flag``, each >= ``lo``."""
    values = []
    for item in text.split(","):
        if not item.strip():
            continue
        try:
            value = int(item)
        except ValueError:
            raise OracleArgsError(f"{flag} {text!r}: {item.strip()!r} is not a whole "
                                  "number") from None
        if value < lo:
            raise OracleArgsError(f"{flag} {text!r}: {value} must be >= {lo}")
        values.append(value)
    if not values:
        raise OracleArgsError(f"{flag} {text!r} holds no number")
    return tuple(values)


def check_args(args: argparse.Namespace) -> tuple[Settings, list[str], list[str]]:
    """Every argument of ``main``, checked before anything is evaluated or written.

    Returns
    -------
    settings : Settings
    cases : list of str
        The case ids of ``--cases`` in ``--suite``.
    residual_cases : list of str
        The case ids of ``--residual-cases`` in ``--quick-suite`` (empty for 'none').

    Raises
    ------
    OracleArgsError
        A value that is not a whole number, a count < 1 (a population < 2), lists of
        different lengths, repeated segments, a seed outside [0, MAX_SEED], an unknown
        suite or case, a --schedule-case that is not one of --cases, a --fixed-dir
        without valid cooperative/shared gains, an --out or --results that cannot be a
        folder.
    """
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.toml_files import check_output_dir

    segments = _ints(args.segments)
    budgets = _ints(args.schedule_budget, "--schedule-budget")
    pops = _ints(args.schedule_popsize, "--schedule-popsize", lo=2)
    if not (len(segments) == len(budgets) == len(pops)):
        raise OracleArgsError("--segments, --schedule-budget and --schedule-popsize need "
                              "one value each per schedule")
    if len(set(segments)) != len(segments):
        raise OracleArgsError(f"--segments {args.segments!r} repeats a value")
    for flag, value in (("--fixed-budget", args.fixed_budget),
                        ("--residual-budget", args.residual_budget)):
        if value < 1:
            raise OracleArgsError(f"{flag} = {value} must be >= 1")
    if not 0 <= args.seed <= MAX_SEED:
        raise OracleArgsError(f"--seed = {args.seed} must be in [0, {MAX_SEED}]")
    try:
        for flag in ("--suite", "--quick-suite", "--val-suite"):
            get_suite(getattr(args, flag[2:].replace("-", "_")))
        suite = get_suite(args.suite)
        cases = [suite.case_ids[case_index(suite, c.strip())]
                 for c in args.cases.split(",") if c.strip()]
        if not cases:
            raise OracleArgsError(f"--cases {args.cases!r} names no case")
        quick = get_suite(args.quick_suite)
        residual = [] if args.residual_cases.strip().lower() == "none" else [
            quick.case_ids[case_index(quick, c.strip())]
            for c in args.residual_cases.split(",") if c.strip()]
        if args.schedule_case is not None and args.schedule_case not in cases:
            raise OracleArgsError(f"--schedule-case {args.schedule_case!r} is not one of "
                                  f"--cases: {', '.join(cases)}")
        load_fixed_candidates(args.fixed_dir)
        check_output_dir(args.out, "--out", OracleArgsError)
        check_output_dir(args.results, "--results", OracleArgsError)
    except (ParameterError, FileNotFoundError) as exc:
        raise OracleArgsError(str(exc)) from None
    except ValueError as exc:  # case_index, load_fixed_candidates
        raise OracleArgsError(str(exc)) from None
    settings = Settings(seed=args.seed, fixed_budget=args.fixed_budget,
                        segments=tuple(sorted(segments)),
                        schedule_budget=dict(zip(segments, budgets, strict=True)),
                        schedule_popsize=dict(zip(segments, pops, strict=True)),
                        residual_budget=args.residual_budget)
    return settings, cases, residual


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m agents.oracle``."""
    p = argparse.ArgumentParser(prog="python -m agents.oracle", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", default="test-v0")
    p.add_argument("--cases", default=",".join(DEFAULT_CASES),
                   help="comma-separated case ids (or indices) that get every oracle")
    p.add_argument("--whole-suite", action=argparse.BooleanOptionalAction, default=True,
                   help="fixed and oracle fixed gains on every case of --suite too")
    p.add_argument("--quick-suite", default="test-v0-quick")
    p.add_argument("--residual-cases", default="paper-single-0.5",
                   help="cases of --quick-suite for the residual oracle ('none' to skip)")
    p.add_argument("--fixed-dir", type=Path, default=Path("runs/bench/runs/cooperative-shared"),
                   help="folder of the cmaes-s*/best_gains.json of the train-tuned gains")
    p.add_argument("--val-suite", default="val-v0")
    p.add_argument("--segments", default="1,8,20")
    p.add_argument("--schedule-budget", default="360,3000,4000",
                   help="rollouts per schedule search, one per --segments entry")
    p.add_argument("--schedule-popsize", default="12,32,32")
    p.add_argument("--fixed-budget", type=int, default=480)
    p.add_argument("--residual-budget", type=int, default=6000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--schedule-case", default=None,
                   help="case whose schedule is drawn (default: the most improved)")
    p.add_argument("--out", type=Path, default=Path("runs/oracle"))
    p.add_argument("--results", type=Path, default=Path("results"))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the oracles the arguments ask for (reusing cached results) and write the report.

    Returns the exit status: 0, or 2 for a bad argument (one line on stderr, nothing
    evaluated or written; :func:`check_args`)."""
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()

    def log(line: str) -> None:
        print(f"{time.perf_counter() - t0:7.0f} s  {line}", flush=True)

    try:
        settings, cases, residual_cases = check_args(args)
    except OracleArgsError as exc:
        print(f"python -m agents.oracle: error: {exc}", file=sys.stderr)
        return 2
    candidates = load_fixed_candidates(args.fixed_dir)
    choice = choose_fixed(candidates, args.val_suite)
    from pneuma_gym.stats import iqm

    baseline_iqm = iqm(evaluate_suite(CONTROLLER, np.array([g for _, g in candidates]),
                                      args.suite, layout=LAYOUT).per_case)
    log(f"fixed gains: {choice.name} (val J " + ", ".join(
        f"{n} {v:.4f}" for n, v in choice.val_costs.items()) + ")")
    gain_methods = ["fixed", "oracle-fixed", *[f"schedule-K{k}" for k in settings.segments]]

    def run_all(study: Study, cases: Sequence[str], methods: Sequence[str]
                ) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for c in cases:
            i = case_index(study.suite, c)
            cid = get_suite(study.suite).case_ids[i]
            out[cid] = {m: study.run(i, m) for m in methods}
        return out

    study = Study(args.suite, choice.gains, args.out, settings, log)
    main_res = run_all(study, cases, [*gain_methods, "floor"])
    whole = (run_all(study, list(get_suite(args.suite).case_ids),
                     ["fixed", "oracle-fixed", "floor"])
             if args.whole_suite else {})
    study.close()
    quick: dict[str, dict[str, Any]] = {}
    if residual_cases:
        qstudy = Study(args.quick_suite, choice.gains, args.out, settings, log)
        quick = run_all(qstudy, residual_cases, [*gain_methods, "residual", "floor"])
        qstudy.close()
    command = "python -m agents.oracle " + " ".join(sys.argv[1:] if argv is None else argv)
    md = write_report(args.results, suite=args.suite, main=main_res, whole=whole,
                      quick_suite=args.quick_suite, quick=quick, choice=choice,
                      settings=settings, command=command.strip(),
                      schedule_case=args.schedule_case, baseline_iqm=baseline_iqm)
    log(f"wrote {md}")
    return 0


__all__ = [
    "CONTROLLER", "GAIN_METHODS", "LABELS", "LAYOUT", "PARTS", "SCHEDULE_ENV", "VALVE_ENV",
    "Costs", "FixedChoice", "FixedObjective", "OracleArgsError", "ResidualObjective",
    "ScheduleObjective", "SearchResult", "Settings", "Study", "best_oracle", "build_parser",
    "case_index", "check_args", "choose_fixed", "cma_search", "constant_action_for",
    "fixed_gain_costs", "flow_limit_floor", "full_opening_speeds", "load_fixed_candidates",
    "main", "make_residual_env", "make_schedule_env", "method_label", "n_decisions",
    "oracle_fixed", "oracle_methods", "oracle_residual", "oracle_schedule", "perturbed",
    "piecewise_constant", "piecewise_linear", "play", "plot_convergence", "plot_costs",
    "plot_schedule", "rate_limited_iae", "reading_lines", "removed", "schedule_gains",
    "single_case_suite", "write_csv", "write_report",
]

if __name__ == "__main__":
    raise SystemExit(main())
