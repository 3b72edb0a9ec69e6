"""The compiled closed loop: sensors -> controller -> valves -> plant, tick by tick.

One kernel serves single rollouts (with recording), batched evaluation (running cost sums
only) and, later, the environments. Controllers and plant share the same compiled loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from pneuma_gym import cost as C
from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.controllers import kernel as K
from pneuma_gym.plant import layout as L
from pneuma_gym.plant.integrator import advance_tick, make_workspace
from pneuma_gym.plant.sensors import measure, record

#: Recorded channels of a closed-loop rollout: the plant's (layout.R_*) then the demands.
R_DEMAND = L.N_REC
N_REC_CL = L.N_REC + 3


@njit(cache=True, error_model="numpy", _nrt=False)
def _at_stop(mode) -> bool:
    for c in range(3):  # noqa: SIM110 (numba compiles no generator any())
        if mode[c] == L.MODE_UPPER_STOP or mode[c] == L.MODE_LOWER_STOP:
            return True
    return False


@njit(cache=True, error_model="numpy")
def closed_loop(demand, feedforward, cfg, cp, gp, mass, coupled, y, mode, seed,
                physics_dt, substeps, method, rate_dt, record_every, rec, acc, impact,
                cs) -> int:
    """Run one platform in closed loop over the demand (N, 3), m.

    ``feedforward`` (N, 3) is added to the controller output before saturation (the whole
    command when ``cfg[K_KIND]`` is KIND_NONE; a residual otherwise). ``y``, ``mode``,
    ``acc`` (cost.N_ACC), ``impact`` (3) and the controller state ``cs`` (kernel.N_CS) are
    updated in place, so a rollout can be continued by calling again with the next slice
    of the demand. ``record_every`` 0 records nothing. Returns -1, or 16 * tick + status
    of the tick at which the state left its bounds.
    """
    stages, small, work, spool_cache = make_workspace()
    loop_vectors = np.zeros((4, 3))
    return _closed_loop_ticks(demand, feedforward, cfg, cp, gp, mass, coupled, y, mode, seed,
                              physics_dt, substeps, method, rate_dt, record_every, rec, acc,
                              impact, cs, stages, small, work, spool_cache, loop_vectors)


@njit(cache=True, error_model="numpy", _nrt=False)
def _closed_loop_ticks(demand, feedforward, cfg, cp, gp, mass, coupled, y, mode, seed,
                       physics_dt, substeps, method, rate_dt, record_every, rec, acc, impact,
                       cs, stages, small, work, spool_cache, loop_vectors) -> int:
    """The tick loop of :func:`closed_loop`, given its scratch arrays (``loop_vectors``
    (4, 3): sensor positions and pressures, command, positions). Allocates nothing, so it
    runs without reference counting (docs/decisions.md, "No reference counting in the
    kernels")."""
    meas_x = loop_vectors[0]
    meas_p = loop_vectors[1]
    u = loop_vectors[2]
    x = loop_vectors[3]
    u_prev = cs[K.CS_U_PREV : K.CS_U_PREV + 3]
    dt = cfg[K.K_DT]
    tick0 = round(acc[C.A_TIME] / dt)
    n = demand.shape[0]
    for k in range(n):
        tick = tick0 + k
        recording = record_every > 0 and k % record_every == 0
        measure(y, tick, seed, gp, meas_x, meas_p, recording)
        for c in range(3):
            u[c] = 0.0
        K.controller_step(cfg, cs, demand[k], meas_x, u)
        for c in range(3):
            u[c] = min(1.0, max(-1.0, u[c] + feedforward[k, c]))
            x[c] = y[c * L.N_CYL_STATE + L.S_X]
        C.accumulate(acc, demand[k], x, u, u_prev, _at_stop(mode), dt)
        if recording:
            row = rec[k // record_every]
            record(row, y, u, meas_x, meas_p)
            for c in range(3):
                row[R_DEMAND + c] = demand[k, c]
        status = advance_tick(y, mode, u, cp, gp, mass, coupled, physics_dt, substeps,
                              method, rate_dt, stages, small, work, impact, spool_cache)
        for c in range(3):
            u_prev[c] = u[c]
        if status != L.STATUS_OK:
            return k * 16 + status
    return -1


@njit(cache=True, error_model="numpy", parallel=True)
def closed_loop_batch(demand, feedforward, cfg, cp, gp, mass, coupled, y, mode, seeds,
                      physics_dt, substeps, method, rate_dt, acc, impact, fail):
    """J independent rollouts of the same demand, no recording, in parallel.

    ``cfg`` (J, N_CFG), ``cp`` (J, 3, N_CYL_PARAMS), ``gp`` (J, N_GLOBAL_PARAMS), ``mass``
    (J, 3, 3), ``coupled`` (J,), ``y`` (J, N_STATE), ``mode`` (J, 3), ``seeds`` (J,) uint64,
    ``acc`` (J, N_ACC), ``impact`` (J, 3), ``fail`` (J,) out. Each job depends only on its
    own inputs, so results do not depend on the number of threads.
    """
    rec = np.zeros((0, N_REC_CL))
    for j in prange(cfg.shape[0]):
        cs = np.zeros(K.N_CS)
        fail[j] = closed_loop(demand, feedforward, cfg[j], cp[j], gp[j], mass[j], coupled[j],
                              y[j], mode[j], seeds[j], physics_dt, substeps, method, rate_dt,
                              0, rec, acc[j], impact[j], cs)


@njit(cache=True, error_model="numpy", parallel=True)
def closed_loop_batch_continue(demand, lengths, feedforward, cfg, cp, gp, mass, coupled, y,
                               mode, seeds, physics_dt, substeps, method, rate_dt, acc, impact, cs,
                               fail):
    """J rollouts continued in parallel, each over its own demand ``demand[j, :lengths[j]]``.

    Like :func:`closed_loop_batch` but every job has its own demand (J, n, 3), feed-forward
    (J, n, 3) and persistent controller state ``cs`` (J, N_CS): the native vector
    environments step all their sub-environments with one call. Jobs with length 0 are
    skipped (fail = -1).
    """
    rec = np.zeros((0, N_REC_CL))
    for j in prange(cfg.shape[0]):
        n = lengths[j]
        if n <= 0:
            fail[j] = -1
            continue
        fail[j] = closed_loop(demand[j, :n], feedforward[j, :n], cfg[j], cp[j], gp[j],
                              mass[j], coupled[j], y[j], mode[j], seeds[j], physics_dt,
                              substeps, method, rate_dt, 0, rec, acc[j], impact[j],
                              cs[j])
