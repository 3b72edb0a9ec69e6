"""Right-hand side of the platform ODE and the hybrid contact modes (stick, end stops).

Per cylinder (absolute pressures, x = 0 at mid-stroke, + = rod extends, up):

* motion (Eq. 12 plus weight, stops and a mass matrix for the optional plate):
  M a = p_d A_d - p_u A_u - p_atm A_r - W - c v - F_coulomb(v) + lambda
* volumes: V_d = V_0d + A_d (L/2 + x), V_u = V_0u + A_u (L/2 - x)
* chambers (Richer & Hurmuzlu 2000): dp/dt = (R T / V)(a_in m_in - a_out m_out) - a p dV/dt / V
* spool: s'' = w^2 (u - s) - 2 z w s'   (second order, ~100 Hz)
* optional supply line (isothermal volume V_s fed through the regulator orifice):
  dp_s/dt = (R T / V_s)(m_feed - sum of the valves' supply draws)

``lambda`` are the constraint forces of the legs that are *held*: stuck by static friction
(|lambda| <= F_s) or resting on an end stop (lambda pushing away from the stop). Held legs
have v = a = 0 exactly, so a stuck piston really sticks instead of chattering; the mode
logic in :func:`update_modes` runs at the end of every physics step (an event-free
time-stepping scheme in the spirit of Karnopp's model).
"""

from __future__ import annotations

import math

from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.plant import layout as L
from pneuma_gym.plant.valve import edge_opening, signed_flow


@njit(cache=True, error_model="numpy", inline="always")
def _weighted(q: float, alpha_in: float, alpha_out: float) -> float:
    """Signed mass flow into a chamber times its charging/discharging exponent."""
    return alpha_in * q if q > 0.0 else alpha_out * q


@njit(cache=True, error_model="numpy", inline="always")
def applied_force(y, c: int, cp) -> float:
    """Force on leg ``c`` (N, + up) from pressures, weight and viscous friction.

    Coulomb/static friction and constraint forces are not included.
    """
    b = c * L.N_CYL_STATE
    return (
        y[b + L.S_P_CAP] * cp[c, L.C_AREA_CAP]
        - y[b + L.S_P_ROD] * cp[c, L.C_AREA_ROD_SIDE]
        - cp[c, L.C_P_ATM_FORCE]
        - cp[c, L.C_WEIGHT]
        - cp[c, L.C_VISCOUS] * y[b + L.S_V]
    )


@njit(cache=True, error_model="numpy", inline="always")
def is_held(m: int) -> bool:
    """True for the modes in which a leg does not move (stuck or on a stop)."""
    return m == L.MODE_STUCK or m == L.MODE_UPPER_STOP or m == L.MODE_LOWER_STOP


@njit(cache=True, error_model="numpy", inline="always")
def any_held(mode) -> bool:
    """True when at least one leg is held (constraint forces are then needed)."""
    return is_held(mode[0]) or is_held(mode[1]) or is_held(mode[2])


@njit(cache=True, error_model="numpy", inline="always")
def friction_magnitude(v: float, cp, c: int) -> float:
    """Coulomb + Stribeck friction magnitude (N): F_c + (F_s - F_c) exp(-(v/v_s)^2)."""
    z = v / cp[c, L.C_STRIBECK_V]
    fc = cp[c, L.C_COULOMB]
    return fc + (cp[c, L.C_STATIC] - fc) * math.exp(-z * z)


@njit(cache=True, error_model="numpy", inline="always")
def leg_force(y, mode, c: int, cp) -> float:
    """Force on leg ``c`` (N) except the constraint force: applied force plus sliding
    friction, whose direction is that of the mode (frozen within a step, so the
    right-hand side stays smooth and a velocity reversal is a located event)."""
    f = applied_force(y, c, cp)
    m = mode[c]
    if m == L.MODE_SLIDING_UP:
        f -= friction_magnitude(y[c * L.N_CYL_STATE + L.S_V], cp, c)
    elif m == L.MODE_SLIDING_DOWN:
        f += friction_magnitude(y[c * L.N_CYL_STATE + L.S_V], cp, c)
    return f


@njit(cache=True, error_model="numpy", inline="always")
def solve_accelerations(force, mode, mass, coupled: bool, acc, lam, work) -> None:
    """Solve M a = F + lambda with a_i = 0 on held legs and lambda_i = 0 on sliding ones.

    ``force`` (3,) N, ``mode`` (3,) int, ``mass`` (3, 3) kg; writes ``acc`` (3,) m/s^2 and
    ``lam`` (3,) N. ``work`` is a (3, 4) scratch array. Without a plate (``coupled`` False)
    the mass matrix is diagonal and the solve is trivial.
    """
    if not coupled:
        for i in range(3):
            if is_held(mode[i]):
                acc[i] = 0.0
                lam[i] = -force[i]
            else:
                acc[i] = force[i] / mass[i, i]
                lam[i] = 0.0
        return
    # reduced system: rows of held legs become a_i = 0
    for i in range(3):
        held_i = is_held(mode[i])
        for j in range(3):
            if held_i:
                work[i, j] = 1.0 if i == j else 0.0
            else:
                work[i, j] = 0.0 if is_held(mode[j]) else mass[i, j]
        work[i, 3] = 0.0 if held_i else force[i]
    # Gaussian elimination, 3x3, the matrix is symmetric positive definite on its free block
    for k in range(3):
        piv = work[k, k]
        for j in range(k, 4):
            work[k, j] /= piv
        for i in range(3):
            if i != k:
                f = work[i, k]
                if f != 0.0:
                    for j in range(k, 4):
                        work[i, j] -= f * work[k, j]
    for i in range(3):
        acc[i] = work[i, 3]
    for i in range(3):
        if not is_held(mode[i]):
            lam[i] = 0.0
        else:
            s = 0.0
            for j in range(3):
                s += mass[i, j] * acc[j]
            lam[i] = s - force[i]


@njit(cache=True, error_model="numpy", inline="always")
def rhs(y, mode, u, cp, gp, mass, coupled: bool, dydt, force, acc, lam, work) -> None:
    """Time derivative of the packed state ``y`` (N_STATE,) for valve commands ``u`` (3,).

    Modes are frozen over a call; ``force``, ``acc``, ``lam`` (3,) and ``work`` (3, 4) are
    scratch arrays.
    """
    p_atm = gp[L.G_P_ATM]
    rt = gp[L.G_R] * gp[L.G_T]
    a_in = gp[L.G_ALPHA_IN]
    a_out = gp[L.G_ALPHA_OUT]
    a_vol = gp[L.G_ALPHA_VOL]
    line = gp[L.G_LINE_VOLUME] > 0.0
    p_sup = y[L.S_P_LINE] if line else gp[L.G_P_SUPPLY]
    draw = 0.0
    for c in range(3):
        b = c * L.N_CYL_STATE
        x = y[b + L.S_X]
        v = y[b + L.S_V]
        pd = y[b + L.S_P_CAP]
        pu = y[b + L.S_P_ROD]
        s = y[b + L.S_SPOOL]
        sd = y[b + L.S_SPOOL_RATE]
        se = s + cp[c, L.C_NULL_OFFSET]
        amax = cp[c, L.C_VALVE_AREA]
        w = cp[c, L.C_UNDERLAP]
        a_pos = amax * edge_opening(se, w)   # P->A (supply->cap) and B->R (rod->exhaust)
        a_neg = amax * edge_opening(-se, w)  # P->B (supply->rod) and A->R (cap->exhaust)
        m_pa = signed_flow(p_sup, pd, a_pos, gp)
        m_ar = signed_flow(pd, p_atm, a_neg, gp)
        m_pb = signed_flow(p_sup, pu, a_neg, gp)
        m_br = signed_flow(pu, p_atm, a_pos, gp)
        draw += m_pa + m_pb
        ad = cp[c, L.C_AREA_CAP]
        au = cp[c, L.C_AREA_ROD_SIDE]
        hs = cp[c, L.C_HALF_STROKE]
        inv_vd = 1.0 / (cp[c, L.C_V0_CAP] + ad * (hs + x))
        inv_vu = 1.0 / (cp[c, L.C_V0_ROD] + au * (hs - x))
        wd = _weighted(m_pa, a_in, a_out) + _weighted(-m_ar, a_in, a_out)
        wu = _weighted(m_pb, a_in, a_out) + _weighted(-m_br, a_in, a_out)
        dydt[b + L.S_X] = v
        dydt[b + L.S_P_CAP] = (rt * wd - a_vol * pd * ad * v) * inv_vd
        dydt[b + L.S_P_ROD] = (rt * wu + a_vol * pu * au * v) * inv_vu
        om = cp[c, L.C_SPOOL_OMEGA]
        dydt[b + L.S_SPOOL] = sd
        dydt[b + L.S_SPOOL_RATE] = om * om * (u[c] - s) - 2.0 * cp[c, L.C_SPOOL_ZETA] * om * sd
        dydt[b + L.S_MASS_IN_CAP] = m_pa - m_ar
        dydt[b + L.S_MASS_IN_ROD] = m_pb - m_br
        force[c] = leg_force(y, mode, c, cp)
    solve_accelerations(force, mode, mass, coupled, acc, lam, work)
    for c in range(3):
        dydt[c * L.N_CYL_STATE + L.S_V] = acc[c]
    if line:
        m_feed = signed_flow(gp[L.G_P_SUPPLY], p_sup, gp[L.G_FEED_AREA], gp)
        dydt[L.S_P_LINE] = rt * (m_feed - draw) / gp[L.G_LINE_VOLUME]
    else:
        dydt[L.S_P_LINE] = 0.0


EVENT_NONE = 0
EVENT_STICK = 1         # a sliding leg's velocity reaches zero
EVENT_UPPER_STOP = 2    # a sliding leg reaches +stroke/2
EVENT_LOWER_STOP = 3    # a sliding leg reaches -stroke/2
EVENT_RELEASE = 4       # a held leg's constraint force reaches its limit


@njit(cache=True, error_model="numpy", inline="always")
def constraint_forces(y, mode, cp, mass, coupled: bool, force, acc, lam, work) -> None:
    """Constraint forces ``lam`` (3,) N of the held legs at state ``y`` (modes frozen)."""
    if not coupled:  # diagonal mass matrix: a held leg's constraint balances its own forces
        for c in range(3):
            lam[c] = -applied_force(y, c, cp) if is_held(mode[c]) else 0.0
        return
    for c in range(3):
        force[c] = leg_force(y, mode, c, cp)
    solve_accelerations(force, mode, mass, coupled, acc, lam, work)


@njit(cache=True, error_model="numpy", inline="always")
def _release_excess(m: int, lam: float, fs: float) -> float:
    """How far a held leg's constraint force is beyond what holds it (> 0: released)."""
    if m == L.MODE_STUCK:
        return abs(lam) - fs
    if m == L.MODE_UPPER_STOP:
        return lam  # the stop can only push down
    return -lam  # lower stop: can only push up


@njit(cache=True, error_model="numpy", inline="always")
def find_event(y0, y1, mode, lam0, lam1, cp):
    """Earliest mode event in a step from ``y0`` to ``y1``, located by linear interpolation.

    Returns (theta, leg, kind): the fraction of the step (0..1) at which it happens, the
    leg and an EVENT_* code; kind is EVENT_NONE when nothing happens.
    """
    theta = 2.0
    leg = -1
    kind = EVENT_NONE
    for c in range(3):
        b = c * L.N_CYL_STATE
        m = mode[c]
        th = 2.0
        k = EVENT_NONE
        if not is_held(m):
            hs = cp[c, L.C_HALF_STROKE]
            x0 = y0[b + L.S_X]
            x1 = y1[b + L.S_X]
            d = 1.0 if m == L.MODE_SLIDING_UP else -1.0
            v0 = d * y0[b + L.S_V]  # speed along the sliding direction
            v1 = d * y1[b + L.S_V]
            if x1 >= hs and x1 > x0:
                th, k = (hs - x0) / (x1 - x0), EVENT_UPPER_STOP
            elif x1 <= -hs and x1 < x0:
                th, k = (-hs - x0) / (x1 - x0), EVENT_LOWER_STOP
            if v1 < 0.0 or (v1 == 0.0 and v0 > 0.0):
                tv = v0 / (v0 - v1) if v0 > 0.0 else 0.0
                if tv < th:
                    th, k = tv, EVENT_STICK
        else:
            fs = cp[c, L.C_STATIC]
            e0 = _release_excess(m, lam0[c], fs)
            e1 = _release_excess(m, lam1[c], fs)
            if e1 > 0.0:
                th = -e0 / (e1 - e0) if e0 < 0.0 else 0.0
                k = EVENT_RELEASE
        if k != EVENT_NONE and th < theta:
            theta, leg, kind = max(0.0, min(1.0, th)), c, k
    return theta, leg, kind


@njit(cache=True, error_model="numpy", _nrt=False)
def _event_function(y, f, c: int, kind: int, m: int, lam: float, cp):
    """Value and time derivative of the function whose zero is the event (see
    :func:`refine_event`); ``f`` is the state derivative at ``y``."""
    b = c * L.N_CYL_STATE
    if kind == EVENT_STICK:
        d = 1.0 if m == L.MODE_SLIDING_UP else -1.0
        return d * y[b + L.S_V], d * f[b + L.S_V]
    if kind == EVENT_UPPER_STOP:
        return y[b + L.S_X] - cp[c, L.C_HALF_STROKE], y[b + L.S_V]
    if kind == EVENT_LOWER_STOP:
        return -cp[c, L.C_HALF_STROKE] - y[b + L.S_X], -y[b + L.S_V]
    # release of a held leg: lam = -(applied force) without a plate; its rate follows the
    # pressure rates (the plate's coupling terms are neglected in this refinement only)
    dlam = -(f[b + L.S_P_CAP] * cp[c, L.C_AREA_CAP]
             - f[b + L.S_P_ROD] * cp[c, L.C_AREA_ROD_SIDE])
    if m == L.MODE_STUCK:
        sg = 1.0 if lam >= 0.0 else -1.0
        return abs(lam) - cp[c, L.C_STATIC], sg * dlam
    if m == L.MODE_UPPER_STOP:
        return lam, dlam
    return -lam, -dlam


@njit(cache=True, error_model="numpy", _nrt=False)
def refine_event(theta: float, leg: int, kind: int, mode, y0, f0, lam0, y1, f1, lam1,
                 dt: float, cp) -> float:
    """Refine a linearly located event time with a cubic Hermite model of the event
    function over the step (values and derivatives at both ends), by Newton iterations.

    Locating breakaway and stops to O(dt^4) instead of O(dt^2) matters: an error dt_e in
    the breakaway time shifts the whole following motion, by v * dt_e in position.
    """
    m = mode[leg]
    g0, d0 = _event_function(y0, f0, leg, kind, m, lam0[leg], cp)
    g1, d1 = _event_function(y1, f1, leg, kind, m, lam1[leg], cp)
    d0 *= dt
    d1 *= dt
    th = theta
    for _ in range(6):
        t2 = th * th
        t3 = t2 * th
        h = ((2 * t3 - 3 * t2 + 1) * g0 + (t3 - 2 * t2 + th) * d0
             + (-2 * t3 + 3 * t2) * g1 + (t3 - t2) * d1)
        dh = ((6 * t2 - 6 * th) * g0 + (3 * t2 - 4 * th + 1) * d0
              + (-6 * t2 + 6 * th) * g1 + (3 * t2 - 2 * th) * d1)
        if dh == 0.0:
            return theta
        th_new = th - h / dh
        if not 0.0 <= th_new <= 1.0:
            return theta  # the cubic model disagrees: keep the linear estimate
        if abs(th_new - th) < 1e-12:
            return th_new
        th = th_new
    return th


@njit(cache=True, error_model="numpy", _nrt=False)
def settle_held_leg(leg: int, y, mode, cp, mass, coupled: bool, force, acc, lam,
                    work) -> None:
    """Give a leg at rest the mode its forces allow: held by its stop or by static
    friction, or sliding in the direction of the net force (in place)."""
    b = leg * L.N_CYL_STATE
    hs = cp[leg, L.C_HALF_STROKE]
    fs = cp[leg, L.C_STATIC]
    x = y[b + L.S_X]
    at_upper = x >= hs
    at_lower = x <= -hs
    mode[leg] = L.MODE_STUCK
    constraint_forces(y, mode, cp, mass, coupled, force, acc, lam, work)
    push = -lam[leg]  # net force the holder must resist, + up
    if at_upper and push >= 0.0:
        mode[leg] = L.MODE_UPPER_STOP
    elif at_lower and push <= 0.0:
        mode[leg] = L.MODE_LOWER_STOP
    elif push > fs:
        mode[leg] = L.MODE_SLIDING_UP
    elif push < -fs:
        mode[leg] = L.MODE_SLIDING_DOWN


@njit(cache=True, error_model="numpy", _nrt=False)
def apply_event(y, mode, leg: int, kind: int, cp, mass, coupled: bool, force, acc, lam,
                work, impact) -> None:
    """Switch the mode of ``leg`` at a located event (in place).

    At a stick event the velocity is set to exactly zero; at a stop the piston is put on
    the stop and its impact speed (m/s) raises ``impact[leg]``.
    """
    b = leg * L.N_CYL_STATE
    if kind == EVENT_UPPER_STOP or kind == EVENT_LOWER_STOP:  # noqa: SIM109 (numba-friendly)
        impact[leg] = max(impact[leg], abs(y[b + L.S_V]))
        hs = cp[leg, L.C_HALF_STROKE]
        y[b + L.S_X] = hs if kind == EVENT_UPPER_STOP else -hs
    if kind == EVENT_RELEASE:
        if mode[leg] != L.MODE_STUCK:
            # a stop gives way (its force would have to pull): static friction takes over,
            # with its own release event later (no re-check of the stop: it just released)
            mode[leg] = L.MODE_STUCK
            constraint_forces(y, mode, cp, mass, coupled, force, acc, lam, work)
            if abs(lam[leg]) <= cp[leg, L.C_STATIC]:
                return
        # static friction gives way: slide in the direction of the net force
        mode[leg] = L.MODE_SLIDING_UP if lam[leg] < 0.0 else L.MODE_SLIDING_DOWN
        return
    y[b + L.S_V] = 0.0
    settle_held_leg(leg, y, mode, cp, mass, coupled, force, acc, lam, work)


@njit(cache=True, error_model="numpy", inline="always")
def update_modes(y, mode, cp, mass, coupled: bool, force, acc, lam, work, impact) -> None:
    """Apply end stops and static friction after a physics step (in place).

    The fallback for what :func:`find_event` did not resolve (a second event in the same
    step); first order in the step, where located events are second order. A piston
    beyond a stop is put back on it (zero penetration at step ends); a sliding piston whose
    velocity reversed, and a held one whose holder gives way, get the mode their forces
    allow (:func:`settle_held_leg`).
    """
    for c in range(3):
        b = c * L.N_CYL_STATE
        hs = cp[c, L.C_HALF_STROKE]
        x = y[b + L.S_X]
        m = mode[c]
        if not is_held(m):
            d = 1.0 if m == L.MODE_SLIDING_UP else -1.0
            if x >= hs or x <= -hs:
                impact[c] = max(impact[c], abs(y[b + L.S_V]))
                y[b + L.S_X] = hs if x >= hs else -hs
                y[b + L.S_V] = 0.0
                settle_held_leg(c, y, mode, cp, mass, coupled, force, acc, lam, work)
            elif d * y[b + L.S_V] < 0.0:
                y[b + L.S_V] = 0.0
                settle_held_leg(c, y, mode, cp, mass, coupled, force, acc, lam, work)
    if not any_held(mode):
        return
    constraint_forces(y, mode, cp, mass, coupled, force, acc, lam, work)
    for c in range(3):
        m = mode[c]
        if is_held(m) and _release_excess(m, lam[c], cp[c, L.C_STATIC]) > 0.0:
            if m == L.MODE_STUCK:
                mode[c] = L.MODE_SLIDING_UP if lam[c] < 0.0 else L.MODE_SLIDING_DOWN
            else:
                settle_held_leg(c, y, mode, cp, mass, coupled, force, acc, lam, work)
