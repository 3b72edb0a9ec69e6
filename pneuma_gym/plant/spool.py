"""Exact integration of the valve spool, a linear second-order system.

s'' = w^2 (u - s) - 2 z w s' with the command u held over a control tick has the closed-form
solution z(t) = Phi(t) z(0) for z = (s - u, s'). The Runge-Kutta steps use it for the spool
states at every stage instead of integrating them: the spool (~100 Hz, w dt ~ 0.6 at 1 ms)
is the fastest smooth state of the model, and integrating it exactly removes the largest
truncation error of a 1 ms step while costing nothing per stage (the transition matrices of
the usual step lengths are cached).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.plant import layout as L

#: Cache layout: 2 slots, each [h, then per cylinder and per stage j (0..3) Phi11, Phi12,
#: Phi21, Phi22] -- stage j < 3 at time A[method, j + 1] h, j = 3 at the end of the step.
SLOT_SIZE = 1 + 3 * 4 * 4
CACHE_SIZE = 2 * SLOT_SIZE


@njit(cache=True, error_model="numpy")
def make_cache():
    """An empty spool transition cache (CACHE_SIZE,)."""
    cache = np.zeros(CACHE_SIZE)
    cache[0] = -1.0
    cache[SLOT_SIZE] = -1.0
    return cache


@njit(cache=True, error_model="numpy", _nrt=False)
def transition(omega: float, zeta: float, tau: float):
    """Phi(tau) of z'' + 2 zeta omega z' + omega^2 z = 0: (p11, p12, p21, p22)."""
    if tau == 0.0:
        return 1.0, 0.0, 0.0, 1.0
    if abs(zeta - 1.0) < 1e-9:
        e = math.exp(-omega * tau)
        return (e * (1.0 + omega * tau), e * tau, -e * omega * omega * tau,
                e * (1.0 - omega * tau))
    if zeta < 1.0:
        wd = omega * math.sqrt(1.0 - zeta * zeta)
        e = math.exp(-zeta * omega * tau)
        c = math.cos(wd * tau)
        s = math.sin(wd * tau)
        k = zeta * omega / wd
        return (e * (c + k * s), e * s / wd, -e * omega * omega / wd * s, e * (c - k * s))
    q = omega * math.sqrt(zeta * zeta - 1.0)
    r1 = -zeta * omega + q
    r2 = -zeta * omega - q
    e1 = math.exp(r1 * tau)
    e2 = math.exp(r2 * tau)
    d = r1 - r2
    return ((r1 * e2 - r2 * e1) / d, (e1 - e2) / d, r1 * r2 * (e2 - e1) / d,
            (r1 * e1 - r2 * e2) / d)


@njit(cache=True, error_model="numpy", inline="always")
def coefficients(cache, cp, h: float, stage_times) -> int:
    """Offset in ``cache`` of the transition matrices for step length ``h`` (s).

    Slot 0 keeps the first step length seen (the regular physics step); slot 1 serves the
    others (event-split and refined steps). ``stage_times`` (4,) are the stage time
    fractions of the method (entry 0 unused); the end of the step is fraction 1.
    """
    slot = 0 if (cache[0] == h or cache[0] < 0.0) else 1
    off = slot * SLOT_SIZE
    if cache[off] != h:
        cache[off] = h
        for c in range(3):
            om = cp[c, L.C_SPOOL_OMEGA]
            ze = cp[c, L.C_SPOOL_ZETA]
            for j in range(4):
                frac = stage_times[j + 1] if j < 3 else 1.0
                p11, p12, p21, p22 = transition(om, ze, frac * h)
                base = off + 1 + (c * 4 + j) * 4
                cache[base] = p11
                cache[base + 1] = p12
                cache[base + 2] = p21
                cache[base + 3] = p22
    return off


@njit(cache=True, error_model="numpy", inline="always")
def set_exact(dst, y0, u, cache, off: int, j: int) -> None:
    """Write into ``dst`` the spool states at stage ``j`` from the step start ``y0``."""
    for c in range(3):
        b = c * L.N_CYL_STATE
        z0 = y0[b + L.S_SPOOL] - u[c]
        zd0 = y0[b + L.S_SPOOL_RATE]
        base = off + 1 + (c * 4 + j) * 4
        dst[b + L.S_SPOOL] = u[c] + cache[base] * z0 + cache[base + 1] * zd0
        dst[b + L.S_SPOOL_RATE] = cache[base + 2] * z0 + cache[base + 3] * zd0


@njit(cache=True, error_model="numpy", _nrt=False)
def _crossing_time(omega: float, zeta: float, z0: float, zd0: float, u: float, level: float,
                   h: float, g0: float, g1: float) -> float:
    """Time in (0, h) s at which the exact spool solution from (u + z0, zd0) reaches
    ``level``, given g0 = s(0) - level and g1 = s(h) - level of opposite signs.

    Safeguarded Newton (regula falsi start, bisection whenever Newton leaves the bracket),
    to 1e-13 h.
    """
    lo, hi = 0.0, h
    t = h * g0 / (g0 - g1)
    for _ in range(12):
        p11, p12, p21, p22 = transition(omega, zeta, t)
        g = u + p11 * z0 + p12 * zd0 - level
        if g == 0.0:
            return t
        if (g > 0.0) == (g0 > 0.0):
            lo = t
        else:
            hi = t
        d = p21 * z0 + p22 * zd0
        t_new = t - g / d if d != 0.0 else 0.5 * (lo + hi)
        if not lo < t_new < hi:
            t_new = 0.5 * (lo + hi)
        if abs(t_new - t) < 1e-13 * h:
            return t_new
        t = t_new
    return t


#: A spool closer than this to a corner of its edge map at the start of a segment is
#: taken as on it (the segment before ended there), so the same crossing is not found twice.
KINK_TOLERANCE = 1e-12


@njit(cache=True, error_model="numpy", inline="always")
def first_kink(y, u, cp, cache, off: int, h: float) -> float:
    """Earliest time (s) in (0, h) at which a spool crosses a corner of the edge map, or h.

    The metering areas are piecewise linear in the spool position: an edge closes at
    s + null = -+underlap and opens fully at s + null = +-1. A corner inside a Runge-Kutta
    step makes the flows non-smooth in time and the step only first order (one 1 ms
    step across the closing edge of a valve leaving its centre was off by 4 Pa, against
    0.1 Pa for two 0.5 ms steps); ending the step at the corner restores the method's
    order. ``off`` is the cache offset of the transition matrices for step length ``h``
    (:func:`coefficients`): the end-of-step spool positions come from it, so a step with
    no crossing costs a few multiplications. A double crossing within one step (a turning
    point just beyond a corner) is not detected.
    """
    best = h
    for c in range(3):
        b = c * L.N_CYL_STATE
        s0 = y[b + L.S_SPOOL]
        z0 = s0 - u[c]
        zd0 = y[b + L.S_SPOOL_RATE]
        base = off + 1 + (c * 4 + 3) * 4
        s1 = u[c] + cache[base] * z0 + cache[base + 1] * zd0
        null = cp[c, L.C_NULL_OFFSET]
        w = cp[c, L.C_UNDERLAP]
        for k in range(4):
            if k == 0:
                level = -w - null
            elif k == 1:
                level = w - null
            elif k == 2:
                level = 1.0 - null
            else:
                level = -1.0 - null
            g0 = s0 - level
            g1 = s1 - level
            if g0 * g1 < 0.0 and abs(g0) > KINK_TOLERANCE:
                t = _crossing_time(cp[c, L.C_SPOOL_OMEGA], cp[c, L.C_SPOOL_ZETA], z0, zd0,
                                   u[c], level, h, g0, g1)
                best = min(best, t)
    return best
