"""Closed-loop evaluation speed: the tuner's and RL's workhorse.

Run with ``make bench``. Prints figures, then as its last lines::

    eval_ms_single=<ms for one paper-heave evaluation, 20 s, cooperative, one core>
    evals_per_s_batch64=<throughput for 64 gain vectors on all cores>
    parallel_speedup=<all cores vs 1 on the same batch of 64>

Default solver (RK4 at 1 ms, split where the mechanics is locally fast); the halved
solver's single-evaluation time is printed for reference.
"""

from __future__ import annotations

import os
import sys

import numba
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import best_of

from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.evaluation import evaluate
from pneuma_gym.plant import Solver


def main() -> None:
    gains = hand_tuned("cooperative")
    z = np.random.default_rng(0).uniform(-1.0, 1.0, (64, 4))
    evaluate("cooperative", gains)  # compile (or load the cache)
    single = best_of(lambda: evaluate("cooperative", gains, threads=1), 7)
    halved = best_of(lambda: evaluate("cooperative", gains, threads=1,
                                      solver=Solver().halved()))
    one = best_of(lambda: evaluate("cooperative", z, normalized=True, threads=1), 1)
    allc = best_of(lambda: evaluate("cooperative", z, normalized=True), 2)
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"paper-heave (20 s), paper-rig, cooperative/shared, {cores} cores")
    print(f"single evaluation: {single * 1e3:.1f} ms (halved solver: "
          f"{halved * 1e3:.1f} ms)")
    print(f"64 random gain vectors: {one:.2f} s on 1 core, {allc:.2f} s on {cores} cores")
    print(f"eval_ms_single={single * 1e3:.1f}")
    print(f"evals_per_s_batch64={64 / allc:.1f}")
    print(f"parallel_speedup={one / allc:.2f}")


if __name__ == "__main__":
    main()
