"""What ``pneuma-tune --fast`` (``Solver.fast()``) saves per evaluation.

Run with ``make bench`` (or ``.venv/bin/python benchmarks/bench_fast.py``). Prints
figures, then as its last lines::

    fast_eval_ms=<ms per candidate, default solver>/<ms, fast solver>
    fast_speedup_pct=<% less time per candidate with --fast>

The workload is a tuning batch as ``pneuma-tune run`` evaluates it: 16 candidates (the
hand-tuned cooperative gains and 15 random normalised gains, seed 0) on ``paper-heave``
(20 s) on ``paper-rig``, one ``evaluate()`` call per batch, on one core (numba threads =
1, so that another job on the machine disturbs it less; the ratio is what matters). The
two solvers run interleaved in the same process, default then fast, ``--rounds`` times
(default 7), and each keeps its best time: a slow spell of a shared machine then hits
both alike and the best of each is its undisturbed speed. One ``simulate()`` (the same
scenario, recording every tick) is timed the same way for reference.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.evaluation import evaluate
from pneuma_gym.plant import Solver
from pneuma_gym.rollout import simulate


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    """Time both solvers; print the figures.

    Parameters
    ----------
    argv : list of str, optional
        ``--rounds N`` (interleaved rounds, default 7), ``--batch B`` (default 16).

    Returns
    -------
    int
        Exit status 0.
    """
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--batch", type=int, default=16)
    args = parser.parse_args(argv)
    layout = layout_for("cooperative", "shared")
    rng = np.random.default_rng(0)
    z = np.vstack([layout.to_normalized(np.array(hand_tuned("cooperative").values)),
                   rng.uniform(-1, 1, (args.batch - 1, layout.size))])
    solvers = {"default": Solver(), "fast": Solver.fast()}
    batch = {name: (lambda s=s: evaluate("cooperative", z, normalized=True,
                                         scenario="paper-heave", plant="paper-rig",
                                         solver=s, threads=1))
             for name, s in solvers.items()}
    single = {name: (lambda s=s: simulate("cooperative", scenario="paper-heave",
                                          plant="paper-rig", solver=s))
              for name, s in solvers.items()}
    for fn in (*batch.values(), *single.values()):  # compile or load from the cache
        fn()
    best_batch = dict.fromkeys(solvers, float("inf"))
    best_single = dict.fromkeys(solvers, float("inf"))
    for _ in range(args.rounds):
        for name in solvers:
            best_batch[name] = min(best_batch[name], _timed(batch[name]))
            best_single[name] = min(best_single[name], _timed(single[name]))
    per = {name: 1e3 * t / args.batch for name, t in best_batch.items()}
    saved = 100.0 * (1.0 - per["fast"] / per["default"])
    saved_single = 100.0 * (1.0 - best_single["fast"] / best_single["default"])
    print(f"evaluate(), {args.batch} candidates, paper-heave 20 s, one core, best of "
          f"{args.rounds} interleaved rounds:")
    for name in solvers:
        print(f"  {name:8} {per[name]:7.2f} ms per candidate")
    print(f"simulate() once, the same scenario: default {1e3 * best_single['default']:.1f} "
          f"ms, fast {1e3 * best_single['fast']:.1f} ms ({saved_single:.0f} % less)")
    print(f"fast_eval_ms={per['default']:.2f}/{per['fast']:.2f}")
    print(f"fast_speedup_pct={saved:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
