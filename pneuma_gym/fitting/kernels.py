"""Compiled batch kernels of the log replay: many candidate plants over one log at once."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.plant.integrator import Stepping
from pneuma_gym.plant.pack import plant_row
from pneuma_gym.rollout_kernel import _state_row, closed_loop


@njit(cache=True, error_model="numpy", parallel=True)
def closed_loop_batch_recorded(demand, configs, plants, stepping, states, seeds,
                               record_every, records, fail_codes) -> None:
    """J closed-loop rollouts of one demand in parallel, each recorded.

    Parameters
    ----------
    demand
        (N, 3) leg demands shared by all jobs, m.
    configs
        (J, N_CFG) controller configurations.
    plants
        :class:`~pneuma_gym.plant.pack.PlantBatch` of J plants (or the tuple of its fields).
    stepping
        :class:`~pneuma_gym.plant.integrator.Stepping` (or the tuple of its fields).
    states
        :class:`~pneuma_gym.rollout_kernel.LoopState` with a leading axis J, in place.
    seeds
        (J,) uint64 sensor-noise seeds.
    record_every
        Record every k-th tick.
    records
        (J, ceil(N / record_every), N_REC_CL) out.
    fail_codes
        (J,) int64 out: -1 or the failure code of each job.
    """
    cyl, glob, mass, coupled = plants
    y, mode, cost_sums, impact, ctrl_state = states
    physics_dt, substeps, method, max_rate_dt = stepping
    feedforward = np.zeros_like(demand)
    for j in prange(configs.shape[0]):
        fail_codes[j] = closed_loop(demand, feedforward, configs[j],
                                    plant_row(cyl, glob, mass, coupled, j),
                                    Stepping(physics_dt, substeps, method, max_rate_dt),
                                    _state_row(y, mode, cost_sums, impact, ctrl_state, j),
                                    seeds[j], record_every, records[j])
