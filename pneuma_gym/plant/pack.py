"""Build the packed arrays of :mod:`pneuma_gym.plant.layout` from :class:`PlantParams`.

The compiled kernels take a plant as a :class:`PackedPlant` record, a batch of plants as
a :class:`PlantBatch` (numba reads their fields by name at no cost). Kernels compiled
with numba (``njit``) read these records by field position, so this file is hashed with
the kernel sources (:mod:`pneuma_gym.kernel_cache`): reordering the fields recompiles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.optimize import brentq

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.errors import ParameterError
from pneuma_gym.kinematics import A_matrix
from pneuma_gym.params import PlantParams, critical_pressure_ratio
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.valve import (
    RHO_ANR,
    T_ANR,
    edge_opening,
    iso6358_phi,
    psi_coefficients,
    sanville_phi,
    signed_flow,
)


class PackedPlant(NamedTuple):
    """One plant as the compiled kernels take it.

    ``cyl`` (3, N_CYL_PARAMS) per-cylinder parameters, ``glob`` (N_GLOBAL_PARAMS,)
    global parameters (layout.C_* and layout.G_*), ``mass`` (3, 3) leg-space mass matrix
    in kg, ``coupled`` True when ``mass`` has off-diagonal terms (rigid plate).
    """

    cyl: np.ndarray
    glob: np.ndarray
    mass: np.ndarray
    coupled: bool


class PlantBatch(NamedTuple):
    """J plants stacked for the batched kernels: the fields of :class:`PackedPlant` with a
    leading axis J (``cyl`` (J, 3, N_CYL_PARAMS), ``glob`` (J, N_GLOBAL_PARAMS), ``mass``
    (J, 3, 3) kg, ``coupled`` (J,) bool); plant j is :func:`plant_row` (batch, j)."""

    cyl: np.ndarray
    glob: np.ndarray
    mass: np.ndarray
    coupled: np.ndarray


def stack_packed(packed: Sequence[PackedPlant]) -> PlantBatch:
    """Stack packed plants (J of them, J >= 1) into the batch the kernels take."""
    return PlantBatch(np.stack([p.cyl for p in packed]), np.stack([p.glob for p in packed]),
                      np.stack([p.mass for p in packed]),
                      np.array([p.coupled for p in packed]))


@njit(cache=True, error_model="numpy", inline="always")
def plant_row(cyl, glob, mass, coupled, j: int) -> PackedPlant:
    """Plant ``j`` of the fields of a :class:`PlantBatch` as a :class:`PackedPlant` of
    views (for compiled code; the batched kernels call it per job)."""
    return PackedPlant(cyl[j], glob[j], mass[j], coupled[j])


def sanville_constants(k: float, gas_constant: float) -> tuple[float, float]:
    """(C1, P_cr) of the Sanville flow law for heat-capacity ratio ``k``.

    C1 = sqrt(k/R (2/(k+1))^((k+1)/(k-1))) in s K^0.5/m; P_cr the critical pressure
    ratio (2/(k+1))^(k/(k-1)) (:func:`pneuma_gym.params.critical_pressure_ratio`).
    """
    c1 = math.sqrt(k / gas_constant * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))
    return c1, critical_pressure_ratio(k)


def leg_mass_matrix(params: PlantParams) -> np.ndarray:
    """(3, 3) leg-space mass matrix, kg: pistons + payloads, plus the plate if enabled.

    Plate: kinetic energy 1/2 (I_xx alpha'^2 + I_yy beta'^2 + m h'^2) with the small-angle
    map (beta, alpha, h) ~ A H of Eq. 9 (:func:`pneuma_gym.kinematics.A_matrix`), giving
    A^T diag(I_yy, I_xx, m) A.
    """
    m = np.diag([params.cylinder.piston_mass + b.payload for b in params.branches])
    if params.plate.enabled:
        a = A_matrix(params.geometry.radius)
        d = np.diag([params.plate.inertia_yy, params.plate.inertia_xx, params.plate.mass])
        m = m + a.T @ d @ a
    return m


def pack(params: PlantParams, control_period: float = 1e-3) -> PackedPlant:
    """Pack ``params`` for a kernel running at ``control_period`` (s)."""
    gas, sup, valve, cyl, fr, sen = (params.gas, params.supply, params.valve, params.cylinder,
                                     params.friction, params.sensors)
    c1, p_cr = sanville_constants(gas.heat_capacity_ratio, gas.gas_constant)
    g = np.zeros(plant_layout.N_GLOBAL_PARAMS)
    g[plant_layout.G_R] = gas.gas_constant
    g[plant_layout.G_K] = gas.heat_capacity_ratio
    g[plant_layout.G_T] = gas.temperature
    g[plant_layout.G_ALPHA_IN] = gas.alpha_in
    g[plant_layout.G_ALPHA_OUT] = gas.alpha_out
    g[plant_layout.G_ALPHA_VOL] = gas.alpha_volume
    g[plant_layout.G_P_ATM] = sup.atmospheric_pressure
    g[plant_layout.G_P_SUPPLY] = sup.pressure
    g[plant_layout.G_LINE_VOLUME] = sup.line_volume
    g[plant_layout.G_FEED_AREA] = sup.feed_area
    g[plant_layout.G_FLOW_MODEL] = 0.0 if valve.flow_model == "sanville" else 1.0
    g[plant_layout.G_LAMINAR] = valve.laminar_ratio
    # ISO 6358: C per unit effective area; by default the choked flows of both laws agree
    if valve.sonic_conductance > 0.0:
        if valve.effective_area <= 0.0:
            raise ParameterError("Valve.sonic_conductance needs Valve.effective_area > 0 "
                                 "(it scales the conductance with the spool opening)")
        g[plant_layout.G_ISO_C_PER_AREA] = valve.sonic_conductance / valve.effective_area
    else:
        g[plant_layout.G_ISO_C_PER_AREA] = c1 / (RHO_ANR * math.sqrt(T_ANR))
    g[plant_layout.G_ISO_B] = valve.iso_critical_ratio
    g[plant_layout.G_C1] = c1
    g[plant_layout.G_PCR] = p_cr
    g[plant_layout.G_POS_NOISE] = sen.position_noise
    g[plant_layout.G_POS_RES] = sen.position_resolution
    # a sensor at least as fast as the loop is read every tick (its latest sample); a
    # slower one must divide the control rate and is held between its samples
    decim = max(1.0, 1.0 / (sen.position_rate * control_period))
    if abs(decim - round(decim)) > 1e-6 * decim:
        raise ParameterError(
            f"Sensors.position_rate = {sen.position_rate} Hz must divide the control rate "
            f"{1.0 / control_period:g} Hz (rate = control rate / N for a whole N) or be "
            "at least the control rate"
        )
    g[plant_layout.G_POS_DECIM] = float(round(decim))
    g[plant_layout.G_P_NOISE] = sen.pressure_noise
    g[plant_layout.G_P_RES] = sen.pressure_resolution
    k, rl = gas.heat_capacity_ratio, valve.laminar_ratio
    g[plant_layout.G_INV_SQRT_T] = 1.0 / math.sqrt(gas.temperature)
    g[plant_layout.G_SUBSONIC_COEF] = math.sqrt(2.0 * k / (gas.gas_constant * (k - 1.0)))
    psi_series = slice(plant_layout.G_PSI, plant_layout.G_PSI + plant_layout.PSI_DEGREE + 1)
    g[plant_layout.G_PSI_CENTRE], g[plant_layout.G_PSI_INV_HALF], g[psi_series] = (
        psi_coefficients(k))
    g[plant_layout.G_LAMINAR_SLOPE] = sanville_phi(rl, k, gas.gas_constant) / (1.0 - rl)
    b = valve.iso_critical_ratio
    if rl <= b:
        raise ParameterError(f"Valve.laminar_ratio = {rl} must exceed "
                             f"Valve.iso_critical_ratio = {b}")
    g[plant_layout.G_ISO_LAMINAR_SLOPE] = iso6358_phi(rl, b) / (1.0 - rl)
    g[plant_layout.G_ISO_INV_1MB] = 1.0 / (1.0 - b)
    # the steepest flow per pressure difference either law reaches (its laminar segment):
    # it bounds the chambers' pressure rates in the integrator's split rule
    if valve.flow_model == "sanville":
        g[plant_layout.G_CONDUCTANCE] = (g[plant_layout.G_LAMINAR_SLOPE]
                                         * g[plant_layout.G_INV_SQRT_T])
    else:
        g[plant_layout.G_CONDUCTANCE] = (g[plant_layout.G_ISO_C_PER_AREA] * RHO_ANR
                                         * math.sqrt(T_ANR) * g[plant_layout.G_ISO_LAMINAR_SLOPE]
                                         * g[plant_layout.G_INV_SQRT_T])

    plate_share = params.plate.mass / 3.0 if params.plate.enabled else 0.0
    c = np.zeros((3, plant_layout.N_CYL_PARAMS))
    for i, br in enumerate(params.branches):
        c[i, plant_layout.C_AREA_CAP] = cyl.area_cap
        c[i, plant_layout.C_AREA_ROD_SIDE] = cyl.area_rod_side
        c[i, plant_layout.C_AREA_ROD] = cyl.area_rod
        c[i, plant_layout.C_HALF_STROKE] = cyl.half_stroke
        c[i, plant_layout.C_V0_CAP] = cyl.dead_volume_cap * br.dead_volume_scale
        c[i, plant_layout.C_V0_ROD] = cyl.dead_volume_rod * br.dead_volume_scale
        c[i, plant_layout.C_MASS] = cyl.piston_mass + br.payload
        c[i, plant_layout.C_COULOMB] = fr.coulomb * br.friction_scale
        c[i, plant_layout.C_STATIC] = fr.static * br.friction_scale
        c[i, plant_layout.C_STRIBECK_V] = fr.stribeck_velocity
        c[i, plant_layout.C_VISCOUS] = fr.viscous * br.viscous_scale
        c[i, plant_layout.C_VALVE_AREA] = valve.effective_area * br.valve_area_scale
        c[i, plant_layout.C_UNDERLAP] = valve.underlap
        c[i, plant_layout.C_NULL_OFFSET] = br.null_offset
        c[i, plant_layout.C_SPOOL_OMEGA] = 2.0 * math.pi * valve.natural_frequency
        c[i, plant_layout.C_SPOOL_ZETA] = valve.damping_ratio
        c[i, plant_layout.C_WEIGHT] = (cyl.piston_mass + br.payload + plate_share) * cyl.gravity
        c[i, plant_layout.C_P_ATM_FORCE] = sup.atmospheric_pressure * cyl.area_rod
        c[i, plant_layout.C_INV_MASS] = 1.0 / c[i, plant_layout.C_MASS]
        c[i, plant_layout.C_INV_1P_UNDERLAP] = 1.0 / (1.0 + valve.underlap)
        c[i, plant_layout.C_CHAMBER_FLOW] = (
            gas.gas_constant * gas.temperature * max(gas.alpha_in, gas.alpha_out)
            * g[plant_layout.G_CONDUCTANCE] * c[i, plant_layout.C_VALVE_AREA])
    if sup.line_volume > 0.0:
        # the line relaxes through the regulator orifice and the valves' supply edges
        # (at most the full area of each valve)
        area = sup.feed_area + c[:, plant_layout.C_VALVE_AREA].sum()
        g[plant_layout.G_LINE_RATE] = (gas.gas_constant * gas.temperature
                                       * g[plant_layout.G_CONDUCTANCE] * area / sup.line_volume)
    mass = leg_mass_matrix(params)
    return PackedPlant(cyl=c, glob=g, mass=mass, coupled=bool(params.plate.enabled))


def centred_equilibrium_pressure(packed: PackedPlant, c: int = 0) -> float:
    """Pressure (Pa abs) at which a chamber of leg ``c`` settles with the spool at its null.

    With symmetric underlap the supply edge fills and the exhaust edge drains the chamber;
    the balance a_in m_in = a_out m_out lies at 0.81 p_s for air with a_in = a_out and at
    0.89 p_s with the default exponents (a_in = 1.4 > a_out = 1 favours filling).
    """
    global_params, cyl_params = packed.glob, packed.cyl
    underlap = cyl_params[c, plant_layout.C_UNDERLAP]
    area = cyl_params[c, plant_layout.C_VALVE_AREA] * edge_opening(0.0, underlap)
    p_s, p_atm = global_params[plant_layout.G_P_SUPPLY], global_params[plant_layout.G_P_ATM]
    if area <= 0.0:
        return 0.5 * (p_s + p_atm)

    def net(p: float) -> float:
        return (global_params[plant_layout.G_ALPHA_IN] * signed_flow(p_s, p, area, global_params)
                - global_params[plant_layout.G_ALPHA_OUT]
                * signed_flow(p, p_atm, area, global_params))

    return float(brentq(net, p_atm * (1 + 1e-9), p_s * (1 - 1e-9), xtol=1e-6))
