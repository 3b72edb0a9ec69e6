"""The scalar tuning cost J and the running sums the rollout kernel accumulates for it.

J = w_tracking * tracking_mm + w_sync * sync_mm + w_effort * effort + w_chatter * chatter
    + w_end_stop * end_stop_fraction                         (a finished rollout)
J = failure_penalty + (fraction of the scenario not completed) * failure_penalty
                                                              (a diverged rollout)

* tracking_mm: mean over cylinders of the mean absolute position error, mm (IAE / T)
* sync_mm: mean over the pairs A, B, C of the mean absolute difference error
  |(r_i - r_j) - (x_i - x_j)|, mm
* effort: mean squared valve command (0..1)
* chatter: mean absolute command change per control tick (0..2)
* end_stop_fraction: fraction of the time any piston rests on an end stop

Errors use the true positions (what the platform did), not the sensor readings. A rollout
that diverges stops early and gets a finite, flagged cost: never NaN.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.errors import ParameterError

# --- running sums, array shape (N_ACC,) ---------------------------------------------------
A_ABS_ERR = 0      # sum over cylinders of int |e| dt, m s
A_SQ_ERR = 1       # sum over cylinders of int e^2 dt, m^2 s
A_ABS_DIFF = 2     # sum over pairs of int |e_d| dt, m s
A_ABS_AVG = 3      # sum over pairs of int |e_a| dt, m s
A_EFFORT = 4       # sum over cylinders of int u^2 dt, s
A_CHATTER = 5      # sum over cylinders and ticks of |u_k - u_{k-1}|
A_MAX_ERR = 6      # max |e|, m
A_MAX_DIFF = 7     # max |e_d|, m
A_TIME = 8         # simulated time, s
A_STOP_TIME = 9    # time with any piston on a stop, s
N_ACC = 10


@njit(cache=True, error_model="numpy", _nrt=False)
def accumulate(acc, r, x, u, u_prev, at_stop: bool, dt: float) -> None:
    """Add one control tick (demand ``r``, true positions ``x``, commands ``u``, (3,))."""
    for c in range(3):
        e = r[c] - x[c]
        acc[A_ABS_ERR] += abs(e) * dt
        acc[A_SQ_ERR] += e * e * dt
        acc[A_MAX_ERR] = max(acc[A_MAX_ERR], abs(e))
        acc[A_EFFORT] += u[c] * u[c] * dt
        acc[A_CHATTER] += abs(u[c] - u_prev[c])
        j = (c + 1) % 3
        ed = (r[c] - r[j]) - (x[c] - x[j])
        ea = 0.5 * ((r[c] + r[j]) - (x[c] + x[j]))
        acc[A_ABS_DIFF] += abs(ed) * dt
        acc[A_ABS_AVG] += abs(ea) * dt
        acc[A_MAX_DIFF] = max(acc[A_MAX_DIFF], abs(ed))
    acc[A_TIME] += dt
    if at_stop:
        acc[A_STOP_TIME] += dt


@dataclass(frozen=True)
class CostWeights:
    """Weights of J (see the module docstring). Defaults weigh 1 mm of tracking error as
    1 mm of pairwise asynchrony, and make resting on a stop for the whole run cost 10."""

    tracking: float = 1.0
    sync: float = 1.0
    effort: float = 0.0
    chatter: float = 0.1
    end_stop: float = 10.0
    failure_penalty: float = 1000.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (np.isfinite(value) and value >= 0.0):
                raise ParameterError(f"CostWeights.{name} = {value} must be finite and >= 0")


@dataclass(frozen=True)
class CostBreakdown:
    """J and its parts for one rollout."""

    total: float
    tracking_mm: float
    sync_mm: float
    effort: float
    chatter: float
    end_stop_fraction: float
    failed: bool


def cost_from_sums(acc: np.ndarray, duration_s: float, n_ticks: int, failed: bool,
                   weights: CostWeights) -> CostBreakdown:
    """J from the running sums of one rollout of nominal length ``duration_s``."""
    t = max(acc[A_TIME], 1e-12)
    parts = {
        "tracking_mm": 1e3 * acc[A_ABS_ERR] / (3 * t),
        "sync_mm": 1e3 * acc[A_ABS_DIFF] / (3 * t),
        "effort": acc[A_EFFORT] / (3 * t),
        "chatter": acc[A_CHATTER] / (3 * max(n_ticks, 1)),
        "end_stop_fraction": acc[A_STOP_TIME] / t,
    }
    if failed:
        done = min(1.0, acc[A_TIME] / duration_s)
        total = weights.failure_penalty * (2.0 - done)
    else:
        total = (weights.tracking * parts["tracking_mm"] + weights.sync * parts["sync_mm"]
                 + weights.effort * parts["effort"] + weights.chatter * parts["chatter"]
                 + weights.end_stop * parts["end_stop_fraction"])
    return CostBreakdown(total=float(total), failed=bool(failed),
                         **{k: float(v) for k, v in parts.items()})
