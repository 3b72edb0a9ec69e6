"""Numerical robustness of the simulator over the declared parameter ranges.

Runs :func:`pneuma_gym.robustness.fuzz`: random valid plants (about 30 % of the fields of
each section anywhere in their declared ranges, ``paper-rig`` otherwise), random
controllers, gains and scenarios, each closed loop for ``--duration`` seconds, and counts
the numerical failures (a state leaving its physical bounds: a pressure outside
(0, 100 p_supply), NaN, a piston beyond its stroke), the refusals (a ParameterError for a
valid plant) and the cases whose stiffness made the solver refine its physics step, with
what that cost (the factors, and the refined cases' wall times over the median case's).

    .venv/bin/python reliability/fuzz_plants.py --n 10000

prints the counts, the failing and the slowest cases, and with ``--json F`` writes them.
Exit status 1 if any case failed or was refused. The test suite runs a reduced count
(``tests/test_plant_fuzz.py``).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from pneuma_gym.robustness import FuzzReport, fuzz


def refinement_summary(report: FuzzReport) -> dict[str, float]:
    """The cost of the finer steps: how many cases ran refined, the factors' median and
    largest, and their wall times over the median case's (median and largest)."""
    base = float(np.median(report.case_wall_s)) if report.case_wall_s else 0.0
    factors = [f for _, f, _ in report.refined]
    slow = [w / base for _, _, w in report.refined] if base > 0 else []
    return {"refined": len(factors),
            "factor_median": float(np.median(factors)) if factors else 1.0,
            "factor_max": float(max(factors, default=1)),
            "median_case_s": base,
            "slowdown_median": float(np.median(slow)) if slow else 1.0,
            "slowdown_max": float(max(slow, default=1.0))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=1000, help="cases to run (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="stream seed (default 0)")
    parser.add_argument("--start", type=int, default=0, help="first case index (default 0)")
    parser.add_argument("--duration", type=float, default=0.5,
                        help="simulated seconds per case (default 0.5)")
    parser.add_argument("--json", default="", help="write the report here")
    args = parser.parse_args(argv)
    if args.n < 1 or not args.duration > 0:
        parser.error(f"--n = {args.n} must be >= 1 and --duration = {args.duration} > 0")
    report = fuzz(args.n, args.seed, args.duration, args.start, progress=True)
    cost = refinement_summary(report)
    print(f"cases={report.n} failures={len(report.failures)} "
          f"rejected={len(report.rejected)} refused={report.refused} "
          f"wall_s={report.wall_s:.1f}")
    print(f"refined={cost['refined']} factor median={cost['factor_median']:g} "
          f"max={cost['factor_max']:g}; wall time over the median case "
          f"({cost['median_case_s'] * 1e3:.1f} ms): median {cost['slowdown_median']:.1f}x, "
          f"max {cost['slowdown_max']:.1f}x")
    for c in report.refusals[:5]:
        print(f"  REFUSED #{c.index}: {c.refused}\n    {c.fields}")
    for c in report.rejected[:5]:
        print(f"  rejected #{c.index}: {c.rejected}")
    for c in report.failures[:20]:
        print(f"  FAIL #{c.index} {c.controller} {c.scenario}: {c.error}\n    {c.fields}")
    for c in report.slowest[:5]:
        print(f"  slow #{c.index} {c.wall_s:.2f} s (step /{c.refinement}) {c.fields}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"n": report.n, "start": args.start, "seed": args.seed,
                       "wall_s": report.wall_s,
                       "failures": [vars(c) for c in report.failures],
                       "rejected": [vars(c) for c in report.rejected],
                       "refusals": [vars(c) for c in report.refusals],
                       "refined": report.refined, "case_wall_s": report.case_wall_s,
                       "refinement": cost,
                       "slowest": [vars(c) for c in report.slowest]}, fh, indent=1)
    return 1 if report.failures or report.refusals else 0


if __name__ == "__main__":
    sys.exit(main())
