"""Tracking, step-response and synchronisation metrics (docs/model.md section 11).

Conventions
-----------
* Arrays are time-major: a time vector ``t`` of shape ``(N,)`` (s, strictly increasing)
  and signals of shape ``(N,)`` or ``(N, k)`` (k channels, e.g. the three cylinders).
* Errors are ``e = reference - measured`` and carry the units of the signal (m for
  cylinder positions, rad for angles). Metric names are therefore unit-free where the
  unit is the signal's (``iae``, ``ise``, ``rms``, ``max_abs``, ``steady_state_error``)
  and carry their own unit otherwise (``rise_time_s``, ``settling_time_s``,
  ``overshoot_pct``). ``iae`` is in [signal]·s, ``ise`` in [signal]²·s, ``itae`` in
  [signal]·s².
* Integrals use the trapezoid rule on the sample grid (no interpolation of zero
  crossings, so ``iae`` slightly over-estimates when e changes sign between samples).
* Steps are normalised from the start value ``y0`` to the command ``r`` at the step time
  ``t0``: ``y_n = (y - y0) / (r - y0)``.

  - rise time: first crossing of 10 % to first crossing of 90 % of ``y_n``, each
    linearly interpolated between the two samples around it; ``math.inf`` when a
    crossing never happens within the window;
  - settling time: from ``t0`` until ``|y - r|`` stays below ``settling_band·|r - y0|``
    (2 %) to the end of the window; the entry into the band is interpolated between the
    last sample outside and the next one. If the last sample is outside the band the
    step did **not settle**: ``settled=False`` and ``settling_time_s = math.inf``;
  - overshoot ``100·max(0, max y_n - 1)`` %, undershoot ``100·max(0, -min y_n)`` %
    (initial motion the wrong way), steady-state error ``|r - y(end of window)|``.

Differences from ``control.step_info`` (python-control 0.10)
------------------------------------------------------------
python-control normalises by the final value ``yfinal`` (the last sample unless
``final_output`` is given) and implicitly assumes a step from 0 at ``T[0]``; its rise
and settling times are taken at sample instants (the first sample at/over the
threshold, the first sample after the last one outside the band) instead of
interpolated, its settling time is an absolute time (``T[k]``, not ``T[k] - t0``) and it
is NaN when the response does not settle; its ``Peak`` is ``max |y|``. For a step from
0 at t = 0 with ``final_output=r`` the two agree to within one sample period.

Everything is vectorised numpy; no compiled code.

Example
-------
A first-order step response with time constant 0.1 s (rise time 0.1 ln 9 s):

>>> import numpy as np
>>> from pneuma_gym import metrics
>>> t = np.linspace(0.0, 1.0, 1001)
>>> info = metrics.step_info(t, 1.0 - np.exp(-t / 0.1), 1.0)
>>> round(info.rise_time_s, 4), round(info.settling_time_s, 4), info.settled
(0.2197, 0.3912, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pneuma_gym.errors import unknown_choice

__all__ = [
    "StepInfo",
    "iae",
    "ise",
    "itae",
    "max_abs",
    "pair_errors",
    "rms",
    "segment_steps",
    "signal_metrics",
    "step_info",
    "step_metrics",
    "summarize_steps",
]

#: Cylinder pairs A, B, C of the paper's cooperative controller (0-based).
DEFAULT_PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 0))

#: Valid values of ``y0_from`` in :func:`step_metrics`.
Y0_SOURCES: tuple[str, ...] = ("measured", "demand")

FloatOrArray = np.float64 | NDArray[np.float64]


# --------------------------------------------------------------------------- validation


def _time(t: ArrayLike, name: str = "t") -> NDArray[np.float64]:
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D numeric array of times (s): {exc}") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (N,), got shape {arr.shape}")
    if arr.size < 2:
        raise ValueError(f"{name} needs at least 2 samples, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if not np.all(np.diff(arr) > 0):
        k = int(np.argmax(np.diff(arr) <= 0))
        raise ValueError(
            f"{name} must be strictly increasing; {name}[{k + 1}]={arr[k + 1]!r} <= "
            f"{name}[{k}]={arr[k]!r}"
        )
    return arr


def _signal(
    x: ArrayLike, name: str, n: int | None = None, *, ndims: tuple[int, ...] = (1, 2)
) -> NDArray[np.float64]:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array: {exc}") from None
    if arr.ndim not in ndims:
        shapes = " or ".join("(N,)" if d == 1 else "(N, k)" for d in ndims)
        raise ValueError(f"{name} must have shape {shapes}, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} samples (shape {arr.shape}) but t has {n}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _scalar(x: float, name: str) -> float:
    try:
        val = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {x!r}") from None
    if not math.isfinite(val):
        raise ValueError(f"{name} must be finite, got {val!r}")
    return val


def _trapezoid(t: NDArray[np.float64], f: NDArray[np.float64]) -> FloatOrArray:
    """Trapezoid integral of f (N,) or (N, k) over t (N,) along axis 0."""
    dt = np.diff(t)
    if f.ndim == 2:
        dt = dt[:, None]
    return np.sum(0.5 * (f[1:] + f[:-1]) * dt, axis=0)


# --------------------------------------------------------------------------- integrals


def iae(t: ArrayLike, e: ArrayLike) -> FloatOrArray:
    """Integral of absolute error, ``∫ |e| dt`` (trapezoid on the sample grid).

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s), strictly increasing.
    e : ArrayLike
        Errors, shape ``(N,)`` or ``(N, k)`` (signal units).

    Returns
    -------
    FloatOrArray
        Shape ``()`` or ``(k,)``, in [signal]·s.
    """
    tt = _time(t)
    ee = _signal(e, "e", tt.size)
    return _trapezoid(tt, np.abs(ee))


def ise(t: ArrayLike, e: ArrayLike) -> FloatOrArray:
    """Integral of squared error, ``∫ e² dt`` (trapezoid on the sample grid).

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s), strictly increasing.
    e : ArrayLike
        Errors, shape ``(N,)`` or ``(N, k)`` (signal units).

    Returns
    -------
    FloatOrArray
        Shape ``()`` or ``(k,)``, in [signal]²·s.
    """
    tt = _time(t)
    ee = _signal(e, "e", tt.size)
    return _trapezoid(tt, ee * ee)


def itae(t: ArrayLike, e: ArrayLike, t0: float | None = None) -> FloatOrArray:
    """Integral of time-weighted absolute error, ``∫ (t - t0) |e| dt`` (trapezoid).

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s), strictly increasing.
    e : ArrayLike
        Errors, shape ``(N,)`` or ``(N, k)`` (signal units).
    t0 : float | None
        Time origin of the weight (s); defaults to ``t[0]``. Samples before ``t0``
        get weight 0 (the weight is ``max(t - t0, 0)``).

    Returns
    -------
    FloatOrArray
        Shape ``()`` or ``(k,)``, in [signal]·s².
    """
    tt = _time(t)
    ee = _signal(e, "e", tt.size)
    origin = tt[0] if t0 is None else _scalar(t0, "t0")
    w = np.maximum(tt - origin, 0.0)
    if ee.ndim == 2:
        w = w[:, None]
    return _trapezoid(tt, w * np.abs(ee))


def rms(e: ArrayLike, t: ArrayLike | None = None) -> FloatOrArray:
    """Root-mean-square error.

    Without ``t`` this is the plain sample RMS ``sqrt(mean(e²))``. With ``t`` it is the
    time-weighted RMS ``sqrt(ISE / (t[-1] - t[0]))`` (trapezoid), which is what
    :func:`signal_metrics` reports; on a uniform grid the two differ only by the
    half-weight of the two end samples.

    Parameters
    ----------
    e : ArrayLike
        Errors, shape ``(N,)`` or ``(N, k)`` (signal units).
    t : ArrayLike | None
        Optional times, shape ``(N,)`` (s), strictly increasing.

    Returns
    -------
    FloatOrArray
        Shape ``()`` or ``(k,)``, in signal units.
    """
    if t is None:
        ee = _signal(e, "e")
        return np.sqrt(np.mean(ee * ee, axis=0))
    tt = _time(t)
    ee = _signal(e, "e", tt.size)
    return np.sqrt(_trapezoid(tt, ee * ee) / (tt[-1] - tt[0]))


def max_abs(e: ArrayLike) -> FloatOrArray:
    """Largest absolute error ``max |e|`` over the samples.

    Parameters
    ----------
    e : ArrayLike
        Errors, shape ``(N,)`` or ``(N, k)`` (signal units).

    Returns
    -------
    FloatOrArray
        Shape ``()`` or ``(k,)``, in signal units.
    """
    ee = _signal(e, "e")
    return np.max(np.abs(ee), axis=0)


# --------------------------------------------------------------------------- steps


@dataclass(frozen=True)
class StepInfo:
    """Characteristics of one step response (see the module docstring for definitions).

    Attributes
    ----------
    rise_time_s : float
        10 % → 90 % rise time (s); ``math.inf`` if a crossing is missing.
    settling_time_s : float
        Time from ``step_time_s`` until the response stays inside the
        settling band (s); ``math.inf`` when ``settled`` is False.
    settled : bool
        Whether the response ends (and stays) inside the band.
    overshoot_pct : float
        ``100·max(0, max y_n - 1)`` (%).
    undershoot_pct : float
        ``100·max(0, -min y_n)``, wrong-way initial motion (%).
    steady_state_error : float
        ``|r - y|`` at the last sample of the window (signal units).
    peak : float
        Value of y at the extreme in the step direction (signal units).
    peak_time_s : float
        Time of that extreme after ``step_time_s`` (s).
    step_time_s : float
        Step time ``t0`` (s, absolute).
    start_value : float
        ``y0`` used for normalisation (signal units).
    command : float
        Command ``r`` (signal units).
    """

    rise_time_s: float
    settling_time_s: float
    settled: bool
    overshoot_pct: float
    undershoot_pct: float
    steady_state_error: float
    peak: float
    peak_time_s: float
    step_time_s: float
    start_value: float
    command: float


def _first_crossing(t: NDArray[np.float64], yn: NDArray[np.float64], level: float) -> float:
    """First time yn reaches ``level`` (linear interpolation), or inf."""
    above = yn >= level
    if not above.any():
        return math.inf
    k = int(np.argmax(above))
    if k == 0:
        return float(t[0])
    frac = (level - yn[k - 1]) / (yn[k] - yn[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def step_info(
    t: ArrayLike,
    y: ArrayLike,
    r: float,
    y0: float | None = None,
    t0: float | None = None,
    settling_band: float = 0.02,
    *,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    min_hold_s: float = 0.0,
) -> StepInfo:
    """Step-response characteristics of one step window.

    Only samples with ``t >= t0`` are analysed (the window is ``t0 .. t[-1]``).

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s), strictly increasing.
    y : ArrayLike
        Response, shape ``(N,)`` (signal units).
    r : float
        Command (target value) of the step.
    y0 : float | None
        Start value for normalisation; defaults to ``y[0]``.
    t0 : float | None
        Step time (s); defaults to ``t[0]``. Must leave >= 2 samples in the window.
    settling_band : float
        Half-width of the settling band as a fraction of ``|r - y0|``.
    rise_limits : tuple[float, float]
        Normalised levels of the rise time, default 10 % and 90 %.
    min_hold_s : float
        Minimum time (s) the response must stay in the band before the end
        of the window to count as settled (0 = the python-control convention; use a
        positive value so that an oscillation that happens to be inside the band at
        the last sample is not reported as settled).

    Returns
    -------
    StepInfo
        A :class:`StepInfo`.

    Raises
    ------
    ValueError
        malformed inputs (named), ``r == y0`` (no step to normalise), or
        fewer than 2 samples at/after ``t0``.
    """
    tt = _time(t)
    yy = _signal(y, "y", tt.size, ndims=(1,))
    r = _scalar(r, "r")
    y0 = float(yy[0]) if y0 is None else _scalar(y0, "y0")
    t0 = float(tt[0]) if t0 is None else _scalar(t0, "t0")
    band_frac = _scalar(settling_band, "settling_band")
    if not 0.0 < band_frac < 1.0:
        raise ValueError(f"settling_band must be in (0, 1), got {band_frac}")
    lo, hi = (_scalar(v, "rise_limits") for v in rise_limits)
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits}")
    min_hold_s = _scalar(min_hold_s, "min_hold_s")

    step = r - y0
    if abs(step) <= 1e-12 * max(1.0, abs(r), abs(y0)):
        raise ValueError(f"no step to normalise: command r={r!r} equals start value y0={y0!r}")
    mask = tt >= t0
    if np.count_nonzero(mask) < 2:
        raise ValueError(f"t0={t0!r} leaves fewer than 2 samples in the window (t[-1]={tt[-1]!r})")
    tw, yw = tt[mask], yy[mask]
    yn = (yw - y0) / step

    t_lo = _first_crossing(tw, yn, lo)
    t_hi = _first_crossing(tw, yn, hi)
    rise = t_hi - t_lo if math.isfinite(t_lo) and math.isfinite(t_hi) else math.inf

    band = band_frac * abs(step)
    dev = yw - r
    outside = np.abs(dev) >= band
    if not outside.any():
        t_settle = float(tw[0])
    elif outside[-1]:
        t_settle = math.inf
    else:
        k = int(np.flatnonzero(outside)[-1])
        edge = r + band if dev[k] > 0 else r - band
        frac = (edge - yw[k]) / (yw[k + 1] - yw[k])
        t_settle = float(tw[k] + frac * (tw[k + 1] - tw[k]))
    settled = math.isfinite(t_settle) and (tw[-1] - t_settle) >= min_hold_s
    settling = t_settle - t0 if settled else math.inf

    k_peak = int(np.argmax(yn))
    return StepInfo(
        rise_time_s=float(rise),
        settling_time_s=float(settling),
        settled=bool(settled),
        overshoot_pct=float(100.0 * max(0.0, yn[k_peak] - 1.0)),
        undershoot_pct=float(100.0 * max(0.0, -float(yn.min()))),
        steady_state_error=float(abs(r - yw[-1])),
        peak=float(yw[k_peak]),
        peak_time_s=float(tw[k_peak] - t0),
        step_time_s=t0,
        start_value=y0,
        command=r,
    )


def segment_steps(t: ArrayLike, demand: ArrayLike, atol: float = 1e-9) -> list[tuple[int, int]]:
    """Split a piecewise-constant demand into windows between demand changes.

    A change happens at sample i (i >= 1) when ``|demand[i] - demand[i-1]| > atol`` in any
    channel; sample i is the first sample of the new window (the step time is ``t[i]``).

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s), strictly increasing (validated only).
    demand : ArrayLike
        Demand, shape ``(N,)`` or ``(N, k)`` (signal units).
    atol : float
        Change tolerance (signal units).

    Returns
    -------
    list[tuple[int, int]]
        ``[(i_start, i_end), ...]`` as slice bounds (``t[i_start:i_end]``), covering
        ``0 .. N`` in order; the first window starts at 0 whether or not it begins with
        a change. Meant for square waves and step sequences: a ramp or sine makes every
        sample a change.
    """
    tt = _time(t)
    d = _signal(demand, "demand", tt.size)
    atol = _scalar(atol, "atol")
    jump = np.abs(np.diff(d, axis=0))
    if jump.ndim == 2:
        jump = jump.max(axis=1)
    starts = [0, *(np.flatnonzero(jump > atol) + 1).tolist()]
    ends = [*starts[1:], tt.size]
    return list(zip(starts, ends, strict=True))


def step_metrics(
    t: ArrayLike,
    y: ArrayLike,
    demand: ArrayLike,
    *,
    settling_band: float = 0.02,
    atol: float = 1e-9,
    y0_from: Literal["measured", "demand"] = "measured",
    min_hold_s: float = 0.0,
) -> list[StepInfo]:
    """Step characteristics of every step of a piecewise-constant demand.

    Windows come from :func:`segment_steps`; each window's command is the demand at its
    first sample and its step time is that sample's time. A window is analysed when it
    has >= 2 samples and a step: windows after the first always start at a demand change;
    the first window counts only if ``|demand[0] - y[0]| > atol``; any window whose
    ``|r - y0| <= atol`` is skipped.

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s).
    y : ArrayLike
        Response, shape ``(N,)``.
    demand : ArrayLike
        Demand, shape ``(N,)`` (same units as y).
    settling_band : float
        See :func:`step_info`.
    atol : float
        Change tolerance of :func:`segment_steps` and the minimum step size.
    y0_from : Literal['measured', 'demand']
        ``"measured"``: normalise from ``y`` at the step time (the response
        actually starts there); ``"demand"``: from the previous demand level (the
        nominal step; the first window always uses ``y[0]``).
    min_hold_s : float
        See :func:`step_info`.

    Returns
    -------
    list[StepInfo]
        One :class:`StepInfo` per analysed step, in time order (``step_time_s`` tells
        which window each describes).
    """
    tt = _time(t)
    yy = _signal(y, "y", tt.size, ndims=(1,))
    d = _signal(demand, "demand", tt.size, ndims=(1,))
    if y0_from not in Y0_SOURCES:
        raise ValueError(unknown_choice("y0_from", str(y0_from), Y0_SOURCES))
    out: list[StepInfo] = []
    for a, b in segment_steps(tt, d, atol):
        if b - a < 2:
            continue
        r = float(d[a])
        y0 = float(d[a - 1]) if (y0_from == "demand" and a > 0) else float(yy[a])
        if a == 0 and abs(r - float(yy[0])) <= atol:
            continue
        if abs(r - y0) <= atol:
            continue
        out.append(
            step_info(
                tt[a:b], yy[a:b], r, y0=y0, settling_band=settling_band, min_hold_s=min_hold_s
            )
        )
    return out


_SUMMARY_FIELDS: tuple[str, ...] = (
    "rise_time_s",
    "settling_time_s",
    "overshoot_pct",
    "undershoot_pct",
    "steady_state_error",
)


def summarize_steps(steps: Sequence[StepInfo]) -> dict[str, float]:
    """Worst case (max) and mean of a list of steps.

    Parameters
    ----------
    steps : Sequence[StepInfo]
        Step characteristics, e.g. from :func:`step_metrics`.

    Returns
    -------
    dict[str, float]
        ``{"n_steps", "n_unsettled", "worst_<field>", "mean_<field>"}`` for the fields
        rise_time_s, settling_time_s, overshoot_pct, undershoot_pct,
        steady_state_error. An unsettled step makes the worst and mean settling times
        ``inf``; with no steps every statistic is NaN.
    """
    out: dict[str, float] = {
        "n_steps": float(len(steps)),
        "n_unsettled": float(sum(not s.settled for s in steps)),
    }
    for name in _SUMMARY_FIELDS:
        vals = np.array([getattr(s, name) for s in steps], dtype=float)
        if vals.size == 0:
            out[f"worst_{name}"] = math.nan
            out[f"mean_{name}"] = math.nan
        else:
            out[f"worst_{name}"] = float(vals.max())
            out[f"mean_{name}"] = float(vals.mean()) if np.all(np.isfinite(vals)) else math.inf
    return out


# --------------------------------------------------------------------------- pairs / summary


def pair_errors(
    demand: ArrayLike,
    position: ArrayLike,
    pairs: Sequence[tuple[int, int]] = DEFAULT_PAIRS,
) -> dict[str, NDArray[np.float64]]:
    """Per-pair average and difference errors (the paper's Figs. 8-9).

    For pair (i, j): average error ``(e_i + e_j) / 2`` and difference error
    ``(demand_i - demand_j) - (position_i - position_j) = e_i - e_j`` with
    ``e = demand - position``. (Same as ``cooperative_errors(..., form="difference")``
    for the ring pairs.)

    Parameters
    ----------
    demand : ArrayLike
        Demands, shape ``(N, n)`` (m).
    position : ArrayLike
        Positions, shape ``(N, n)`` (m).
    pairs : Sequence[tuple[int, int]]
        Index pairs, default A=(0, 1), B=(1, 2), C=(2, 0).

    Returns
    -------
    dict[str, NDArray[np.float64]]
        ``{"average": (N, P), "difference": (N, P)}`` in m, P = ``len(pairs)``.
    """
    d = _signal(demand, "demand", ndims=(2,))
    p = _signal(position, "position", ndims=(2,))
    if d.shape != p.shape:
        raise ValueError(f"demand shape {d.shape} and position shape {p.shape} differ")
    n = d.shape[1]
    try:
        idx = np.asarray(pairs, dtype=int)
    except (TypeError, ValueError):
        raise ValueError(f"pairs must be a sequence of (i, j) index pairs, got {pairs!r}") from None
    if idx.ndim != 2 or idx.shape[1] != 2 or idx.shape[0] == 0:
        raise ValueError(f"pairs must be a non-empty sequence of (i, j), got {pairs!r}")
    if np.any(idx < 0) or np.any(idx >= n) or np.any(idx[:, 0] == idx[:, 1]):
        raise ValueError(f"pairs {pairs!r} must hold distinct indices in 0..{n - 1}")
    e = d - p
    ei, ej = e[:, idx[:, 0]], e[:, idx[:, 1]]
    return {"average": 0.5 * (ei + ej), "difference": ei - ej}


def signal_metrics(
    t: ArrayLike,
    reference: ArrayLike,
    measured: ArrayLike,
    *,
    steps: bool = True,
    settling_band: float = 0.02,
    min_hold_s: float = 0.0,
) -> dict[str, float]:
    """Tracking metrics of one signal against its reference.

    Error units are those of the signal (e.g. m for a cylinder, rad for an angle).

    Parameters
    ----------
    t : ArrayLike
        Times, shape ``(N,)`` (s).
    reference : ArrayLike
        Reference, shape ``(N,)``.
    measured : ArrayLike
        Measured signal, shape ``(N,)``.
    steps : bool
        Compute step metrics over the windows of :func:`segment_steps` (only
        meaningful for piecewise-constant references; with False the step keys are
        NaN).
    settling_band, min_hold_s : float
        See :func:`step_info`.

    Returns
    -------
    dict[str, float]
        ``iae``, ``ise``, ``itae`` (from ``t[0]``), ``rms`` (time-weighted), ``max_abs``,
        ``steady_state_error`` (``|e|`` at the last sample), ``n_steps``,
        ``n_unsettled`` and the worst case over steps of ``rise_time_s``,
        ``settling_time_s`` (``inf`` if any step did not settle) and ``overshoot_pct``
        (NaN when there are no steps).
    """
    tt = _time(t)
    ref = _signal(reference, "reference", tt.size, ndims=(1,))
    meas = _signal(measured, "measured", tt.size, ndims=(1,))
    e = ref - meas
    out: dict[str, float] = {
        "iae": float(iae(tt, e)),
        "ise": float(ise(tt, e)),
        "itae": float(itae(tt, e)),
        "rms": float(rms(e, tt)),
        "max_abs": float(max_abs(e)),
        "steady_state_error": float(abs(e[-1])),
    }
    infos = (
        step_metrics(tt, meas, ref, settling_band=settling_band, min_hold_s=min_hold_s)
        if steps
        else []
    )
    summary = summarize_steps(infos)
    out["n_steps"] = summary["n_steps"]
    out["n_unsettled"] = summary["n_unsettled"]
    for name in ("rise_time_s", "settling_time_s", "overshoot_pct"):
        out[name] = summary[f"worst_{name}"]
    return out
