"""The flow-limit floor: the tracking and sync lag no controller on a case's plant can avoid.

A rate-limited follower moves each leg (and each pair difference) toward its demand at the
largest speed the plant reaches with the valve fully open (:func:`full_opening_speeds`,
measured open loop); its tracking + sync (:func:`flow_limit_floor`) is an optimistic
floor for any error-driven controller, whatever its gains. See :mod:`agents.oracle`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.openloop import simulate_open_loop
from pneuma_gym.plant.state import InitialState
from pneuma_gym.protocol import get_suite
from pneuma_gym.run_inputs import sample_demand


def full_opening_speeds(plant: Any, solver: Solver | None = None) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Largest piston speeds (3,) m/s, extending and retracting, with the valve fully open
    (u = +1 from 2 mm above the lower stop, u = -1 from 2 mm below the upper stop, 0.8 s)."""
    solver = solver or Solver()
    hs = plant.cylinder.half_stroke
    n = round(0.8 / solver.control_period)
    out = []
    for sign in (1.0, -1.0):
        u = np.full((n, 3), sign)
        start = -sign * (hs - 0.002)
        tr = simulate_open_loop(u, plant, solver=solver,
                                initial=InitialState(positions=(start, start, start)))
        out.append(np.abs(tr.v).max(axis=0))
    return out[0], out[1]


def rate_limited_iae(r: np.ndarray, v_up: float, v_dn: float, dt: float) -> float:
    """Integral of |r - x| (m s) of the follower x(0) = r(0) that moves toward r(t) at most
    at ``v_up`` (up) / ``v_dn`` (down), m/s; ``r`` (N,) m on a grid of ``dt`` s. During
    tick k it moves toward r[k] (no preview), so it lags a smooth demand by one tick and a
    step of height A by A / v: IAE A^2 / (2 v)."""
    x = float(r[0])
    total = 0.0
    up, dn = v_up * dt, v_dn * dt
    for rk in r:
        total += abs(rk - x) * dt
        x += min(max(rk - x, -dn), up)
    return total


def flow_limit_floor(suite: str, index: int, solver: Solver | None = None) -> dict[str, Any]:
    """The tracking and sync lag no controller on this case's plant can avoid.

    Returns a dict: ``v_up``, ``v_dn`` (3,) m/s (:func:`full_opening_speeds`);
    ``demand_peak_speed`` m/s (largest leg-demand speed between jumps); ``jumps`` (number
    of demand steps larger than 1 mm in one tick); ``tracking_mm`` and ``sync_mm``, the
    parts of J of rate-limited followers (:func:`rate_limited_iae`): per leg at its
    speeds, per pair (i, j) on the difference r_i - r_j at ``v_up_i + v_dn_j`` /
    ``v_dn_i + v_up_j``; ``J`` their sum (acceleration, chatter and end stops ignored:
    an optimistic floor).
    """
    solver = solver or Solver()
    rc = get_suite(suite).realize(index)
    legs = sample_demand(rc.scenario, rc.plant, solver).legs
    dt = solver.control_period
    v_up, v_dn = full_opening_speeds(rc.plant, solver)
    step = np.abs(np.diff(legs, axis=0))
    jump = step > 1e-3
    speed = np.where(jump, 0.0, step / dt).max()
    t = legs.shape[0] * dt
    track = sum(rate_limited_iae(legs[:, c], v_up[c], v_dn[c], dt) for c in range(3))
    sync = 0.0
    for i, j in ((0, 1), (1, 2), (2, 0)):
        sync += rate_limited_iae(legs[:, i] - legs[:, j], v_up[i] + v_dn[j],
                                 v_dn[i] + v_up[j], dt)
    tracking_mm, sync_mm = 1e3 * track / (3 * t), 1e3 * sync / (3 * t)
    return {"v_up": v_up.tolist(), "v_dn": v_dn.tolist(), "demand_peak_speed": float(speed),
            "jumps": int(jump.any(axis=1).sum()), "tracking_mm": tracking_mm,
            "sync_mm": sync_mm, "J": tracking_mm + sync_mm}
