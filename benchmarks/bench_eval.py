"""Closed-loop evaluation speed: the tuner's and RL's workhorse.

Run with ``make bench``. Prints figures, then as its last lines::

    eval_ms_single=<ms for one paper-heave evaluation, 20 s, cooperative, one core>
    evals_per_s_batch64=<throughput for 64 gain vectors on all cores>
    parallel_speedup=<all cores vs 1 on the same batch of 64>

Default solver (RK4 at 1 ms, split where the mechanics is locally fast); the halved
solver's single-evaluation time is printed for reference, and so is the time of one
``closed_loop`` call on 10 ticks (what an environment step costs in the kernel, Python
call included), with its inputs as records and as plain tuples.
"""

from __future__ import annotations

import os
import sys
import time

import numba
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import best_of

from pneuma_gym.controllers.config import pack_controller
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.evaluation import evaluate
from pneuma_gym.params import preset
from pneuma_gym.plant import Solver
from pneuma_gym.plant.pack import pack
from pneuma_gym.plant.state import initial_state
from pneuma_gym.rollout_kernel import N_REC_CL, closed_loop, new_loop_state


def closed_loop_call_us(as_tuples: bool, calls: int = 2000, repeats: int = 7) -> float:
    """Best mean wall time (us) of one closed_loop call on a 10-tick demand (paper-rig,
    cooperative, no recording), records passed as namedtuples or as plain tuples."""
    solver = Solver()
    packed = pack(preset("paper-rig"), solver.control_period)
    config = pack_controller(hand_tuned("cooperative"), None, solver.control_period)
    demand, feedforward = np.zeros((10, 3)), np.zeros((10, 3))
    no_records = np.zeros((0, N_REC_CL))
    state = new_loop_state(*initial_state(packed))
    plant, stepping, state_arg = packed, solver.stepping, state
    if as_tuples:
        plant, stepping, state_arg = tuple(plant), tuple(stepping), tuple(state)
    seed = np.uint64(1)
    best = float("inf")
    for _ in range(repeats + 1):  # the first round compiles or loads
        t0 = time.perf_counter()
        for _ in range(calls):
            state.cost_sums[:] = 0.0  # the same ticks every call
            closed_loop(demand, feedforward, config, plant, stepping, state_arg, seed, 0,
                        no_records)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def main() -> None:
    gains = hand_tuned("cooperative")
    z = np.random.default_rng(0).uniform(-1.0, 1.0, (64, 4))
    evaluate("cooperative", gains)  # compile (or load the cache)
    single = best_of(lambda: evaluate("cooperative", gains, threads=1), 7)
    halved = best_of(lambda: evaluate("cooperative", gains, threads=1,
                                      solver=Solver().halved()))
    one = best_of(lambda: evaluate("cooperative", z, normalized=True, threads=1), 1)
    allc = best_of(lambda: evaluate("cooperative", z, normalized=True), 2)
    call_records = closed_loop_call_us(as_tuples=False)
    call_tuples = closed_loop_call_us(as_tuples=True)
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"paper-heave (20 s), paper-rig, cooperative/shared, {cores} cores")
    print(f"single evaluation: {single * 1e3:.1f} ms (halved solver: "
          f"{halved * 1e3:.1f} ms)")
    print(f"64 random gain vectors: {one:.2f} s on 1 core, {allc:.2f} s on {cores} cores")
    print(f"one closed_loop call on 10 ticks: {call_records:.1f} us (records), "
          f"{call_tuples:.1f} us (plain tuples)")
    print(f"eval_ms_single={single * 1e3:.1f}")
    print(f"evals_per_s_batch64={64 / allc:.1f}")
    print(f"parallel_speedup={one / allc:.2f}")


if __name__ == "__main__":
    main()
