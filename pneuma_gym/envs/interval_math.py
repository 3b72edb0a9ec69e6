"""Compiled per-row math of the interval envs (gain scheduling, valve control).

After the closed loop ran an interval, :func:`finish_rows` charges its cost, advances the
tick, the error integrals and the failure flags, and :func:`observe_rows` builds the
observations, for any selection of rows of a
:class:`~pneuma_gym.envs.interval.IntervalRows` in one call: a single env passes its one
row, the native vector env all of them. Both only add, subtract, multiply, divide and
compare, in the order of the formulas of :func:`pneuma_gym.cost.cost_from_sums` and of the
observation table in :mod:`pneuma_gym.envs.gain_scheduling`, so the results are bit for
bit those of the same formulas in numpy (numba does not contract or reorder
floating-point operations without fastmath).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.cost import A_ABS_DIFF, A_ABS_ERR, A_CHATTER, A_EFFORT, A_STOP_TIME, A_TIME
from pneuma_gym.plant import layout as plant_layout

N_BASE_OBS = 27
#: rows of the ``info`` array of :func:`finish_rows`
INFO_KEYS = ("cost", "tracking_mm", "sync_mm", "chatter", "end_stop_fraction", "action_rate",
             "t")
#: scale of the demand preview channels, m
PREVIEW_SCALE_M = 0.03


@njit(cache=True, error_model="numpy")
def _clip10(v: float) -> float:
    """``v`` clipped to [-10, 10] (as np.clip); NaN reads 0, so that an observation stays
    in its space even on the tick a diverging state became NaN (that step terminates the
    episode with ``info["failed"]``)."""
    if v != v:
        return 0.0
    if v < -10.0:
        return -10.0
    if v > 10.0:
        return 10.0
    return v


@njit(cache=True, error_model="numpy")
def _observe_row(i, tick, n_ticks, y, demand, err_integral, global_params, features,
                 preview, ticks, out) -> None:
    """Observation (27 + 3 preview + F,) of row ``i`` at its tick into ``out`` (see
    observe_rows)."""
    last = n_ticks[i] - 1
    k = min(tick[i], last)
    k_next = min(tick[i] + 1, last)
    p_atm = global_params[i, plant_layout.G_P_ATM]
    span = global_params[i, plant_layout.G_P_SUPPLY] - p_atm
    e = np.empty(3)
    for c in range(3):
        e[c] = demand[i, k, c] - y[i, c * plant_layout.N_CYL_STATE + plant_layout.S_X]
    for c in range(3):
        b = c * plant_layout.N_CYL_STATE
        r = demand[i, k, c]
        e_next = e[(c + 1) % 3]
        out[c] = _clip10(e[c] / 0.03)
        out[3 + c] = _clip10(0.5 * (e[c] + e_next) / 0.01)
        out[6 + c] = _clip10((e[c] - e_next) / 0.01)
        out[9 + c] = _clip10(err_integral[i, c] / 0.03)
        out[12 + c] = _clip10(r / 0.05)
        out[15 + c] = _clip10(y[i, b + plant_layout.S_V] / 0.3)
        out[18 + c] = _clip10((y[i, b + plant_layout.S_P_CAP] - p_atm) / span)
        out[21 + c] = _clip10((y[i, b + plant_layout.S_P_ROD] - p_atm) / span)
        out[24 + c] = _clip10((demand[i, k_next, c] - r) / 0.03)
    for j in range(preview):
        k_ahead = min(tick[i] + (j + 1) * ticks, last)
        for c in range(3):
            out[N_BASE_OBS + 3 * j + c] = _clip10(
                (demand[i, k_ahead, c] - demand[i, k, c]) / PREVIEW_SCALE_M)
    first = N_BASE_OBS + 3 * preview
    for f in range(features.shape[1]):
        out[first + f] = _clip10(features[i, f])


@njit(cache=True, error_model="numpy")
def observe_rows(sel, tick, n_ticks, y, demand, err_integral, global_params, features,
                 preview, ticks, obs) -> None:
    """Observations ``obs`` (m, 27 + 3 preview + F) float32 of rows ``sel`` (m,) at their
    tick.

    Per row i: state ``y[i]`` (N_STATE,), leg demands ``demand[i]`` (capacity, 3) m of
    which ``n_ticks[i]`` are valid, error integrals ``err_integral[i]`` (3,) m s, global plant
    parameters ``global_params[i]``, action features ``features[i]`` (F,). Leg errors (/30 mm),
    pair average and difference errors (/10 mm), error integrals (/30 mm s), demands
    (/50 mm), velocities (/0.3 m/s), cap and rod pressures ((p - p_atm)/(p_s - p_atm)),
    demand change to the next tick (/30 mm), then for each of the next ``preview``
    decision intervals of ``ticks`` control ticks the leg demands at its end minus the
    current ones (/30 mm; the last tick of the episode beyond its end), then the action
    features; all clipped to [-10, 10], NaN (a state that diverged) read as 0.
    """
    for j in range(sel.shape[0]):
        _observe_row(sel[j], tick, n_ticks, y, demand, err_integral, global_params, features,
                     preview, ticks, obs[j])


@njit(cache=True, error_model="numpy")
def finish_rows(sel, ticks, tick, n_ticks, fail_code, failed, cost_sums, sums_before, y,
                demand, err_integral, weights, dt, reward_scale, action_cost, returned, reward,
                terminated, truncated, info) -> None:
    """Close the interval the kernel just ran in rows ``sel`` (m,).

    Updates per row i: ``tick[i]`` to the end of the interval (at most ``ticks`` control
    ticks of ``dt`` s, up to ``n_ticks[i]``), the error integrals ``err_integral[i]`` (3,) m s
    (demand at the last tick minus position, times the interval's time), ``failed[i]``
    (kernel ``fail_code[i]`` >= 0) and ``returned[i]``, the sum of the episode's rewards.
    Writes per row j: ``reward[j]``, ``terminated[j]`` (failed), ``truncated[j]`` (scenario
    ended) and ``info[:, j]`` (:data:`INFO_KEYS`: the interval's J and its parts as
    cost_from_sums gives them for the sums ``cost_sums[i] - sums_before[i]``, the
    action-rate cost ``action_cost[i]`` and the time, s). ``weights``: (tracking, sync,
    effort, chatter, end_stop, failure_penalty) of :class:`~pneuma_gym.cost.CostWeights`.

    The reward makes the return of an episode minus ``reward_scale`` times its cost J as
    :func:`pneuma_gym.cost.cost_from_sums` gives it for the whole rollout: an interval of
    ``n`` of the episode's ``n_ticks`` ticks earns ``-reward_scale * (J_interval +
    action_cost) * n / n_ticks`` (J is a time average, so these add up to the episode's
    J); a failure earns what takes the return to ``-reward_scale * failure_penalty * (2 -
    fraction completed)``, so failing always costs more than finishing (a finished episode's
    J stays below ``failure_penalty`` while its errors are below a metre).
    """
    w_track, w_sync, w_effort, w_chatter, w_stop, penalty = weights
    for j in range(sel.shape[0]):
        i = sel[j]
        k0 = tick[i]
        k1 = min(k0 + ticks, n_ticks[i])
        tick[i] = k1
        dt_int = cost_sums[i, A_TIME] - sums_before[i, A_TIME]
        t = 1e-12 if dt_int < 1e-12 else dt_int  # as np.maximum: NaN stays NaN
        n_done = k1 - k0
        tracking = 1e3 * (cost_sums[i, A_ABS_ERR] - sums_before[i, A_ABS_ERR]) / (3 * t)
        sync = 1e3 * (cost_sums[i, A_ABS_DIFF] - sums_before[i, A_ABS_DIFF]) / (3 * t)
        effort = (cost_sums[i, A_EFFORT] - sums_before[i, A_EFFORT]) / (3 * t)
        chatter = (cost_sums[i, A_CHATTER] - sums_before[i, A_CHATTER]) / (3 * max(n_done, 1))
        stop = (cost_sums[i, A_STOP_TIME] - sums_before[i, A_STOP_TIME]) / t
        total = (w_track * tracking + w_sync * sync + w_effort * effort
                 + w_chatter * chatter + w_stop * stop)
        for c in range(3):
            x = y[i, c * plant_layout.N_CYL_STATE + plant_layout.S_X]
            err_integral[i, c] += (demand[i, k1 - 1, c] - x) * dt_int
        term = fail_code[i] >= 0
        failed[i] = failed[i] or term
        if term:
            done = min(1.0, cost_sums[i, A_TIME] / (n_ticks[i] * dt))
            reward[j] = -reward_scale * penalty * (2.0 - done) - returned[i]
        else:
            reward[j] = -reward_scale * (total + action_cost[i]) * n_done / n_ticks[i]
        returned[i] += reward[j]
        terminated[j] = term
        truncated[j] = not term and k1 >= n_ticks[i]
        info[0, j], info[1, j], info[2, j] = total, tracking, sync
        info[3, j], info[4, j], info[5, j] = chatter, stop, action_cost[i]
        info[6, j] = k1 * dt
