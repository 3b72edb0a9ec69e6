"""Fixed-step, deterministic integration of the platform: physics steps and control ticks.

A control tick (default 1 ms, 1 kHz as on a VeriStand-class loop) holds the valve commands
constant (zero-order hold) and advances the plant by ``substeps`` physics steps of an
explicit Runge-Kutta method, each taken as segments with smooth dynamics: cut at contact
events, at valve-edge corners and where the mechanics is locally fast
(:func:`physics_step`). The closed-loop kernels of
:mod:`pneuma_gym.rollout` call :func:`advance_tick` between controller updates, so
controllers and plant run in the same compiled loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.plant import layout as L
from pneuma_gym.plant import spool
from pneuma_gym.plant.dynamics import (
    EVENT_NONE,
    any_held,
    apply_event,
    constraint_forces,
    find_event,
    is_held,
    leg_force,
    refine_event,
    rhs,
    update_modes,
)

METHODS = {"rk4": 0, "heun": 1, "rk3": 2}


@dataclass(frozen=True)
class Solver:
    """Timing and integration method.

    ``physics_dt`` must divide ``control_period`` exactly (to 1e-9 relative), else a
    :class:`ParameterError`. A physics step is further split where the mechanics is locally
    fast, so that every Runge-Kutta segment satisfies rate * segment <= ``max_rate_dt``
    (:func:`split_count`); halving the step means halving both (:meth:`halved`).

    ``max_rate_dt`` is the largest product of a segment and the fastest local rate of the
    mechanics (the air spring's angular frequency, or the growth rate of the Stribeck
    zone's negative damping). Default: 1 kHz control, one RK4 step of 1 ms per tick,
    ``max_rate_dt`` 0.5: halving changes a 2 s trajectory by <= 0.3 um, and so does a
    16-times finer solver, against the 1 um criterion (``tests/test_plant_convergence.py``).
    """

    control_period: float = 1e-3
    physics_dt: float = 1e-3
    method: str = "rk4"
    max_rate_dt: float = 0.5

    def __post_init__(self) -> None:
        for name in ("control_period", "physics_dt", "max_rate_dt"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                what = "number" if name == "max_rate_dt" else "time in s"
                raise ParameterError(f"Solver.{name} = {value!r} must be a positive {what}")
        if self.physics_dt > self.control_period:
            raise ParameterError(
                f"Solver.physics_dt = {self.physics_dt} s must not exceed "
                f"Solver.control_period = {self.control_period} s"
            )
        n = self.control_period / self.physics_dt
        if abs(n - round(n)) > 1e-9 * n:
            raise ParameterError(
                f"Solver.physics_dt = {self.physics_dt} s does not divide "
                f"Solver.control_period = {self.control_period} s into whole steps "
                f"(ratio {n:.6g}); choose physics_dt = control_period / N, e.g. "
                f"{self.control_period / max(1, round(n))!r} s"
            )
        if self.method not in METHODS:
            raise ParameterError(unknown_choice("Solver.method", self.method, METHODS))

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(self.control_period / self.physics_dt)

    @property
    def method_id(self) -> int:
        return METHODS[self.method]

    def halved(self, factor: int = 2) -> Solver:
        """The same solver with every step length divided by ``factor``: the physics step
        and ``max_rate_dt`` (which bounds the split segments), for convergence checks."""
        return replace(self, physics_dt=self.physics_dt / factor,
                       max_rate_dt=self.max_rate_dt / factor)

    @classmethod
    def fast(cls, control_period: float = 1e-3) -> Solver:
        """The quick solver of ``pneuma-tune --fast``: one RK4 step per control tick,
        never split (``max_rate_dt`` so large that no segment is).

        It skips the extra segments near the stops and through the Stribeck zone, at the
        price of accuracy: the 2 s test trajectories are then off a fine solver by 3-9 um
        instead of 0.3 um (``tests/test_plant_convergence.py``).

        Parameters
        ----------
        control_period
            Control period and physics step, s.

        Returns
        -------
        Solver
        """
        return cls(control_period=control_period, physics_dt=control_period,
                   max_rate_dt=1e3)


@njit(cache=True, error_model="numpy")
def make_workspace():
    """Scratch for :func:`advance_tick`: stages (7, N_STATE), small (7, 3), work (3, 4) and
    the spool transition cache; callable from Python and from compiled code."""
    return np.zeros((7, L.N_STATE)), np.zeros((7, 3)), np.zeros((3, 4)), spool.make_cache()


#: Explicit Runge-Kutta schemes whose stage s uses only stage s - 1 (so one loop with a
#: single right-hand-side call site serves both, which keeps the compiled code small):
#: y_s = y + A[s] dt k_{s-1};  y <- y + dt sum_s B[s] k_s
_RK_A = np.array([[0.0, 0.5, 0.5, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 1.0 / 3.0, 2.0 / 3.0, 0.0]])
_RK_B = np.array([[1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0], [0.5, 0.5, 0.0, 0.0],
                  [0.25, 0.0, 0.75, 0.0]])
_RK_STAGES = np.array([4, 2, 3])


@njit(cache=True, error_model="numpy", _nrt=False)
def rk_step(y, mode, u, cp, gp, mass, coupled: bool, dt: float, method: int, stages, small,
            work, spool_cache) -> None:
    """One explicit Runge-Kutta step of length ``dt`` (s) with modes frozen, in place.

    ``method`` 0: classic RK4; 1: Heun (explicit trapezoid, 2nd order); 2: Heun's 3rd-order
    method. The spool states are not integrated but set to their exact solution at every
    stage and at the end (:mod:`pneuma_gym.plant.spool`).
    """
    yt = stages[4]
    y0 = stages[6]
    force = small[0]
    acc = small[1]
    lam = small[3]  # not small[2]: physics_step keeps the end-of-segment forces there
    n = y.shape[0]
    n_stages = _RK_STAGES[method]
    off = spool.coefficients(spool_cache, cp, dt, _RK_A[method])
    for i in range(n):
        y0[i] = y[i]
    for s in range(n_stages):
        a = _RK_A[method, s] * dt
        if s == 0:
            for i in range(n):
                yt[i] = y[i]
        else:
            prev = stages[s - 1]
            for i in range(n):
                yt[i] = y[i] + a * prev[i]
            spool.set_exact(yt, y0, u, spool_cache, off, s - 1)
        rhs(yt, mode, u, cp, gp, mass, coupled, stages[s], force, acc, lam, work)
    for s in range(n_stages):
        bdt = _RK_B[method, s] * dt
        k = stages[s]
        for i in range(n):
            y[i] += bdt * k[i]
    spool.set_exact(y, y0, u, spool_cache, off, 3)


#: Weight of the Stribeck growth rate against the air spring's frequency in the split
#: rule. RK4 tolerates the (real, negative-damping) growth better than the oscillation:
#: at 0.7 the test trajectories stay within 0.3 um of a 16-times finer solver, as at 1.0,
#: and the open-loop benchmark runs 8 % faster; at 0.3 paper-rig is off by 1.1 um.
STRIBECK_WEIGHT = 0.7
#: Most equal parts a physics step is split into.
MAX_SPLIT = 8
#: max over v of -d/dv [(F_s - F_c) exp(-(v/v_s)^2)] times v_s / (F_s - F_c).
_STRIBECK_MAX_SLOPE = math.sqrt(2.0) * math.exp(-0.5)


@njit(cache=True, error_model="numpy", inline="always")
def _stribeck_rate(y, mode, c: int, cp, speed: float, v: float, vs: float) -> float:
    """Largest negative damping (N s/m) of sliding leg ``c`` over the speeds it moves
    through next: the falling Stribeck slope (F_s - F_c) 2 |v| / v_s^2 exp(-(v/v_s)^2),
    minus viscous damping. Speeding up, the leg meets the speeds above ``speed``; slowing
    down, those below; the slope peaks at v_s / sqrt(2). The direction comes from the
    current acceleration (without the plate's coupling, which only scales it).
    """
    df = cp[c, L.C_STATIC] - cp[c, L.C_COULOMB]
    peak = 0.5 * math.sqrt(2.0) * vs
    speeding_up = leg_force(y, mode, c, cp) * v >= 0.0
    if speeding_up == (speed < peak):  # the peak lies ahead
        slope = df * _STRIBECK_MAX_SLOPE / vs
    else:
        z = speed / vs
        slope = df * 2.0 * z / vs * math.exp(-z * z)
    return slope - cp[c, L.C_VISCOUS]


@njit(cache=True, error_model="numpy", inline="always")
def split_count(y, mode, cp, gp, dt: float, rate_dt: float) -> int:
    """Equal parts (1..MAX_SPLIT) into which a step ``dt`` (s) from state ``y`` is split.

    Two local time scales of a sliding leg can be far shorter than the step: its
    pneumatic spring, omega^2 = a (p_d A_d^2 / V_d + p_u A_u^2 / V_u) / m, which stiffens
    as the piston nears a stop and a chamber shrinks to its dead volume (~670 rad/s for
    ``paper-rig`` at the upper stop, against ~280 at mid-stroke); and, while |v| < 3 v_s,
    the instability of the Stribeck curve, whose falling slope beats viscous damping
    (growth rate up to ((F_s - F_c) 0.86 / v_s - c) / m, ~2000 1/s), so that a force
    error of 10 mN entering a near-stick is amplified ~100-fold. The step is split so that
    rate * part <= ``rate_dt``. A function of the state only: runs stay deterministic.
    """
    rate = 0.0
    a_vol = gp[L.G_ALPHA_VOL]
    for c in range(3):
        if is_held(mode[c]):
            continue  # a held leg has no mechanical dynamics
        b = c * L.N_CYL_STATE
        inv_m = 1.0 / cp[c, L.C_MASS]
        vs = cp[c, L.C_STRIBECK_V]
        v = y[b + L.S_V]
        speed = abs(v)
        if speed < 3.0 * vs:
            rate = max(rate, STRIBECK_WEIGHT * _stribeck_rate(y, mode, c, cp, speed, v, vs)
                       * inv_m)
        x = y[b + L.S_X]
        hs = cp[c, L.C_HALF_STROKE]
        ad = cp[c, L.C_AREA_CAP]
        au = cp[c, L.C_AREA_ROD_SIDE]
        k = a_vol * (y[b + L.S_P_CAP] * ad * ad / (cp[c, L.C_V0_CAP] + ad * (hs + x))
                     + y[b + L.S_P_ROD] * au * au / (cp[c, L.C_V0_ROD] + au * (hs - x)))
        rate = max(rate, math.sqrt(k * inv_m))
    parts = rate * dt / rate_dt
    if not parts < MAX_SPLIT:  # also NaN (a non-finite state is caught after the tick)
        return MAX_SPLIT
    return max(math.ceil(parts), 1)


#: Most mode events resolved exactly within one physics step; further ones fall back to
#: :func:`update_modes` at the end of the step.
MAX_EVENTS_PER_STEP = 8
#: Most Runge-Kutta segments in one physics step (events, edge corners and splits).
MAX_SEGMENTS = 48


@njit(cache=True, error_model="numpy", _nrt=False)
def physics_step(y, mode, u, cp, gp, mass, coupled: bool, dt: float, method: int,
                 rate_dt: float, stages, small, work, impact, spool_cache) -> None:
    """Advance ``y`` by one physics step ``dt`` (s) in place.

    The step is taken as Runge-Kutta segments, each with smooth dynamics and frozen modes:

    * a segment is at most dt / :func:`split_count` long (re-evaluated at the start of
      every segment, so the part of a step after a breakaway is split too);
    * it ends where a spool crosses a corner of its edge map
      (:func:`~pneuma_gym.plant.spool.first_kink`);
    * if a leg sticks, hits a stop or is released within it, the segment is redone up to
      the earliest event (located by linear interpolation, refined on a cubic Hermite
      model) and the mode switched there. Simultaneous events of several legs (identical
      legs under identical commands) are each resolved at their own time.

    After MAX_EVENTS_PER_STEP events (or MAX_SEGMENTS segments) the rest of the step is
    taken in one segment, and :func:`update_modes` at the end applies what it crossed.
    """
    y0 = stages[5]
    force = small[0]
    acc = small[1]
    lam = small[2]
    lam0 = small[5]
    n = y.shape[0]
    remaining = dt
    events = 0
    for it in range(MAX_SEGMENTS):
        locate = events < MAX_EVENTS_PER_STEP and it < MAX_SEGMENTS - 1
        seg = remaining
        if locate:
            seg = min(remaining, dt / split_count(y, mode, cp, gp, dt, rate_dt))
            off = spool.coefficients(spool_cache, cp, seg, _RK_A[method])
            seg = spool.first_kink(y, u, cp, spool_cache, off, seg)
        for i in range(n):
            y0[i] = y[i]
        held = any_held(mode)
        if held and locate:  # constraint forces only matter for held legs
            constraint_forces(y, mode, cp, mass, coupled, force, acc, lam0, work)
        rk_step(y, mode, u, cp, gp, mass, coupled, seg, method, stages, small, work,
                spool_cache)
        if not locate:
            break  # the rest of the step without event location (update_modes below)
        if held:
            constraint_forces(y, mode, cp, mass, coupled, force, acc, lam, work)
        theta, leg, kind = find_event(y0, y, mode, lam0, lam, cp)
        if kind == EVENT_NONE or theta >= 1.0:
            remaining -= seg
        else:
            # stages[0] still holds f(y0); evaluate f(y1) to refine the event time
            rhs(y, mode, u, cp, gp, mass, coupled, stages[1], force, acc, small[6], work)
            theta = refine_event(theta, leg, kind, mode, y0, stages[0], lam0, y, stages[1],
                                 lam, seg, cp)
            for i in range(n):
                y[i] = y0[i]
            if theta > 0.0:
                rk_step(y, mode, u, cp, gp, mass, coupled, theta * seg, method, stages,
                        small, work, spool_cache)
            apply_event(y, mode, leg, kind, cp, mass, coupled, force, acc, lam, work,
                        impact)
            events += 1
            remaining -= theta * seg
        if remaining <= 1e-15 * dt:
            break
    update_modes(y, mode, cp, mass, coupled, force, acc, lam, work, impact)


@njit(cache=True, error_model="numpy", inline="always")
def check_state(y, cp, gp) -> int:
    """Status code (layout.STATUS_*) of a state: finite, pressures and positions in bounds."""
    p_max = 10.0 * gp[L.G_P_SUPPLY]
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return L.STATUS_NONFINITE
    for c in range(3):
        b = c * L.N_CYL_STATE
        for k in (L.S_P_CAP, L.S_P_ROD):
            if not 0.0 < y[b + k] < p_max:
                return L.STATUS_PRESSURE
        if abs(y[b + L.S_X]) > cp[c, L.C_HALF_STROKE] * (1.0 + 1e-9):
            return L.STATUS_POSITION
    if gp[L.G_LINE_VOLUME] > 0.0 and not 0.0 < y[L.S_P_LINE] < p_max:
        return L.STATUS_PRESSURE
    return L.STATUS_OK


@njit(cache=True, error_model="numpy", _nrt=False)
def advance_tick(y, mode, u, cp, gp, mass, coupled: bool, dt: float, substeps: int,
                 method: int, rate_dt: float, stages, small, work, impact, spool_cache) -> int:
    """One control tick: ``substeps`` physics steps with commands ``u`` (3,) held.

    Commands are saturated to [-1, 1] here. Returns a layout.STATUS_* code.
    """
    uc = small[4]
    for c in range(3):
        uc[c] = min(1.0, max(-1.0, u[c]))
    for _ in range(substeps):
        physics_step(y, mode, uc, cp, gp, mass, coupled, dt, method, rate_dt, stages, small, work,
                     impact, spool_cache)
    return check_state(y, cp, gp)
