"""Build the packed arrays of :mod:`pneuma_gym.plant.layout` from :class:`PlantParams`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from pneuma_gym.errors import ParameterError
from pneuma_gym.params import PlantParams
from pneuma_gym.plant import layout as L
from pneuma_gym.plant.valve import (
    RHO_ANR,
    T_ANR,
    edge_opening,
    iso6358_phi,
    psi_coefficients,
    sanville_phi,
    signed_flow,
)


@dataclass(frozen=True)
class PackedPlant:
    """Arrays for the compiled kernels.

    ``cyl`` (3, N_CYL_PARAMS), ``glob`` (N_GLOBAL_PARAMS,), ``mass`` (3, 3) leg-space mass
    matrix in kg, ``coupled`` True when ``mass`` has off-diagonal terms (rigid plate).
    """

    cyl: np.ndarray
    glob: np.ndarray
    mass: np.ndarray
    coupled: bool


def sanville_constants(k: float, gas_constant: float) -> tuple[float, float]:
    """(C1, P_cr) of the Sanville flow law for heat-capacity ratio ``k``."""
    c1 = math.sqrt(k / gas_constant * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))
    p_cr = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    return c1, p_cr


def leg_mass_matrix(params: PlantParams) -> np.ndarray:
    """(3, 3) leg-space mass matrix, kg: pistons + payloads, plus the plate if enabled.

    Plate: kinetic energy 1/2 (I_xx alpha'^2 + I_yy beta'^2 + m h'^2) with the small-angle
    map (beta, alpha, h) ~ A H of Eq. 9, giving A^T diag(I_yy, I_xx, m) A.
    """
    m = np.diag([params.cylinder.piston_mass + b.payload for b in params.branches])
    if params.plate.enabled:
        r = params.geometry.radius
        a = np.array([[-2.0, 1.0, 1.0], [0.0, math.sqrt(3.0), -math.sqrt(3.0)],
                      [1.0, 1.0, 1.0]]) / np.array([[3.0 * r], [3.0 * r], [3.0]])
        d = np.diag([params.plate.inertia_yy, params.plate.inertia_xx, params.plate.mass])
        m = m + a.T @ d @ a
    return m


def pack(params: PlantParams, control_period: float = 1e-3) -> PackedPlant:
    """Pack ``params`` for a kernel running at ``control_period`` (s)."""
    gas, sup, valve, cyl, fr, sen = (params.gas, params.supply, params.valve, params.cylinder,
                                     params.friction, params.sensors)
    c1, p_cr = sanville_constants(gas.heat_capacity_ratio, gas.gas_constant)
    g = np.zeros(L.N_GLOBAL_PARAMS)
    g[L.G_R] = gas.gas_constant
    g[L.G_K] = gas.heat_capacity_ratio
    g[L.G_T] = gas.temperature
    g[L.G_ALPHA_IN] = gas.alpha_in
    g[L.G_ALPHA_OUT] = gas.alpha_out
    g[L.G_ALPHA_VOL] = gas.alpha_volume
    g[L.G_P_ATM] = sup.atmospheric_pressure
    g[L.G_P_SUPPLY] = sup.pressure
    g[L.G_LINE_VOLUME] = sup.line_volume
    g[L.G_FEED_AREA] = sup.feed_area
    g[L.G_GRAVITY] = cyl.gravity
    g[L.G_FLOW_MODEL] = 0.0 if valve.flow_model == "sanville" else 1.0
    g[L.G_LAMINAR] = valve.laminar_ratio
    # ISO 6358: C per unit effective area; by default the choked flows of both laws agree
    if valve.sonic_conductance > 0.0:
        if valve.effective_area <= 0.0:
            raise ParameterError("Valve.sonic_conductance needs Valve.effective_area > 0 "
                                 "(it scales the conductance with the spool opening)")
        g[L.G_ISO_C_PER_AREA] = valve.sonic_conductance / valve.effective_area
    else:
        g[L.G_ISO_C_PER_AREA] = c1 / (RHO_ANR * math.sqrt(T_ANR))
    g[L.G_ISO_B] = valve.iso_critical_ratio
    g[L.G_C1] = c1
    g[L.G_PCR] = p_cr
    g[L.G_POS_NOISE] = sen.position_noise
    g[L.G_POS_RES] = sen.position_resolution
    # a sensor at least as fast as the loop is read every tick (its latest sample); a
    # slower one must divide the control rate and is held between its samples
    decim = max(1.0, 1.0 / (sen.position_rate * control_period))
    if abs(decim - round(decim)) > 1e-6 * decim:
        raise ParameterError(
            f"Sensors.position_rate = {sen.position_rate} Hz must divide the control rate "
            f"{1.0 / control_period:g} Hz (rate = control rate / N for a whole N) or be "
            "at least the control rate"
        )
    g[L.G_POS_DECIM] = float(round(decim))
    g[L.G_P_NOISE] = sen.pressure_noise
    g[L.G_P_RES] = sen.pressure_resolution
    k, rl = gas.heat_capacity_ratio, valve.laminar_ratio
    g[L.G_INV_SQRT_T] = 1.0 / math.sqrt(gas.temperature)
    g[L.G_SUBSONIC_COEF] = math.sqrt(2.0 * k / (gas.gas_constant * (k - 1.0)))
    g[L.G_PSI_CENTRE], g[L.G_PSI_INV_HALF], g[L.G_PSI : L.G_PSI + L.PSI_DEGREE + 1] = (
        psi_coefficients(k))
    g[L.G_LAMINAR_SLOPE] = sanville_phi(rl, k, gas.gas_constant) / (1.0 - rl)
    b = valve.iso_critical_ratio
    if rl <= b:
        raise ParameterError(f"Valve.laminar_ratio = {rl} must exceed "
                             f"Valve.iso_critical_ratio = {b}")
    g[L.G_ISO_LAMINAR_SLOPE] = iso6358_phi(rl, b) / (1.0 - rl)
    g[L.G_ISO_INV_1MB] = 1.0 / (1.0 - b)

    plate_share = params.plate.mass / 3.0 if params.plate.enabled else 0.0
    c = np.zeros((3, L.N_CYL_PARAMS))
    for i, br in enumerate(params.branches):
        c[i, L.C_AREA_CAP] = cyl.area_cap
        c[i, L.C_AREA_ROD_SIDE] = cyl.area_rod_side
        c[i, L.C_AREA_ROD] = cyl.area_rod
        c[i, L.C_HALF_STROKE] = cyl.half_stroke
        c[i, L.C_V0_CAP] = cyl.dead_volume_cap * br.dead_volume_scale
        c[i, L.C_V0_ROD] = cyl.dead_volume_rod * br.dead_volume_scale
        c[i, L.C_MASS] = cyl.piston_mass + br.payload
        c[i, L.C_COULOMB] = fr.coulomb * br.friction_scale
        c[i, L.C_STATIC] = fr.static * br.friction_scale
        c[i, L.C_STRIBECK_V] = fr.stribeck_velocity
        c[i, L.C_VISCOUS] = fr.viscous * br.viscous_scale
        c[i, L.C_VALVE_AREA] = valve.effective_area * br.valve_area_scale
        c[i, L.C_UNDERLAP] = valve.underlap
        c[i, L.C_NULL_OFFSET] = br.null_offset
        c[i, L.C_SPOOL_OMEGA] = 2.0 * math.pi * valve.natural_frequency
        c[i, L.C_SPOOL_ZETA] = valve.damping_ratio
        c[i, L.C_WEIGHT] = (cyl.piston_mass + br.payload + plate_share) * cyl.gravity
        c[i, L.C_P_ATM_FORCE] = sup.atmospheric_pressure * cyl.area_rod
    mass = leg_mass_matrix(params)
    return PackedPlant(cyl=c, glob=g, mass=mass, coupled=bool(params.plate.enabled))


def centred_equilibrium_pressure(packed: PackedPlant, c: int = 0) -> float:
    """Pressure (Pa abs) at which a chamber of leg ``c`` settles with the spool at its null.

    With symmetric underlap the supply edge fills and the exhaust edge drains the chamber;
    the balance a_in m_in = a_out m_out lies at 0.81 p_s for air with a_in = a_out and at
    0.89 p_s with the default exponents (a_in = 1.4 > a_out = 1 favours filling).
    """
    g, cp = packed.glob, packed.cyl
    w = cp[c, L.C_UNDERLAP]
    area = cp[c, L.C_VALVE_AREA] * edge_opening(0.0, w)
    p_s, p_atm = g[L.G_P_SUPPLY], g[L.G_P_ATM]
    if area <= 0.0:
        return 0.5 * (p_s + p_atm)

    def net(p: float) -> float:
        return (g[L.G_ALPHA_IN] * signed_flow(p_s, p, area, g)
                - g[L.G_ALPHA_OUT] * signed_flow(p, p_atm, area, g))

    return float(brentq(net, p_atm * (1 + 1e-9), p_s * (1 - 1e-9), xtol=1e-6))
