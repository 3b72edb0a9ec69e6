"""Numerical robustness of the simulator over the declared parameter ranges.

Runs :func:`pneuma_gym.robustness.fuzz`: random valid plants (about 30 % of the fields of
each section anywhere in their declared ranges, ``paper-rig`` otherwise), random
controllers, gains and scenarios, each closed loop for ``--duration`` seconds, and counts
the numerical failures (a state leaving its physical bounds: a pressure outside
(0, 100 p_supply), NaN, a piston beyond its stroke).

    .venv/bin/python reliability/fuzz_plants.py --n 10000

prints the counts, the failing and the slowest cases, and with ``--json F`` writes them.
Exit status 1 if any case failed. The test suite runs a reduced count
(``tests/test_plant_fuzz.py``).
"""

from __future__ import annotations

import argparse
import json
import sys

from pneuma_gym.robustness import fuzz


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
    print(f"cases={report.n} failures={len(report.failures)} "
          f"rejected={len(report.rejected)} refused_draws={report.refused} "
          f"wall_s={report.wall_s:.1f}")
    for r in report.refusals[:3]:
        print(f"  refused: {r}")
    for c in report.rejected[:5]:
        print(f"  rejected #{c.index}: {c.rejected}")
    for c in report.failures[:20]:
        print(f"  FAIL #{c.index} {c.controller} {c.scenario}: {c.error}\n    {c.fields}")
    for c in report.slowest[:5]:
        print(f"  slow #{c.index} {c.wall_s:.2f} s {c.fields}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"n": report.n, "wall_s": report.wall_s,
                       "failures": [vars(c) for c in report.failures],
                       "rejected": [vars(c) for c in report.rejected],
                       "refused_draws": report.refused, "refusals": report.refusals,
                       "slowest": [vars(c) for c in report.slowest]}, fh, indent=1)
    return 1 if report.failures else 0


if __name__ == "__main__":
    sys.exit(main())
