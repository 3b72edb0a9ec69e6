"""Open-loop plant speed: real-time factors and the speed-up over scipy's solve_ivp.

Run with ``make bench`` (or ``python benchmarks/bench_plant.py``). Prints figures, then as
its last lines::

    rtf_single=<simulated s per wall s, one platform, one core>
    rtf_batch64=<aggregate, 64 platforms at once, all cores>
    ratio_vs_solve_ivp=<speed-up over a straightforward solve_ivp run, same model>

All at the default :class:`~pneuma_gym.plant.Solver` (1 kHz control, RK4 at 1 ms, split
where the mechanics is locally fast), at which halving changes a 2 s trajectory by < 1 um
(tests/test_plant_convergence.py). The "halved" line repeats rtf_single with every step
halved (Solver().halved()) for reference.
"""

from __future__ import annotations

import os
import sys
import time

import numba
import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, os.path.dirname(__file__))
from _common import best_of, open_loop_commands

from pneuma_gym.params import preset
from pneuma_gym.plant import Solver, simulate_open_loop
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.dynamics import friction_magnitude, rhs
from pneuma_gym.plant.pack import pack
from pneuma_gym.plant.state import initial_state

DURATION_S = 20.0
PLANT = "paper-rig"


def solve_ivp_rtf(duration_s: float) -> float:
    """Simulated s per wall s of solve_ivp (LSODA, rtol 1e-6) on the same right-hand side.

    Straightforward means what a user without the hybrid integrator would write: friction
    smoothed as tanh(v / 1 mm/s) times the Stribeck magnitude (a plain sign(v) makes
    solve_ivp chatter at rest and never finish), end stops as a stiff penalty
    spring-damper, commands as a piecewise constant function of time, one solve_ivp call
    with max_step = the control period.
    """
    packed = pack(preset(PLANT))
    y0, _ = initial_state(packed)
    u_table = open_loop_commands(duration_s)
    cp, gp, mass = packed.cyl, packed.glob, packed.mass
    dydt, force, acc, lam, work = (np.zeros(plant_layout.N_STATE), np.zeros(3), np.zeros(3),
                                   np.zeros(3), np.zeros((3, 4)))
    mode = np.full(3, plant_layout.MODE_SLIDING_UP, dtype=np.int64)
    k_stop, c_stop = 1e6, 2e3  # N/m, N s/m

    def f(t: float, y: np.ndarray) -> np.ndarray:
        k = min(int(t / 1e-3), len(u_table) - 1)
        rhs(y, mode, u_table[k], cp, gp, mass, False, dydt, force, acc, lam, work)
        out = dydt.copy()
        for c in range(3):
            b = c * plant_layout.N_CYL_STATE
            x, v = y[b + plant_layout.S_X], y[b + plant_layout.S_V]
            hs = cp[c, plant_layout.C_HALF_STROKE]
            # rhs applied -F_fric(v) (mode "up"); replace it by -tanh(v/eps) F_fric(v)
            out[b + plant_layout.S_V] += (friction_magnitude(v, cp, c) * (1.0 - np.tanh(v / 1e-3))
                               / cp[c, plant_layout.C_MASS])
            pen = x - hs if x > hs else (x + hs if x < -hs else 0.0)
            if pen != 0.0:
                out[b + plant_layout.S_V] += ((-k_stop * pen - c_stop * v)
                                              / cp[c, plant_layout.C_MASS])
        return out

    t0 = time.perf_counter()
    solve_ivp(f, (0.0, duration_s), y0, method="LSODA", rtol=1e-6, atol=1e-9,
              max_step=1e-3)
    return duration_s / (time.perf_counter() - t0)


def main() -> None:
    u = open_loop_commands(DURATION_S)
    default = Solver()
    halved = default.halved()
    simulate_open_loop(u[:10], PLANT)  # compile (or load the cache)
    single = best_of(lambda: simulate_open_loop(u, PLANT, threads=1), 7)
    single_halved = best_of(lambda: simulate_open_loop(u, PLANT, threads=1, solver=halved))
    batch_u = np.broadcast_to(u, (64, *u.shape))
    batch = best_of(lambda: simulate_open_loop(batch_u, PLANT, seed=1, record_every=10), 2)
    ivp_rtf = solve_ivp_rtf(1.0)
    rtf_single = DURATION_S / single
    rtf_batch = 64 * DURATION_S / batch
    print(f"plant {PLANT}, {DURATION_S:g} s at {1 / default.control_period:g} Hz, "
          f"{default.method} dt={default.physics_dt * 1e3:g} ms, "
          f"{numba.config.NUMBA_NUM_THREADS} cores")
    print(f"single platform: {single * 1e3:.1f} ms wall ({single / 2e4 * 1e6:.2f} us per tick)")
    print(f"halved solver (dt={halved.physics_dt * 1e3:g} ms, max_rate_dt="
          f"{halved.max_rate_dt:g}): rtf {DURATION_S / single_halved:.0f}")
    print(f"batch of 64 (record every 10th tick): {batch:.2f} s wall, "
          f"{rtf_batch / rtf_single:.2f}x the single-platform rate")
    print(f"solve_ivp LSODA on the same RHS (1 s simulated): rtf {ivp_rtf:.2f}")
    print(f"rtf_single={rtf_single:.0f}")
    print(f"rtf_batch64={rtf_batch:.0f}")
    print(f"ratio_vs_solve_ivp={rtf_single / ivp_rtf:.0f}")


if __name__ == "__main__":
    main()
