"""The compiled closed loop: sensors -> controller -> valves -> plant, tick by tick.

One kernel serves single rollouts (with recording), batched evaluation (running cost sums
only) and the environments. Controllers and plant share the same compiled loop.

The kernels take their inputs as records (numba reads the fields of a namedtuple by name
at no cost inside compiled code): the plant (:class:`~pneuma_gym.plant.pack.PackedPlant`,
or a :class:`~pneuma_gym.plant.pack.PlantBatch` for the batched kernels), the stepping
(:attr:`Solver.stepping <pneuma_gym.plant.integrator.Solver.stepping>`) and the loop
state (:class:`LoopState`, continued call by call).

Calling from Python: numba types a namedtuple argument in Python code, ~2 us per record
and call (measured with numba 0.68), where a plain tuple of the same fields takes its
C fast path. Every kernel therefore also accepts each record as a plain ``tuple`` of its
fields in order (``tuple(record)``) and rebuilds the record inside. Only a caller that
calls often with short demands (an environment step) needs to care; both forms give the
same results and run the same compiled tick loop.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.cost import A_TIME, N_ACC, accumulate
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import Stepping, advance_tick, make_workspace
from pneuma_gym.plant.pack import PackedPlant, plant_row
from pneuma_gym.plant.sensors import measure, record
from pneuma_gym.plant.status import NO_FAILURE, encode_failure

#: Recorded channels of a closed-loop rollout: the plant's (layout.R_*) then the demands.
R_DEMAND = plant_layout.N_REC
N_REC_CL = plant_layout.N_REC + 3


class LoopState(NamedTuple):
    """What a closed-loop run carries from one call to the next, updated in place.

    For one platform: ``y`` (N_STATE,) plant state, ``mode`` (3,) int64 contact modes
    (layout.MODE_*), ``cost_sums`` (cost.N_ACC,) running cost sums (``A_TIME`` gives the
    ticks already run), ``impact`` (3,) largest end-stop impact speeds in m/s,
    ``ctrl_state`` (controllers.kernel.N_CS,) controller state. For the batched kernels
    the same fields with a leading axis J.
    """

    y: np.ndarray
    mode: np.ndarray
    cost_sums: np.ndarray
    impact: np.ndarray
    ctrl_state: np.ndarray


def new_loop_state(y: np.ndarray, mode: np.ndarray) -> LoopState:
    """The state of a run that has not started yet.

    Parameters
    ----------
    y
        (N_STATE,) or (J, N_STATE) initial plant state
        (:func:`~pneuma_gym.plant.state.initial_state`); used, not copied.
    mode
        (3,) or (J, 3) int64 initial contact modes; used, not copied.

    Returns
    -------
    LoopState
        With zero cost sums, impact speeds and controller state (with the leading axis J
        of ``y`` if it has one).
    """
    lead = y.shape[:-1]
    return LoopState(y, mode, np.zeros((*lead, N_ACC)), np.zeros((*lead, 3)),
                     np.zeros((*lead, controller_kernel.N_CS)))


@njit(cache=True, error_model="numpy", inline="always")
def _state_row(y, mode, cost_sums, impact, ctrl_state, j: int) -> LoopState:
    """Row ``j`` of the fields of a batched :class:`LoopState`, as a record of views."""
    return LoopState(y[j], mode[j], cost_sums[j], impact[j], ctrl_state[j])


@njit(cache=True, error_model="numpy", _nrt=False)
def _at_stop(mode) -> bool:
    for c in range(3):  # a loop, not any(): numba compiles no generator expression
        if mode[c] == plant_layout.MODE_UPPER_STOP or mode[c] == plant_layout.MODE_LOWER_STOP:
            return True
    return False


@njit(cache=True, error_model="numpy")
def closed_loop(demand, feedforward, config, plant, stepping, state, seed, record_every,
                records) -> int:
    """Run one platform in closed loop over the demand.

    Parameters
    ----------
    demand
        (N, 3) leg demands, m.
    feedforward
        (N, 3) added to the controller output before saturation (the whole command when
        ``config[K_KIND]`` is KIND_NONE; a residual otherwise).
    config
        (N_CFG,) controller configuration (:mod:`pneuma_gym.controllers.config`).
    plant
        :class:`~pneuma_gym.plant.pack.PackedPlant` (or the tuple of its fields).
    stepping
        :class:`~pneuma_gym.plant.integrator.Stepping` (or the tuple of its fields).
    state
        :class:`LoopState` (or the tuple of its fields), updated in place, so that a
        rollout can be continued by calling again with the next slice of the demand.
    seed
        uint64 sensor-noise seed of the platform.
    record_every
        Record every k-th tick into ``records``; 0 records nothing.
    records
        (ceil(N / record_every), N_REC_CL) out (may have 0 rows when not recording).

    Returns
    -------
    int
        -1, or the failure code (:func:`~pneuma_gym.plant.status.encode_failure`) of the
        tick of this call at which the state left its bounds.
    """
    workspace = make_workspace()
    loop_vectors = np.zeros((4, 3))
    # np.int64: a literal 0 from the batch kernels would compile the tick loop again
    return _closed_loop_ticks(demand, feedforward, config, PackedPlant(*plant),
                              Stepping(*stepping), LoopState(*state), seed,
                              np.int64(record_every), records, workspace, loop_vectors)


@njit(cache=True, error_model="numpy", _nrt=False)
def _closed_loop_ticks(demand, feedforward, config, plant, stepping, state, seed,
                       record_every, records, workspace, loop_vectors) -> int:
    """The tick loop of :func:`closed_loop`, given its records and scratch
    (``workspace`` from :func:`~pneuma_gym.plant.integrator.make_workspace`,
    ``loop_vectors`` (4, 3): sensor positions and pressures, command, positions).
    Allocates nothing, so it runs without reference counting (docs/decisions.md, "No
    reference counting in the kernels")."""
    stages, small, work, spool_cache = workspace
    y, mode, cost_sums, impact, ctrl_state = state
    meas_x = loop_vectors[0]
    meas_p = loop_vectors[1]
    u = loop_vectors[2]
    x = loop_vectors[3]
    u_prev = ctrl_state[controller_kernel.CS_U_PREV : controller_kernel.CS_U_PREV + 3]
    dt = config[controller_kernel.K_DT]
    tick0 = round(cost_sums[A_TIME] / dt)
    n = demand.shape[0]
    for k in range(n):
        tick = tick0 + k
        recording = record_every > 0 and k % record_every == 0
        measure(y, tick, seed, plant.glob, meas_x, meas_p, recording)
        for c in range(3):
            u[c] = 0.0
        controller_kernel.controller_step(config, ctrl_state, demand[k], meas_x, u)
        for c in range(3):
            u[c] = min(1.0, max(-1.0, u[c] + feedforward[k, c]))
            x[c] = y[c * plant_layout.N_CYL_STATE + plant_layout.S_X]
        accumulate(cost_sums, demand[k], x, u, u_prev, _at_stop(mode), dt)
        if recording:
            row = records[k // record_every]
            record(row, y, u, meas_x, meas_p)
            for c in range(3):
                row[R_DEMAND + c] = demand[k, c]
        status = advance_tick(y, mode, u, plant.cyl, plant.glob, plant.mass, plant.coupled,
                              stepping.physics_dt, stepping.substeps, stepping.method,
                              stepping.max_rate_dt, stages, small, work, impact, spool_cache)
        for c in range(3):
            u_prev[c] = u[c]
        if status != plant_layout.STATUS_OK:
            return encode_failure(k, status)
    return NO_FAILURE


@njit(cache=True, error_model="numpy", parallel=True)
def closed_loop_batch(demand, feedforward, configs, plants, stepping, states, seeds,
                      fail_codes) -> None:
    """J independent rollouts of the same demand, no recording, in parallel.

    Parameters
    ----------
    demand, feedforward
        (N, 3) leg demands and feed-forward commands shared by all jobs.
    configs
        (J, N_CFG) controller configurations.
    plants
        :class:`~pneuma_gym.plant.pack.PlantBatch` of J plants (or the tuple of its fields).
    stepping
        :class:`~pneuma_gym.plant.integrator.Stepping` (or the tuple of its fields).
    states
        :class:`LoopState` with a leading axis J, updated in place.
    seeds
        (J,) uint64 noise seeds.
    fail_codes
        (J,) int64 out: -1 or the failure code of each job.

    Each job depends only on its own inputs, so results do not depend on the number of
    threads.
    """
    cyl, glob, mass, coupled = plants
    y, mode, cost_sums, impact, ctrl_state = states
    physics_dt, substeps, method, max_rate_dt = stepping  # scalars into the parallel loop
    no_records = np.zeros((0, N_REC_CL))
    for j in prange(configs.shape[0]):
        fail_codes[j] = closed_loop(demand, feedforward, configs[j],
                                    plant_row(cyl, glob, mass, coupled, j),
                                    Stepping(physics_dt, substeps, method, max_rate_dt),
                                    _state_row(y, mode, cost_sums, impact, ctrl_state, j),
                                    seeds[j], 0, no_records)


@njit(cache=True, error_model="numpy", parallel=True)
def closed_loop_batch_continue(demand, lengths, feedforward, configs, plants, stepping,
                               states, seeds, fail_codes) -> None:
    """J rollouts continued in parallel, each over its own demand ``demand[j, :lengths[j]]``.

    Like :func:`closed_loop_batch` but every job has its own demand (J, n, 3) and
    feed-forward (J, n, 3), ``lengths`` (J,) ticks to run, and continues its own state
    (the native vector environments step all their sub-environments with one call). Jobs
    with length 0 are skipped (fail code -1).
    """
    cyl, glob, mass, coupled = plants
    y, mode, cost_sums, impact, ctrl_state = states
    physics_dt, substeps, method, max_rate_dt = stepping  # scalars into the parallel loop
    no_records = np.zeros((0, N_REC_CL))
    for j in prange(configs.shape[0]):
        n = lengths[j]
        if n <= 0:
            fail_codes[j] = NO_FAILURE
            continue
        fail_codes[j] = closed_loop(demand[j, :n], feedforward[j, :n], configs[j],
                                    plant_row(cyl, glob, mass, coupled, j),
                                    Stepping(physics_dt, substeps, method, max_rate_dt),
                                    _state_row(y, mode, cost_sums, impact, ctrl_state, j),
                                    seeds[j], 0, no_records)
