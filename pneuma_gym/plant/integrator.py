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
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.errors import ParameterError, StepRefinedWarning, unknown_choice
from pneuma_gym.plant import layout as plant_layout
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
from pneuma_gym.plant.pack import PackedPlant, pack

METHODS = {"rk4": 0, "heun": 1, "rk3": 2}


class Stepping(NamedTuple):
    """How the compiled loops step a control tick (:attr:`Solver.stepping`): physics step
    ``physics_dt`` (s), ``substeps`` physics steps per tick, ``method`` (a METHODS id)
    and ``max_rate_dt`` (the split bound, see :class:`Solver`)."""

    physics_dt: float
    substeps: int
    method: int
    max_rate_dt: float


@dataclass(frozen=True)
class Solver:
    """Timing and integration method.

    ``physics_dt`` must divide ``control_period`` exactly (to 1e-9 relative), else a
    :class:`ParameterError`. A physics step is further split where the mechanics is locally
    fast, so that every Runge-Kutta segment satisfies rate * segment <= ``max_rate_dt``
    (:func:`split_count`); halving the step means halving both (:meth:`halved`).

    ``max_rate_dt`` is the largest product of a segment and the fastest weighted local
    rate of the state (:func:`split_count`: air spring, Stribeck zone, damping, chambers,
    spool, supply line); the rates that could make RK4 unstable are also kept within its
    stability interval whatever ``max_rate_dt`` is. Default: 1 kHz control, one RK4 step
    of 1 ms per tick, ``max_rate_dt`` 0.5: halving changes a 2 s trajectory by <= 0.3 um,
    and so does a 16-times finer solver, against the 1 um criterion
    (``tests/test_plant_convergence.py``; across the declared ranges,
    ``tests/test_integrator_stiffness.py``).

    ``physics_dt`` is the coarsest step a run takes. With ``adaptive`` True (the default,
    for every solver, given or not) a plant with a time scale this step cannot follow
    even split MAX_SPLIT ways (a small dead volume behind a large valve, a light piston
    under heavy damping) is run at ``physics_dt / f`` instead, f the smallest whole
    factor that can (:func:`solver_for`): said once with a
    :class:`~pneuma_gym.errors.StepRefinedWarning` and recorded with the results (the
    solver used: ``Rollout.info["solver"]``, ``Evaluation.solver``,
    ``PlantTrajectory.solver``, an env's ``solver`` and ``episode.solver``).
    ``control_period``, ``method`` and ``max_rate_dt`` are always kept as given, and a
    plant the given step can follow runs at exactly that step. With ``adaptive`` False the
    step is used exactly as given, and such a plant is refused with a
    :class:`ParameterError` naming the step that would do (:func:`check_stiffness`).
    """

    control_period: float = 1e-3
    physics_dt: float = 1e-3
    method: str = "rk4"
    max_rate_dt: float = 0.5
    adaptive: bool = True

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
        if not isinstance(self.adaptive, bool):
            raise ParameterError(f"Solver.adaptive = {self.adaptive!r} must be True or False")

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(self.control_period / self.physics_dt)

    @property
    def method_id(self) -> int:
        """The kernels' id of :attr:`method` (a value of METHODS)."""
        return METHODS[self.method]

    @cached_property
    def stepping(self) -> Stepping:
        """This solver as the compiled loops take it (built once per solver)."""
        return Stepping(float(self.physics_dt), int(self.substeps), int(self.method_id),
                        float(self.max_rate_dt))

    def refined(self, factor: int) -> Solver:
        """The same solver with the physics step divided by the whole number ``factor``
        (``max_rate_dt`` kept: the segments' accuracy bound is unchanged, only the
        stability bound of MAX_SPLIT parts moves). :func:`solver_for` picks the factor."""
        if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
            raise ParameterError(f"refinement factor {factor!r} must be a whole number >= 1")
        return self if factor == 1 else replace(self, physics_dt=self.physics_dt / factor)

    def halved(self, factor: int = 2) -> Solver:
        """The same solver with every step length divided by ``factor``: the physics step
        and ``max_rate_dt`` (which bounds the split segments), for convergence checks."""
        return replace(self, physics_dt=self.physics_dt / factor,
                       max_rate_dt=self.max_rate_dt / factor)

    @classmethod
    def fast(cls, control_period: float = 1e-3) -> Solver:
        """The quick solver of ``pneuma-tune --fast``: one RK4 step per control tick,
        split only where a rate would make it unstable (``max_rate_dt`` so large that
        accuracy never asks for a split).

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
    return (np.zeros((7, plant_layout.N_STATE)), np.zeros((7, 3)), np.zeros((3, 4)),
            spool.make_cache())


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
#: Weight of the real, decaying rates: a sliding leg's viscous decay c / m, and a
#: chamber's or the supply line's pressure relaxation. These modes die out, so their
#: error does not accumulate: at the default ``max_rate_dt`` 0.5 a segment keeps
#: rate * segment <= 2.
DECAY_WEIGHT = 0.25
#: Damping ratio above which the air spring's weight is 1; it rises to 2 for an undamped
#: spring, whose phase error accumulates over its cycles instead of dying out (a
#: horizontal rig's 0.13 um under halving, against 5.2 um at weight 1). At 0.25 paper-rig's
#: springs (0.28 at a stop, 0.67 mid-stroke) keep weight 1; at 0.5 the open-loop benchmark
#: ran 19 % slower.
WELL_DAMPED = 0.25
#: Weight of the spool's natural frequency while the spool is moving. The spool follows
#: its exact solution, but the flow it meters is integrated by the Runge-Kutta stages, so
#: a spool much faster than the step is sampled too coarsely (a 2 kHz spool moved the 2 s
#: test trajectory by 6.7 um against its quartered step). At 0.75 the default 100 Hz
#: spool (w dt = 0.63) still takes one segment per step.
SPOOL_WEIGHT = 0.75
#: The spool counts as moving while |u - s| + |s'|/w exceeds this (fraction of travel).
#: At 1e-3 the tail of a 2 kHz spool's transient, left to 1 ms segments, still moved the
#: test trajectory by 6 um; at 1e-6, 0.00 um. It costs the default spool nothing (its
#: weighted rate asks for one segment either way).
SPOOL_SETTLED = 1e-6
#: Largest rate * segment for a decaying rate and for an oscillation, per method (rk4,
#: heun, rk3), whatever ``max_rate_dt`` is (so the quick solver, which splits for nothing
#: else, stays stable): RK4 is stable up to 2.78 on the negative real axis (decaying
#: monotonically there) and 2.83 on the imaginary axis; Heun's method up to 2 and 0 (an
#: undamped oscillation grows at any step: 1.6 % per segment at 0.5); RK3 up to 2.51
#: and 1.73.
DECAY_LIMIT = np.array([2.0, 1.5, 1.8])
OSCILLATION_LIMIT = np.array([2.5, 0.5, 1.5])
INV_DECAY_LIMIT = 1.0 / DECAY_LIMIT
INV_OSCILLATION_LIMIT = 1.0 / OSCILLATION_LIMIT
#: Most equal parts a physics step is split into. Reached only far from the defaults (a
#: chamber of a few mm^3 behind a wide valve, a gram-light piston on a stiff air spring);
#: for a plant whose rates would make even these parts unstable the physics step itself
#: is refined before a run starts (:func:`solver_for`).
MAX_SPLIT = 1024
#: max over v of -d/dv [(F_s - F_c) exp(-(v/v_s)^2)] times v_s / (F_s - F_c).
_STRIBECK_MAX_SLOPE = math.sqrt(2.0) * math.exp(-0.5)


@njit(cache=True, error_model="numpy", inline="always")
def _stribeck_slope(y, mode, c: int, cp, speed: float, v: float, vs: float) -> float:
    """Largest falling slope (N s/m) of the Stribeck curve of sliding leg ``c`` over the
    speeds it moves through next: (F_s - F_c) 2 |v| / v_s^2 exp(-(v/v_s)^2). Speeding up,
    the leg meets the speeds above ``speed``; slowing down, those below; the slope peaks at
    v_s / sqrt(2). The direction comes from the current acceleration (without the plate's
    coupling, which only scales it).
    """
    df = cp[c, plant_layout.C_STATIC] - cp[c, plant_layout.C_COULOMB]
    peak = 0.5 * math.sqrt(2.0) * vs
    speeding_up = leg_force(y, mode, c, cp) * v >= 0.0
    if speeding_up == (speed < peak):  # the peak lies ahead
        return df * _STRIBECK_MAX_SLOPE / vs
    z = speed / vs
    return df * 2.0 * z / vs * math.exp(-z * z)


@njit(cache=True, error_model="numpy", inline="always")
def _leg_pace(y, mode, u, cp, gp, c: int, inv_rate_dt: float, inv_decay: float,
              inv_oscillation: float) -> float:
    """Segments per second (1/s) that branch ``c`` needs: its chambers and spool always,
    its mechanics (air spring, damping, Stribeck) while it slides. See :func:`split_count`
    (``inv_rate_dt`` = 1 / max_rate_dt; ``inv_decay`` and ``inv_oscillation``: segments
    per unit of a decaying and of an oscillating rate). Written with one division, as it
    runs once per segment beside the four right-hand sides."""
    b = c * plant_layout.N_CYL_STATE
    a_vol = gp[plant_layout.G_ALPHA_VOL]
    x = y[b + plant_layout.S_X]
    v = y[b + plant_layout.S_V]
    hs = cp[c, plant_layout.C_HALF_STROKE]
    ad = cp[c, plant_layout.C_AREA_CAP]
    au = cp[c, plant_layout.C_AREA_ROD_SIDE]
    vd = cp[c, plant_layout.C_V0_CAP] + ad * (hs + x)
    vu = cp[c, plant_layout.C_V0_ROD] + au * (hs - x)
    inv_vv = 1.0 / (vd * vu)
    inv_vd = vu * inv_vv
    inv_vu = vd * inv_vv
    # chambers: a chamber's two edges (one to supply, one to exhaust) are open by
    # amax (edge(s) + edge(-s)) = amax min(1, (max(|s|, w) + w) / (1 + w)), each at most
    # at the laminar conductance
    s = y[b + plant_layout.S_SPOOL]
    se = abs(s + cp[c, plant_layout.C_NULL_OFFSET])
    w = cp[c, plant_layout.C_UNDERLAP]
    opening = (max(se, w) + w) * cp[c, plant_layout.C_INV_1P_UNDERLAP]
    flow = cp[c, plant_layout.C_CHAMBER_FLOW] * min(1.0, opening)
    speed = abs(v)
    chamber = max((flow + a_vol * ad * speed) * inv_vd, (flow + a_vol * au * speed) * inv_vu)
    pace = chamber * inv_decay
    om = cp[c, plant_layout.C_SPOOL_OMEGA]
    if (abs(u[c] - s) * om + abs(y[b + plant_layout.S_SPOOL_RATE])) > SPOOL_SETTLED * om:
        pace = max(pace, SPOOL_WEIGHT * om * inv_rate_dt)
    if is_held(mode[c]):
        return pace  # a held leg has no mechanical dynamics
    inv_m = cp[c, plant_layout.C_INV_MASS]
    vs = cp[c, plant_layout.C_STRIBECK_V]
    viscous = cp[c, plant_layout.C_VISCOUS]
    # the viscous decay, c / m, at the speeds where the Stribeck slope has faded
    pace = max(pace, viscous * inv_m * inv_decay)
    damping = viscous  # net, at the steepest Stribeck slope ahead
    if speed < 3.0 * vs:
        damping -= _stribeck_slope(y, mode, c, cp, speed, v, vs)
        if damping < 0.0:
            pace = max(pace, -STRIBECK_WEIGHT * damping * inv_m * inv_rate_dt)
    k = a_vol * (y[b + plant_layout.S_P_CAP] * ad * ad * inv_vd
                 + y[b + plant_layout.S_P_ROD] * au * au * inv_vu)
    omega = math.sqrt(k * inv_m)
    # a lightly damped spring accumulates its phase error, a well-damped one forgets it:
    # weight 2 - min(1, zeta / WELL_DAMPED) with zeta = damping / (2 m omega)
    damped = max(0.0, damping) * inv_m * (0.5 / WELL_DAMPED)
    return max(pace, (2.0 * omega - min(omega, damped)) * inv_rate_dt,
               omega * inv_oscillation)


@njit(cache=True, error_model="numpy", inline="always")
def split_count(y, mode, u, cp, gp, dt: float, rate_dt: float, method: int) -> int:
    """Equal parts (1..MAX_SPLIT) into which a step ``dt`` (s) from state ``y`` is split.

    Each local rate of the state that can be faster than the step bounds the segment:
    weight * rate * segment <= ``rate_dt`` (accuracy; halving the solver halves
    ``rate_dt``), and for the decaying rates and the oscillation also rate * segment <=
    DECAY_LIMIT or OSCILLATION_LIMIT of the Runge-Kutta ``method`` (stability, whatever
    ``rate_dt`` is). The rates:

    * a sliding leg's pneumatic spring, omega^2 = a (p_d A_d^2 / V_d + p_u A_u^2 / V_u) / m,
      which stiffens as the piston nears a stop and a chamber shrinks to its dead volume
      (~670 rad/s for ``paper-rig`` at the upper stop, against ~280 at mid-stroke),
      weighted from 1 (damping ratio >= WELL_DAMPED) up to 2 (undamped);
    * its damping over its mass: the viscous decay c / m (DECAY_WEIGHT), and while
      |v| < 3 v_s the falling Stribeck slope that can beat it, an instability (growth rate
      up to ((F_s - F_c) 0.86 / v_s - c) / m, ~2000 1/s) that amplifies a force error of
      10 mN entering a near-stick ~100-fold (STRIBECK_WEIGHT);
    * for every leg, held or sliding, its chambers' pressure relaxation through the open
      valve edges, a R T g (A_supply + A_exhaust) / V + a A |v| / V with g the laminar
      conductance per unit area (the steepest part of the flow law; ~2900 1/s for a
      venting chamber at its dead volume on ``paper-rig``) (DECAY_WEIGHT);
    * the spool's natural frequency while it moves (SPOOL_WEIGHT);
    * the supply line's relaxation through the regulator and the valves, if modelled.

    A function of the state only: runs stay deterministic.
    """
    inv_rate_dt = 1.0 / rate_dt
    inv_decay = max(DECAY_WEIGHT * inv_rate_dt, INV_DECAY_LIMIT[method])
    inv_oscillation = INV_OSCILLATION_LIMIT[method]
    pace = 0.0
    for c in range(3):
        pace = max(pace, _leg_pace(y, mode, u, cp, gp, c, inv_rate_dt, inv_decay,
                                   inv_oscillation))
    if gp[plant_layout.G_LINE_VOLUME] > 0.0:
        pace = max(pace, gp[plant_layout.G_LINE_RATE] * inv_decay)
    parts = pace * dt
    if not parts < MAX_SPLIT:  # also NaN (a non-finite state is caught after the tick)
        return MAX_SPLIT
    return max(math.ceil(parts), 1)


def fastest_rates(packed) -> dict[str, tuple[float, int]]:
    """Upper bounds (1/s) of the stability-critical rates a plant can reach, with the
    branch that reaches it: ``{"air spring": (rate, branch), ...}``.

    Bounds over every state the plant is meant for (pistons anywhere in their stroke,
    chamber pressures up to the supply pressure, valves fully open), from the packed
    parameters alone; :func:`check_stiffness` compares them with the solver's step. The
    Stribeck zone and the spool are left out: a rate of theirs beyond the split costs
    accuracy for the moment the state passes through it, but cannot blow a run up.
    """
    cp, gp = packed.cyl, packed.glob
    p_s = gp[plant_layout.G_P_SUPPLY]
    out: dict[str, tuple[float, int]] = {}

    def keep(name: str, rate: float, c: int) -> None:
        if rate > out.get(name, (-1.0, 0))[0]:
            out[name] = (float(rate), c)

    for c in range(3):
        ad, au = cp[c, plant_layout.C_AREA_CAP], cp[c, plant_layout.C_AREA_ROD_SIDE]
        v0d, v0u = cp[c, plant_layout.C_V0_CAP], cp[c, plant_layout.C_V0_ROD]
        stroke = 2.0 * cp[c, plant_layout.C_HALF_STROKE]
        inv_m = 1.0 / cp[c, plant_layout.C_MASS]
        stiff = max(ad * ad / v0d + au * au / (v0u + au * stroke),
                    ad * ad / (v0d + ad * stroke) + au * au / v0u)
        keep("air spring", math.sqrt(gp[plant_layout.G_ALPHA_VOL] * p_s * stiff * inv_m), c)
        keep("viscous damping", cp[c, plant_layout.C_VISCOUS] * inv_m, c)
        keep("chamber", cp[c, plant_layout.C_CHAMBER_FLOW] / min(v0d, v0u), c)
    if gp[plant_layout.G_LINE_VOLUME] > 0.0:
        keep("supply line", gp[plant_layout.G_LINE_RATE], 0)
    return out


#: Largest rate * segment :func:`check_stiffness` lets a plant reach at MAX_SPLIT parts
#: (RK4's stability limits are 2.78 and 2.83; the margin covers the bounds'
#: approximations, such as pressures compressed above the supply's).
STABLE_RATE_DT = 2.5

_RATE_CAUSES = {
    "air spring": "cylinder.bore, cylinder.piston_mass, branches[i].payload and the dead "
                  "volumes",
    "viscous damping": "friction.viscous, branches[i].viscous_scale and cylinder.piston_mass",
    "chamber": "cylinder.dead_volume_cap / dead_volume_rod, branches[i].dead_volume_scale, "
               "valve.effective_area and branches[i].valve_area_scale",
    "supply line": "supply.line_volume, supply.feed_area and valve.effective_area",
}


#: Largest factor :func:`solver_for` divides a physics step by: a million physics steps per
#: step asked (1 ns at the default 1 ms). Within the declared ranges only a supply line
#: gets there (below ~0.01 mm^3 behind the widest feed: its range starts at 0); the
#: stiffest chamber of the ranges needs ~4.4e4, the stiffest viscous decay ~5e3. Such a plant is
#: refused as by :func:`check_stiffness`: a second of it would take hours.
MAX_REFINEMENT = 10**6


class Stiffness(NamedTuple):
    """What a plant asks of a solver's step (:func:`stiffness_factor`): ``factor``, the
    smallest whole number the physics step must be divided by (1: the step will do),
    ``rate`` (1/s) and ``limit`` (1/s, the fastest rate the step follows) of the rate that
    sets it, ``name`` ("chamber", "air spring", ...), ``branch`` (0..2) and ``advice``, the
    largest ``physics_dt`` (s) that would do."""

    factor: int
    rate: float
    limit: float
    name: str
    branch: int
    advice: float

    def describe(self) -> str:
        """``"the chamber of branch 0 has a time scale of 2.1e-07 s"``."""
        where = "" if self.name == "supply line" else f" of branch {self.branch}"
        return f"the {self.name}{where} has a time scale of {1.0 / self.rate:.3g} s"


def stiffness_factor(packed, solver: Solver) -> Stiffness:
    """The smallest whole factor by which ``solver``'s physics step must be divided so that,
    split MAX_SPLIT ways, it keeps every rate of :func:`fastest_rates` times a segment
    below STABLE_RATE_DT (or its method's DECAY_LIMIT / OSCILLATION_LIMIT where smaller),
    with the rate that needs the most.

    For RK4 at the default 1 ms the step follows time scales down to about 0.5 us, some
    400 times shorter than ``paper-rig``'s fastest bound (a chamber at its dead volume
    behind a fully open edge, 0.21 ms); about 3 % of the plants drawn anywhere in the
    declared ranges (``reliability/fuzz_plants.py``) have a shorter one. A non-finite
    rate gives a factor above MAX_REFINEMENT.
    """
    m, physics_dt = solver.method_id, solver.physics_dt
    worst = Stiffness(1, 0.0, math.inf, "", 0, physics_dt)
    need_max = 1.0
    for name, (rate, c) in fastest_rates(packed).items():
        bound = OSCILLATION_LIMIT[m] if name == "air spring" else DECAY_LIMIT[m]
        stable = min(STABLE_RATE_DT, float(bound)) * MAX_SPLIT
        need = rate * physics_dt / stable if math.isfinite(rate) else math.inf
        if not need <= need_max:  # also NaN
            need_max = need
            factor = (math.ceil(need) if need <= MAX_REFINEMENT else MAX_REFINEMENT + 1)
            advice = stable / rate if rate > 0 else 0.0
            worst = Stiffness(factor, float(rate), stable / physics_dt, name, c, advice)
    return worst


def _refusal(stiff: Stiffness, solver: Solver, why: str) -> ParameterError:
    return ParameterError(
        f"{stiff.describe()}, too fast for this model: the integrator follows rates up "
        f"to {stiff.limit:.3g} 1/s with Solver.physics_dt = {solver.physics_dt:g} s "
        f"(time scales down to {1.0 / stiff.limit:.2g} s){why}. Check "
        f"{_RATE_CAUSES[stiff.name]}; if the plant is meant so, use "
        f"Solver(physics_dt=...) <= {stiff.advice:.3g} s"
    )


def check_stiffness(packed, solver: Solver) -> None:
    """Refuse a plant whose fastest rate ``solver``'s physics step, as given, cannot follow
    stably (:func:`stiffness_factor` above 1): what ``Solver(adaptive=False)`` does.

    Raises
    ------
    ParameterError
        Naming the rate, the branch, the parameters that set it and the largest
        ``physics_dt`` that would do.
    """
    stiff = stiffness_factor(packed, solver)
    if stiff.factor > 1:
        raise _refusal(stiff, solver, " and Solver.adaptive is False")


def solver_for(packed: PackedPlant | Sequence[PackedPlant], solver: Solver, *,
               warn: bool = True) -> Solver:
    """The solver a run of the packed plant(s) takes: ``solver`` if its physics step can
    follow every plant, else (``solver.adaptive``) ``solver.refined(f)`` with f the
    smallest whole factor that can follow them all.

    A batch takes one step, the finest any of its plants needs: the kernels step every
    row alike, and a refined row costs what it costs on its own, so a batch with one stiff
    plant in K runs at up to f times its cost (``docs/reliability.md``).

    Parameters
    ----------
    packed
        One packed plant, or the packed plants of a batch (at ``solver``'s control period).
    solver
        The solver asked for; its ``physics_dt`` (s) is the coarsest step taken.
    warn
        Say a refinement with a :class:`~pneuma_gym.errors.StepRefinedWarning` (one per
        call, naming the plant that needs it most; Python shows a message once). Callers
        that refine the same source repeatedly (the episodes of an env) warn once.

    Returns
    -------
    Solver
        ``solver`` itself, or a copy with a finer ``physics_dt`` (everything else kept).

    Raises
    ------
    ParameterError
        ``solver.adaptive`` is False and a plant needs a finer step, or a plant needs a
        refinement beyond MAX_REFINEMENT (:func:`check_stiffness`'s message).
    """
    plants = [packed] if isinstance(packed, PackedPlant) else list(packed)
    worst, row = Stiffness(1, 0.0, math.inf, "", 0, solver.physics_dt), 0
    needing = 0
    for j, pk in enumerate(plants):
        stiff = stiffness_factor(pk, solver)
        needing += stiff.factor > 1
        if stiff.factor > worst.factor:
            worst, row = stiff, j
    if worst.factor == 1:
        return solver
    if not solver.adaptive:
        raise _refusal(worst, solver, " and Solver.adaptive is False")
    if worst.factor > MAX_REFINEMENT:
        raise _refusal(worst, solver, f", even at a step {MAX_REFINEMENT} times finer")
    refined = solver.refined(worst.factor)
    if warn:
        which = (f"plant {row} of a batch of {len(plants)} (plants needing a finer step: "
                 f"{needing}): "
                 if len(plants) > 1 else "")
        warnings.warn(
            f"{which}{worst.describe()}, shorter than Solver.physics_dt = "
            f"{solver.physics_dt:g} s can follow: physics_dt refined {worst.factor}-fold "
            f"to {refined.physics_dt:.4g} s ({refined.substeps} physics steps per control "
            f"period; the run takes up to {worst.factor} times as long). "
            f"Solver(adaptive=False) refuses such a plant instead",
            StepRefinedWarning, stacklevel=1)  # one place: each text is shown once
    return refined


def pack_for(params, solver: Solver) -> PackedPlant:
    """``params`` packed for the kernels at ``solver``'s control period; the step a run
    of it takes is :func:`solver_for`'s.

    Raises
    ------
    ParameterError
        From the packing's checks (sensor rates).
    """
    return pack(params, solver.control_period)


def pack_with_solver(params, solver: Solver, *, warn: bool = True
                     ) -> tuple[PackedPlant, Solver]:
    """``params`` packed (:func:`pack_for`) and the solver its run takes
    (:func:`solver_for`): the one way a run or an env episode gets its packed plant and
    step, so none starts on a plant its step cannot follow.

    Raises
    ------
    ParameterError
        From the packing's checks, or :func:`solver_for`'s refusal.
    """
    packed = pack_for(params, solver)
    return packed, solver_for(packed, solver, warn=warn)


#: Most mode events resolved exactly within one physics step; after them, the modes are
#: updated at the end of every segment instead (:func:`update_modes`, first order).
MAX_EVENTS_PER_STEP = 8
#: Most Runge-Kutta segments in one physics step (splits, events and edge corners); the
#: last takes whatever remains of the step (a safeguard no test trajectory reaches).
MAX_SEGMENTS = 2 * MAX_SPLIT + 64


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

    After MAX_EVENTS_PER_STEP events (a light leg chattering between stick and slip) the
    segments keep their lengths, and :func:`update_modes` applies at the end of each what
    it crossed. After MAX_SEGMENTS segments the rest of the step is taken in one.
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
        locate = events < MAX_EVENTS_PER_STEP
        seg = remaining
        if it < MAX_SEGMENTS - 1:
            seg = min(remaining, dt / split_count(y, mode, u, cp, gp, dt, rate_dt, method))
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
            remaining -= seg
            if remaining <= 1e-15 * dt:
                break
            update_modes(y, mode, cp, mass, coupled, force, acc, lam, work, impact)
            continue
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
    """Status code (layout.STATUS_*) of a state: finite, pressures in (0, P_MAX_FACTOR p_s),
    positions in their strokes."""
    p_max = plant_layout.P_MAX_FACTOR * gp[plant_layout.G_P_SUPPLY]
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return plant_layout.STATUS_NONFINITE
    for c in range(3):
        b = c * plant_layout.N_CYL_STATE
        for k in (plant_layout.S_P_CAP, plant_layout.S_P_ROD):
            if not 0.0 < y[b + k] < p_max:
                return plant_layout.STATUS_PRESSURE
        if abs(y[b + plant_layout.S_X]) > cp[c, plant_layout.C_HALF_STROKE] * (1.0 + 1e-9):
            return plant_layout.STATUS_POSITION
    if gp[plant_layout.G_LINE_VOLUME] > 0.0 and not 0.0 < y[plant_layout.S_P_LINE] < p_max:
        return plant_layout.STATUS_PRESSURE
    return plant_layout.STATUS_OK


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
