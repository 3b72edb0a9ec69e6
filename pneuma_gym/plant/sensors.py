"""Sensor models and a counter-based random number generator.

Noise is a pure function of (seed, tick, channel): a SplitMix64 hash turned into a normal
deviate by Box-Muller. Results are therefore identical whatever the number of threads or
the order in which a batch is evaluated, and a platform's noise does not depend on which
other platforms share its batch.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.plant import layout as L

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0


@njit(cache=True, error_model="numpy", inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, error_model="numpy", inline="always")
def uniform(seed, counter) -> float:
    """Uniform deviate in (0, 1) for a uint64 ``seed`` and uint64 ``counter``."""
    z = _mix(seed * _GOLDEN + counter + np.uint64(1))
    return (float(z >> _S11) + 0.5) * _TWO_M53


@njit(cache=True, error_model="numpy", inline="always")
def _box_muller(seed, tick: int, pair: int):
    """(radius, angle) of Box-Muller for (seed, tick, pair); pair in 0..7."""
    base = np.uint64(tick) * np.uint64(16) + np.uint64(2 * pair)
    u1 = uniform(seed, base)
    u2 = uniform(seed, base + np.uint64(1))
    return math.sqrt(-2.0 * math.log(u1)), 2.0 * math.pi * u2


@njit(cache=True, error_model="numpy", inline="always")
def normal_pair(seed, tick: int, pair: int):
    """Two independent standard normal deviates for (seed, tick, pair); pair in 0..7."""
    rad, angle = _box_muller(seed, tick, pair)
    return rad * math.cos(angle), rad * math.sin(angle)


@njit(cache=True, error_model="numpy", inline="always")
def normal_first(seed, tick: int, pair: int) -> float:
    """The first deviate of :func:`normal_pair` alone (one sine fewer)."""
    rad, angle = _box_muller(seed, tick, pair)
    return rad * math.cos(angle)


@njit(cache=True, error_model="numpy", inline="always")
def quantize(value: float, resolution: float) -> float:
    """Round to the sensor resolution (no rounding when ``resolution`` is 0)."""
    if resolution <= 0.0:
        return value
    return resolution * math.floor(value / resolution + 0.5)


@njit(cache=True, error_model="numpy", inline="always")
def measure(y, tick: int, seed, gp, meas_x, meas_p, pressure: bool = True) -> None:
    """Update the sensor readings at the start of control tick ``tick`` (in place).

    ``meas_x`` (3,) m: position sensors, sampled every ``G_POS_DECIM`` ticks and held in
    between; ``meas_p`` (3,) Pa: cap-chamber (piston-side) pressure sensors, every tick.
    Cylinder c draws its position noise and its pressure noise from normal pair c.
    ``pressure`` False leaves ``meas_p`` as it is (for loops that read no pressure this
    tick: the built-in controllers only read positions); the positions are the same
    either way, as each reading is a function of (seed, tick, channel) alone.
    """
    decim = int(gp[L.G_POS_DECIM])
    sample_x = tick % decim == 0
    noisy = gp[L.G_POS_NOISE] > 0.0 or gp[L.G_P_NOISE] > 0.0
    for c in range(3):
        b = c * L.N_CYL_STATE
        if pressure:
            n_x, n_p = normal_pair(seed, tick, c) if noisy else (0.0, 0.0)
            meas_p[c] = quantize(y[b + L.S_P_CAP] + gp[L.G_P_NOISE] * n_p, gp[L.G_P_RES])
        elif sample_x:
            n_x = normal_first(seed, tick, c) if noisy else 0.0
        else:
            continue
        if sample_x:
            meas_x[c] = quantize(y[b + L.S_X] + gp[L.G_POS_NOISE] * n_x, gp[L.G_POS_RES])


@njit(cache=True, error_model="numpy", inline="always")
def record(row, y, u, meas_x, meas_p) -> None:
    """Write one sample of the recorded channels (layout.R_*) into ``row`` (N_REC,)."""
    for c in range(3):
        b = c * L.N_CYL_STATE
        row[L.R_X + c] = y[b + L.S_X]
        row[L.R_V + c] = y[b + L.S_V]
        row[L.R_P_CAP + c] = y[b + L.S_P_CAP]
        row[L.R_P_ROD + c] = y[b + L.S_P_ROD]
        row[L.R_SPOOL + c] = y[b + L.S_SPOOL]
        row[L.R_COMMAND + c] = min(1.0, max(-1.0, u[c]))
        row[L.R_X_MEAS + c] = meas_x[c]
        row[L.R_P_MEAS + c] = meas_p[c]
    row[L.R_P_LINE] = y[L.S_P_LINE]
