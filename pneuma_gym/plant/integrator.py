"""Fixed-step, deterministic integration of the platform: physics steps and control ticks.

A control tick (default 1 ms, 1 kHz as on a VeriStand-class loop) holds the valve commands
constant (zero-order hold) and advances the plant by ``substeps`` physics steps of an
explicit Runge-Kutta method; the contact modes (stick, end stops) are updated after each
physics step (:func:`~pneuma_gym.plant.dynamics.update_modes`). The closed-loop kernels of
:mod:`pneuma_gym.rollout` call :func:`advance_tick` between controller updates, so
controllers and plant run in the same compiled loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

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
    refine_event,
    rhs,
    update_modes,
)

METHODS = {"rk4": 0, "heun": 1, "rk3": 2}


@dataclass(frozen=True)
class Solver:
    """Timing and integration method.

    ``physics_dt`` must divide ``control_period`` exactly (to 1e-9 relative), else a
    :class:`ParameterError`. Default: 1 kHz control, 2 RK4 steps of 0.5 ms per tick, the
    coarsest setting at which halving the step changes a 2 s trajectory by < 1 um (see
    ``tests/test_plant_convergence.py``).
    """

    control_period: float = 1e-3
    physics_dt: float = 5e-4
    method: str = "rk4"

    def __post_init__(self) -> None:
        for name in ("control_period", "physics_dt"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"Solver.{name} = {value!r} must be a positive time in s")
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


@njit(cache=True, error_model="numpy")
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
    lam = small[2]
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


#: Sub-steps per physics step while a sliding leg is in its Stribeck zone (|v| < 3 v_s).
STRIBECK_REFINE = 2


@njit(cache=True, error_model="numpy")
def physics_step(y, mode, u, cp, gp, mass, coupled: bool, dt: float, method: int,
                 stages, small, work, impact, spool_cache) -> None:
    """Advance ``y`` by one physics step ``dt`` (s) in place.

    Breakaway from stick passes through the Stribeck zone in ~v_s / a (tens of us), far
    faster than anything else in the model; while a sliding leg is in that zone at the
    start of a step, the step is taken as STRIBECK_REFINE equal sub-steps. The refinement
    is a function of the state only, so runs stay deterministic.
    """
    n_sub = 1
    for c in range(3):
        v = y[c * L.N_CYL_STATE + L.S_V]
        if not is_held(mode[c]) and abs(v) < 3.0 * cp[c, L.C_STRIBECK_V]:
            n_sub = STRIBECK_REFINE
    h = dt / n_sub
    for _ in range(n_sub):
        event_step(y, mode, u, cp, gp, mass, coupled, h, method, stages, small, work, impact,
                   spool_cache)


#: Most mode events resolved exactly within one physics step; further ones fall back to
#: :func:`update_modes` at the end of the step.
MAX_EVENTS_PER_STEP = 8


@njit(cache=True, error_model="numpy")
def event_step(y, mode, u, cp, gp, mass, coupled: bool, dt: float, method: int,
               stages, small, work, impact, spool_cache) -> None:
    """Advance ``y`` by ``dt`` (s) in place, locating mode events.

    The step is integrated with the modes of its start. If a leg sticks, hits a stop or is
    released within it, the step is redone up to the earliest event (located by linear
    interpolation, refined on a cubic Hermite model), the mode is switched there and the
    rest of the step is treated the same way, so simultaneous events of several legs
    (identical legs under identical commands) are each resolved at their own time.
    """
    y0 = stages[5]
    force = small[0]
    acc = small[1]
    lam = small[2]
    lam0 = small[5]
    n = y.shape[0]
    remaining = dt
    for it in range(MAX_EVENTS_PER_STEP + 1):
        for i in range(n):
            y0[i] = y[i]
        held = any_held(mode)
        if held:  # constraint forces only matter for held legs
            constraint_forces(y, mode, cp, mass, coupled, force, acc, lam0, work)
        rk_step(y, mode, u, cp, gp, mass, coupled, remaining, method, stages, small, work,
                spool_cache)
        if it == MAX_EVENTS_PER_STEP:
            break  # the rest of the step without event location (update_modes below)
        if held:
            constraint_forces(y, mode, cp, mass, coupled, force, acc, lam, work)
        theta, leg, kind = find_event(y0, y, mode, lam0, lam, cp)
        if kind == EVENT_NONE or theta >= 1.0:
            break
        # stages[0] still holds f(y0); evaluate f(y1) to refine the event time
        rhs(y, mode, u, cp, gp, mass, coupled, stages[1], force, acc, small[6], work)
        theta = refine_event(theta, leg, kind, mode, y0, stages[0], lam0, y, stages[1], lam,
                             remaining, cp)
        for i in range(n):
            y[i] = y0[i]
        if theta > 0.0:
            rk_step(y, mode, u, cp, gp, mass, coupled, theta * remaining, method, stages,
                    small, work, spool_cache)
        apply_event(y, mode, leg, kind, cp, mass, coupled, force, acc, lam, work, impact)
        remaining *= 1.0 - theta
        if remaining <= 1e-15 * dt:
            break
    update_modes(y, mode, cp, mass, coupled, force, acc, lam, work, impact)


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def advance_tick(y, mode, u, cp, gp, mass, coupled: bool, dt: float, substeps: int,
                 method: int, stages, small, work, impact, spool_cache) -> int:
    """One control tick: ``substeps`` physics steps with commands ``u`` (3,) held.

    Commands are saturated to [-1, 1] here. Returns a layout.STATUS_* code.
    """
    uc = small[4]
    for c in range(3):
        uc[c] = min(1.0, max(-1.0, u[c]))
    for _ in range(substeps):
        physics_step(y, mode, uc, cp, gp, mass, coupled, dt, method, stages, small, work,
                     impact, spool_cache)
    return check_state(y, cp, gp)
