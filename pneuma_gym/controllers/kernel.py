"""Compiled PID (Eq. 25) and cooperative (Fig. 4) controllers, run inside the rollout loop.

Both read a packed configuration vector ``cfg`` (layout below, built by
:mod:`pneuma_gym.controllers.config`) and keep their memory in a state vector ``cs``.
Inputs per control tick: demands ``r`` (3,) and measured positions ``y`` (3,), metres;
output: valve commands ``u`` (3,) in [-1, 1].

PID, per cylinder: u = Kp e + Ki int(e) + Kd d/dt, with
* a first-order derivative filter, time constant ``deriv_filter_s``;
* derivative on the measurement (-y) instead of the error, optionally (no kick at steps);
* anti-windup by conditional integration: the integral does not grow while the output is
  saturated in the direction of the error;
* output limited to the valve range [-1, 1].

Cooperative, per pair (i, j) in A = (1, 2), B = (2, 3), C = (3, 1): an average loop
e_a = (r_i + r_j)/2 - (y_i + y_j)/2 -> PI_a -> u_a and a difference loop
e_d = (r_i - r_j) - (y_i - y_j) -> PI_d -> u_d. The paper leaves the "numerical
operations" that combine the pair outputs open; two rules are offered:
* ``mean`` (default): the inverse of the average/difference transform: pair (i, j) asks
  u_a + u_d/2 of cylinder i and u_a - u_d/2 of cylinder j; each cylinder takes the mean of
  its two requests. Equal errors reduce it to an ordinary PI per cylinder.
* ``pinv``: the least-squares solution u = T6^+ [u_a; u_d] of the six pair relations
  (T6 = the rows a12, a23, a31, e12, e23, e31 of the paper's selection matrix, Eq. 23).
Difference signal: ``difference`` (Fig. 4) or ``ratio`` (Eq. 19 with positions from the
retracted end, x + offset, scaled back to metres by the mean of the pair's demands, so
the gains mean the same in both forms). Anti-windup by conditional integration, per loop:
an average (difference) integrator holds while a cylinder it drives is saturated in the
direction its error pushes that cylinder.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)

# --- configuration vector ---------------------------------------------------------------
K_KIND = 0             # 0: none (commands from the feed-forward table), 1: PID, 2: cooperative
K_DT = 1               # control period, s
K_DFILT = 2            # PID derivative filter time constant, s
K_D_ON_MEAS = 3        # 1: derivative on measurement
K_ANTIWINDUP = 4       # 1: conditional integration
K_COMBINE = 5          # cooperative combination: 0 mean, 1 pinv
K_DIFF_FORM = 6        # 0 difference, 1 ratio
K_OFFSET = 7           # ratio form: offset from the retracted end, m
K_GAINS = 8            # 12 gains from here (see gains.GainLayout.expand)
N_CFG = K_GAINS + 12

KIND_NONE = 0
KIND_PID = 1
KIND_COOPERATIVE = 2

# --- controller state -------------------------------------------------------------------
CS_INTEG = 0           # 3 integrals (PID) / average-loop integrals (cooperative), command units
CS_INTEG_D = 3         # cooperative difference-loop integrals
CS_DFILT = 6           # PID filtered derivatives
CS_PREV = 9            # PID previous derivative signal
CS_STARTED = 12        # 0 before the first tick
CS_SCRATCH = 13        # 18 values of per-tick scratch (no allocation in the loop)
CS_U_PREV = CS_SCRATCH + 18  # last applied commands (kept across continued rollouts)
N_CS = CS_U_PREV + 3

_PAIR_I = np.array([0, 1, 2])
_PAIR_J = np.array([1, 2, 0])


def _pair_pinv() -> np.ndarray:
    t6 = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5],
                   [1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [-1.0, 0.0, 1.0]])
    return np.linalg.pinv(t6)


_PINV = _pair_pinv()  # (3, 6)


@njit(cache=True, error_model="numpy", _nrt=False)
def _clip(u: float) -> float:
    return min(1.0, max(-1.0, u))


@njit(cache=True, error_model="numpy", _nrt=False)
def _pushes(u: float, e: float) -> bool:
    """True when command ``u`` is saturated in the direction error ``e`` drives it."""
    return (u > 1.0 and e > 0.0) or (u < -1.0 and e < 0.0)


@njit(cache=True, error_model="numpy", _nrt=False)
def pid_step(cfg, cs, r, y, u) -> None:
    """One PID update for the three cylinders (in place on ``cs`` and ``u``)."""
    dt = cfg[K_DT]
    tau = cfg[K_DFILT]
    a = dt / (tau + dt) if tau > 0.0 else 1.0
    started = cs[CS_STARTED] > 0.0
    for i in range(3):
        kp = cfg[K_GAINS + i]
        ki = cfg[K_GAINS + 3 + i]
        kd = cfg[K_GAINS + 6 + i]
        e = r[i] - y[i]
        sig = -y[i] if cfg[K_D_ON_MEAS] > 0.0 else e
        if not started:
            cs[CS_PREV + i] = sig
        raw = (sig - cs[CS_PREV + i]) / dt
        cs[CS_PREV + i] = sig
        cs[CS_DFILT + i] += a * (raw - cs[CS_DFILT + i])
        integ = cs[CS_INTEG + i] + ki * e * dt
        v = kp * e + integ + kd * cs[CS_DFILT + i]
        if cfg[K_ANTIWINDUP] > 0.0 and ((v > 1.0 and e > 0.0) or (v < -1.0 and e < 0.0)):
            integ = cs[CS_INTEG + i]  # hold the integral while saturated
            v = kp * e + integ + kd * cs[CS_DFILT + i]
        cs[CS_INTEG + i] = integ
        u[i] = _clip(v)
    cs[CS_STARTED] = 1.0


@njit(cache=True, error_model="numpy", _nrt=False)
def pair_errors(cfg, r, y, p: int):
    """(e_a, e_d) of pair ``p`` (0 = A, 1 = B, 2 = C), metres."""
    i = _PAIR_I[p]
    j = _PAIR_J[p]
    e_a = 0.5 * ((r[i] + r[j]) - (y[i] + y[j]))
    if cfg[K_DIFF_FORM] == 0.0:
        e_d = (r[i] - r[j]) - (y[i] - y[j])
    else:
        o = cfg[K_OFFSET]
        ri = r[i] + o
        rj = r[j] + o
        e_d = 0.5 * (ri + rj) * ((y[j] + o) / rj - (y[i] + o) / ri)
    return e_a, e_d


@njit(cache=True, error_model="numpy", _nrt=False)
def _combine(cfg, ua, ud, u) -> None:
    if cfg[K_COMBINE] == 0.0:
        for c in range(3):
            u[c] = 0.0
        for p in range(3):
            u[_PAIR_I[p]] += 0.5 * (ua[p] + 0.5 * ud[p])
            u[_PAIR_J[p]] += 0.5 * (ua[p] - 0.5 * ud[p])
    else:
        for c in range(3):
            s = 0.0
            for p in range(3):
                s += _PINV[c, p] * ua[p] + _PINV[c, 3 + p] * ud[p]
            u[c] = s


@njit(cache=True, error_model="numpy", _nrt=False)
def cooperative_step(cfg, cs, r, y, u) -> None:
    """One cooperative update (three pair controllers, combined) in place."""
    dt = cfg[K_DT]
    b = CS_SCRATCH
    ua = cs[b : b + 3]
    ud = cs[b + 3 : b + 6]
    ia = cs[b + 6 : b + 9]
    idd = cs[b + 9 : b + 12]
    ea = cs[b + 12 : b + 15]
    ed = cs[b + 15 : b + 18]
    for p in range(3):
        g = K_GAINS + 4 * p
        e_a, e_d = pair_errors(cfg, r, y, p)
        ea[p] = e_a
        ed[p] = e_d
        ia[p] = cs[CS_INTEG + p] + cfg[g + 1] * e_a * dt
        idd[p] = cs[CS_INTEG_D + p] + cfg[g + 3] * e_d * dt
        ua[p] = cfg[g] * e_a + ia[p]
        ud[p] = cfg[g + 2] * e_d + idd[p]
    _combine(cfg, ua, ud, u)
    if cfg[K_ANTIWINDUP] > 0.0:
        # conditional integration, per loop and direction (as the PID): an integrator holds
        # while a cylinder it drives is saturated in the direction its error pushes it
        held = False
        for p in range(3):
            ui = u[_PAIR_I[p]]
            uj = u[_PAIR_J[p]]
            g = K_GAINS + 4 * p
            if _pushes(ui, ea[p]) or _pushes(uj, ea[p]):
                ia[p] = cs[CS_INTEG + p]
                ua[p] = cfg[g] * ea[p] + ia[p]
                held = True
            if _pushes(ui, ed[p]) or _pushes(uj, -ed[p]):
                idd[p] = cs[CS_INTEG_D + p]
                ud[p] = cfg[g + 2] * ed[p] + idd[p]
                held = True
        if held:
            _combine(cfg, ua, ud, u)
    for p in range(3):
        cs[CS_INTEG + p] = ia[p]
        cs[CS_INTEG_D + p] = idd[p]
    for c in range(3):
        u[c] = _clip(u[c])
    cs[CS_STARTED] = 1.0


@njit(cache=True, error_model="numpy", _nrt=False)
def controller_step(cfg, cs, r, y, u) -> None:
    """Dispatch on ``cfg[K_KIND]``; KIND_NONE leaves ``u`` as it is (feed-forward)."""
    kind = cfg[K_KIND]
    if kind == KIND_PID:
        pid_step(cfg, cs, r, y, u)
    elif kind == KIND_COOPERATIVE:
        cooperative_step(cfg, cs, r, y, u)
