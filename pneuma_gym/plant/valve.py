"""Valve mass flow (Sanville, corrected Eq. 13; ISO 6358) and the 5/3 spool edge map.

Compiled with numba; every function is scalar and allocation-free so that it can run inside
the closed-loop kernel.

Correction to the paper. Eq. 13 as printed has wrong exponents. The form used here
(Sanville 1971; Richer & Hurmuzlu 2000, Eq. 2), with upstream pressure p_up, downstream
p_dn, r = p_dn/p_up and effective area C_f A_v:

* choked, r <= P_cr:   m = C_f A_v C1 p_up / sqrt(T)
* subsonic, r > P_cr:  m = C_f A_v p_up / sqrt(T) sqrt(2k/(R(k-1)) (r^(2/k) - r^((k+1)/k)))

with C1 = sqrt(k/R (2/(k+1))^((k+1)/(k-1))) and P_cr = (2/(k+1))^(k/(k-1)) ~ 0.528. The two
branches meet exactly at P_cr, where the subsonic curve peaks.

Regularisation. The subsonic slope dm/dr is unbounded as r -> 1, which makes a fixed-step
explicit integrator chatter near equal pressures. Above ``laminar_ratio`` (default 0.999)
the flow is continued linearly to zero at r = 1 (a laminar segment, as ISO 6358 and
Simscape do). Flow is exactly zero at r = 1 and changes sign when the pressures swap.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.plant import layout as L

#: Density of air at ISO 8778 reference conditions (20 degC, 100 kPa), kg/m^3.
RHO_ANR = 1.185
#: ISO 8778 reference temperature, K.
T_ANR = 293.15


def sanville_phi(r: float, k: float, gas_constant: float) -> float:
    """Sanville subsonic flow function sqrt(2k/(R(k-1)) (r^(2/k) - r^((k+1)/k))), s K^0.5/m."""
    return math.sqrt(2.0 * k / (gas_constant * (k - 1.0)) * (r ** (2.0 / k) - r ** ((k + 1.0) / k)))


def iso6358_phi(r: float, b: float) -> float:
    """ISO 6358 subsonic factor sqrt(1 - ((r - b)/(1 - b))^2)."""
    z = (r - b) / (1.0 - b)
    return math.sqrt(max(0.0, 1.0 - z * z))


def psi_exact(r: np.ndarray, k: float) -> np.ndarray:
    """(r^(2/k) - r^((k+1)/k)) / (1 - r), written to stay accurate as r -> 1 (where it
    tends to (k - 1)/k): the smooth factor of the squared Sanville flow function."""
    return -(r ** (2.0 / k)) * np.expm1((k - 1.0) / k * np.log(r)) / (1.0 - r)


@functools.lru_cache(maxsize=64)
def psi_coefficients(k: float) -> tuple[float, float, np.ndarray]:
    """(centre, 1/half-width, coefficients) of a degree-PSI_DEGREE power series in
    s = (r - centre)/half-width for :func:`psi_exact` on [P_cr, 1].

    Interpolated at Chebyshev points; the relative error is below 2e-14 for every k the
    parameters allow (1.01..2), far below the model's own accuracy, and the series is
    checked against the exact function here (a ValueError if it were not). Cached per k
    (the fit and its check take ~1 ms, and every plant of a batch is packed); the
    returned array is read-only.
    """
    p_cr = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    centre, half = 0.5 * (p_cr + 1.0), 0.5 * (1.0 - p_cr)
    n = 4 * (L.PSI_DEGREE + 1)
    nodes = np.cos(np.pi * (np.arange(n) + 0.5) / n)
    cheb = np.polynomial.chebyshev.chebfit(nodes, psi_exact(centre + half * nodes, k),
                                           L.PSI_DEGREE)
    coef = np.polynomial.chebyshev.cheb2poly(cheb)
    r = np.linspace(p_cr, 1.0 - 1e-6, 4001)
    err = np.abs(np.polynomial.polynomial.polyval((r - centre) / half, coef)
                 / psi_exact(r, k) - 1.0).max()
    if not err < 1e-13:
        raise ValueError(f"subsonic flow polynomial for k = {k} is off by {err:.1e}")
    coef.setflags(write=False)
    return centre, 1.0 / half, coef


@njit(cache=True, error_model="numpy", inline="always")
def subsonic_psi(r: float, gp) -> float:
    """psi(r) = (r^(2/k) - r^((k+1)/k)) / (1 - r) for P_cr <= r <= 1 (dimensionless).

    The Sanville subsonic flow function is sqrt(2k/(R(k-1)) (1 - r) psi(r)); psi is
    smooth on [P_cr, 1], so a degree-16 power series (:func:`psi_coefficients`, Estrin's
    scheme; the code below is written for PSI_DEGREE = 16) replaces the pow() call of
    the closed form, the most expensive operation of the right-hand side, at a relative
    error < 2e-14 (the open-loop benchmark runs ~4 % faster, a closed-loop evaluation ~8 %).
    """
    s = (r - gp[L.G_PSI_CENTRE]) * gp[L.G_PSI_INV_HALF]
    c = L.G_PSI
    s2 = s * s
    s4 = s2 * s2
    s8 = s4 * s4
    a0 = gp[c] + gp[c + 1] * s + (gp[c + 2] + gp[c + 3] * s) * s2
    a1 = gp[c + 4] + gp[c + 5] * s + (gp[c + 6] + gp[c + 7] * s) * s2
    a2 = gp[c + 8] + gp[c + 9] * s + (gp[c + 10] + gp[c + 11] * s) * s2
    a3 = gp[c + 12] + gp[c + 13] * s + (gp[c + 14] + gp[c + 15] * s) * s2
    return a0 + a1 * s4 + (a2 + a3 * s4) * s8 + gp[c + 16] * s8 * s8


@njit(cache=True, error_model="numpy", inline="always")
def sanville_flow(p_up: float, p_dn: float, area: float, gp) -> float:
    """Sanville mass flow (kg/s) from p_up to p_dn (Pa, p_up >= p_dn) through ``area`` (m^2).

    ``gp`` holds the precomputed constants (C1, P_cr, 1/sqrt(T), 1/k, ...), see
    :func:`pneuma_gym.plant.pack.pack`.
    """
    base = area * p_up * gp[L.G_INV_SQRT_T]
    if p_dn <= gp[L.G_PCR] * p_up:  # choked; no division needed
        return base * gp[L.G_C1]
    r = p_dn / p_up
    if r < gp[L.G_LAMINAR]:
        return base * gp[L.G_SUBSONIC_COEF] * math.sqrt((1.0 - r) * subsonic_psi(r, gp))
    return base * gp[L.G_LAMINAR_SLOPE] * (1.0 - r)


@njit(cache=True, error_model="numpy", inline="always")
def iso6358_flow(p_up: float, p_dn: float, conductance: float, gp) -> float:
    """ISO 6358 mass flow (kg/s): m = C rho_ANR p_up sqrt(T_ANR/T) phi(r).

    ``conductance`` is the sonic conductance C in m^3/(s Pa) (ANR) of the open edge; phi = 1
    for r <= b, sqrt(1 - ((r - b)/(1 - b))^2) above, continued linearly to zero above
    ``laminar_ratio``.
    """
    r = p_dn / p_up
    base = conductance * RHO_ANR * math.sqrt(T_ANR) * p_up * gp[L.G_INV_SQRT_T]
    b = gp[L.G_ISO_B]
    if r <= b:
        return base
    if r < gp[L.G_LAMINAR]:
        z = (r - b) * gp[L.G_ISO_INV_1MB]
        return base * math.sqrt(1.0 - z * z)
    return base * gp[L.G_ISO_LAMINAR_SLOPE] * (1.0 - r)


@njit(cache=True, error_model="numpy", inline="always")
def signed_flow(p_a: float, p_b: float, area: float, gp) -> float:
    """Mass flow (kg/s) from port a to port b, negative when it runs b -> a.

    ``gp`` is the packed global parameter vector (see :mod:`pneuma_gym.plant.layout`);
    ``area`` the effective area (m^2) of this metering edge.
    """
    if area <= 0.0 or p_a == p_b:
        return 0.0
    if p_a > p_b:
        up, dn, sign = p_a, p_b, 1.0
    else:
        up, dn, sign = p_b, p_a, -1.0
    if gp[L.G_FLOW_MODEL] == 0.0:
        return sign * sanville_flow(up, dn, area, gp)
    return sign * iso6358_flow(up, dn, area * gp[L.G_ISO_C_PER_AREA], gp)


@njit(cache=True, error_model="numpy", inline="always")
def edge_opening(s: float, underlap: float) -> float:
    """Open fraction (0..1) of one metering edge at signed spool position ``s``.

    ``clip((s + underlap)/(1 + underlap), 0, 1)``: fully open at s = 1, closed for
    s <= -underlap, leaking ``underlap/(1 + underlap)`` at the centre.
    """
    f = (s + underlap) / (1.0 + underlap)
    if f < 0.0:
        return 0.0
    if f > 1.0:
        return 1.0
    return f
