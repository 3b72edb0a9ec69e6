"""Valve flow physics (pneuma_gym.plant.valve): docs/model.md section 4 sanity checks.

The compiled flow functions are called directly with the packed global parameter vector
``glob`` of :func:`pneuma_gym.plant.pack`, so these tests check exactly what the kernels
compute. Pressures are absolute (Pa), flows in kg/s, areas in m^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pneuma_gym.params import Gas, PlantParams, Valve, critical_pressure_ratio, preset
from pneuma_gym.plant import InitialState, initial_state, pack, simulate_open_loop
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.dynamics import rhs
from pneuma_gym.plant.pack import sanville_constants
from pneuma_gym.plant.valve import (
    RHO_ANR,
    edge_opening,
    iso6358_flow,
    psi_coefficients,
    sanville_flow,
    sanville_phi,
    signed_flow,
)

GP = pack(preset("ideal")).glob
GP_ISO = pack(preset("ideal").replace(valve={"flow_model": "iso6358"})).glob
AREA = 1.0e-6  # m^2, an arbitrary open edge
P_UP = 5.0e5  # Pa abs


def _glob(k: float = 1.4, **valve: object) -> np.ndarray:
    alphas = {"alpha_in": min(1.4, k), "alpha_out": 1.0, "alpha_volume": min(1.2, k)}
    return pack(preset("ideal").replace(gas={"heat_capacity_ratio": k, **alphas},
                                        valve=valve)).glob


def _sanville_reference(p_up: float, p_dn: float, area: float, k: float = 1.4,
                        gas_constant: float = 287.0, temp: float = 293.15) -> float:
    """The corrected Eq. 13 of docs/model.md section 4, written out independently."""
    r = p_dn / p_up
    p_cr = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    if r <= p_cr:
        c1 = math.sqrt(k / gas_constant * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))
        return area * c1 * p_up / math.sqrt(temp)
    return area * p_up / math.sqrt(temp) * math.sqrt(
        2.0 * k / (gas_constant * (k - 1.0)) * (r ** (2.0 / k) - r ** ((k + 1.0) / k))
    )


# ----------------------------------------------------------------- Sanville law


@pytest.mark.parametrize("k", [1.01, 1.3, 1.4, 1.67, 2.0])
def test_one_critical_ratio_everywhere(k: float) -> None:
    """Gas.critical_ratio, the packed P_cr, the Sanville constants and the subsonic series'
    interval all use (2/(k+1))^(k/(k-1)), bit for bit (not the paper's rounded 0.528)."""
    p_cr = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    gas = Gas(heat_capacity_ratio=k, alpha_in=min(1.4, k), alpha_volume=min(1.2, k))
    assert critical_pressure_ratio(k) == p_cr == gas.critical_ratio
    assert _glob(k)[plant_layout.G_PCR] == p_cr
    assert sanville_constants(k, 287.0)[1] == p_cr
    centre, inv_half, _ = psi_coefficients(k)
    assert centre == 0.5 * (p_cr + 1.0) and inv_half == 1.0 / (0.5 * (1.0 - p_cr))


def test_constants_of_air() -> None:
    assert GP[plant_layout.G_PCR] == pytest.approx(0.528282, abs=1e-6)
    assert GP[plant_layout.G_C1] == pytest.approx(0.0404184, rel=1e-6)  # s K^0.5 / m
    # C1 is the subsonic flow function evaluated at the critical ratio
    assert sanville_phi(GP[plant_layout.G_PCR], 1.4, 287.0) == pytest.approx(
        GP[plant_layout.G_C1], rel=1e-14)


@pytest.mark.parametrize("r", [0.05, 0.3, 0.5, 0.528, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.998])
def test_sanville_matches_the_corrected_eq13(r: float) -> None:
    """Below the laminar segment the flow is exactly the (corrected) Sanville law."""
    got = sanville_flow(P_UP, r * P_UP, AREA, GP)
    assert got == pytest.approx(_sanville_reference(P_UP, r * P_UP, AREA), rel=1e-12)


@pytest.mark.parametrize("k", [1.3, 1.4, 1.67])
def test_choked_subsonic_continuity_at_critical_ratio(k: float) -> None:
    """The choked and subsonic branches meet at P_cr (relative jump < 1e-9)."""
    gp = _glob(k)
    p_cr = gp[plant_layout.G_PCR]
    below = sanville_flow(P_UP, P_UP * p_cr * (1.0 - 1e-13), AREA, gp)  # choked branch
    above = sanville_flow(P_UP, P_UP * p_cr * (1.0 + 1e-13), AREA, gp)  # subsonic branch
    assert abs(above - below) / below < 1e-9


@pytest.mark.parametrize("k", [1.3, 1.4, 1.67])
def test_subsonic_curve_peaks_at_critical_ratio(k: float) -> None:
    """The subsonic flow function has its maximum at P_cr: choking is where it would turn
    over (the flow at P_cr is >= the flow at any nearby ratio on either side)."""
    gp = _glob(k)
    p_cr = gp[plant_layout.G_PCR]
    peak = sanville_phi(p_cr, k, 287.0)
    for d in (1e-1, 1e-2, 1e-3, 1e-4):
        assert sanville_phi(p_cr - d, k, 287.0) < peak
        assert sanville_phi(p_cr + d, k, 287.0) < peak
    at = sanville_flow(P_UP, P_UP * p_cr, AREA, gp)
    offsets = np.geomspace(1e-6, 0.3, 20)
    for r in np.concatenate([p_cr - offsets, p_cr + offsets]):
        assert at >= sanville_flow(P_UP, P_UP * r, AREA, gp) * (1.0 - 1e-15)


@pytest.mark.parametrize("gp", [GP, GP_ISO], ids=["sanville", "iso6358"])
def test_zero_flow_at_equal_pressures(gp: np.ndarray) -> None:
    for p in (1.01325e5, 3.0e5, 7.013e5):
        assert signed_flow(p, p, AREA, gp) == 0.0
    assert sanville_flow(P_UP, P_UP, AREA, gp) == 0.0
    assert signed_flow(7e5, 1e5, 0.0, gp) == 0.0  # closed edge


@pytest.mark.parametrize("gp", [GP, GP_ISO], ids=["sanville", "iso6358"])
def test_sign_reverses_when_pressures_swap(gp: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = rng.uniform(1e5, 8e5, 2)
        fwd = signed_flow(a, b, AREA, gp)
        assert fwd == -signed_flow(b, a, AREA, gp)
        assert (fwd > 0.0) == (a > b)
    # also right at the regularised end, r -> 1
    assert signed_flow(5e5, 5e5 * (1 - 1e-9), AREA, gp) == -signed_flow(5e5 * (1 - 1e-9), 5e5,
                                                                         AREA, gp)


@pytest.mark.parametrize("gp", [GP, GP_ISO], ids=["sanville", "iso6358"])
def test_continuity_at_laminar_ratio(gp: np.ndarray) -> None:
    """The laminar segment (regularisation for r -> 1) joins the turbulent law without a
    jump. The turbulent slope there is ~1/(2(1 - r)) ~ 500 relative per unit r, so a
    bracket of 2e-13 in r moves the flow by ~1e-10 relative."""
    rl = gp[plant_layout.G_LAMINAR]
    below = signed_flow(P_UP, P_UP * rl * (1.0 - 1e-13), AREA, gp)
    above = signed_flow(P_UP, P_UP * rl * (1.0 + 1e-13), AREA, gp)
    assert abs(above - below) / below < 1e-9


@pytest.mark.parametrize("gp", [GP, GP_ISO], ids=["sanville", "iso6358"])
def test_laminar_segment_is_linear_with_finite_slope(gp: np.ndarray) -> None:
    """Above laminar_ratio the flow is linear in (1 - r), so dm/dr stays bounded at r = 1."""
    rl = gp[plant_layout.G_LAMINAR]
    rs = np.linspace(rl + 1e-6, 1.0 - 1e-9, 7)
    flows = np.array([signed_flow(P_UP, P_UP * r, AREA, gp) for r in rs])
    slopes = flows / (1.0 - rs)
    np.testing.assert_allclose(slopes, slopes[0], rtol=1e-6)


def test_flow_decreases_monotonically_from_critical_ratio_to_one() -> None:
    rs = np.linspace(GP[plant_layout.G_PCR], 1.0, 4001)
    flows = np.array([sanville_flow(P_UP, P_UP * r, AREA, GP) for r in rs])
    assert np.all(np.diff(flows) < 0.0)
    assert flows[-1] == 0.0
    # and constant (choked) below P_cr
    choked = [sanville_flow(P_UP, P_UP * r, AREA, GP)
              for r in np.linspace(0.01, GP[plant_layout.G_PCR], 50)]
    np.testing.assert_allclose(choked, flows[0], rtol=1e-14)


def test_nominal_flow_is_about_100_l_per_min_anr() -> None:
    """Fully open edge, 6 -> 5 bar gauge (7.013e5 -> 6.013e5 Pa abs): the datasheet's
    ~100 l/min ANR (rho_ANR = 1.185 kg/m^3)."""
    m = signed_flow(7.013e5, 6.013e5, Valve().effective_area, GP)
    q_anr = m / RHO_ANR * 60_000.0  # l/min
    assert 85.0 <= q_anr <= 115.0
    # through the packed per-cylinder area too
    cp = pack(preset("ideal")).cyl
    assert signed_flow(7.013e5, 6.013e5, cp[0, plant_layout.C_VALVE_AREA], GP) == m


# ----------------------------------------------------------------- ISO 6358


def test_iso6358_default_has_the_sanville_choked_flow() -> None:
    """By default the sonic conductance C is derived so that choked flows agree."""
    for r in (0.01, 0.1, 0.25, GP_ISO[plant_layout.G_ISO_B]):
        assert signed_flow(P_UP, r * P_UP, AREA, GP_ISO) == pytest.approx(
            signed_flow(P_UP, r * P_UP, AREA, GP), rel=1e-12)


def test_iso6358_explicit_conductance() -> None:
    """An explicit C (m^3/(s Pa) ANR) gives m = C rho_ANR p_up sqrt(T_ANR/T) when choked."""
    c = 7.0e-9
    gp = _glob(flow_model="iso6358", sonic_conductance=c)
    area = Valve().effective_area
    expected = c * RHO_ANR * P_UP * math.sqrt(293.15 / 293.15)
    assert signed_flow(P_UP, 0.1 * P_UP, area, gp) == pytest.approx(expected, rel=1e-12)
    # the conductance scales with the opening of the edge
    assert signed_flow(P_UP, 0.1 * P_UP, 0.5 * area, gp) == pytest.approx(0.5 * expected,
                                                                            rel=1e-12)


@pytest.mark.parametrize("b", [0.2, 0.3, 0.45])
def test_iso6358_continuity_at_b_and_shape(b: float) -> None:
    gp = _glob(flow_model="iso6358", iso_critical_ratio=b)
    cond = AREA * gp[plant_layout.G_ISO_C_PER_AREA]
    below = iso6358_flow(P_UP, P_UP * b * (1 - 1e-13), cond, gp)
    above = iso6358_flow(P_UP, P_UP * b * (1 + 1e-13), cond, gp)
    assert abs(above - below) / below < 1e-9
    # elliptic subsonic law: phi = sqrt(1 - ((r - b)/(1 - b))^2)
    r = 0.5 * (b + gp[plant_layout.G_LAMINAR])
    z = (r - b) / (1 - b)
    assert iso6358_flow(P_UP, P_UP * r, cond, gp) == pytest.approx(below * math.sqrt(1 - z * z),
                                                                   rel=1e-12)
    assert iso6358_flow(P_UP, P_UP, cond, gp) == 0.0
    rs = np.linspace(b, 1.0, 1001)
    assert np.all(np.diff([iso6358_flow(P_UP, P_UP * x, cond, gp) for x in rs]) < 0.0)


# ----------------------------------------------------------------- spool edges


@pytest.mark.parametrize("w", [0.0, 0.01, 0.1])
def test_edge_opening_map(w: float) -> None:
    assert edge_opening(-1.0, w) == 0.0
    assert edge_opening(-w - 1e-9, w) == 0.0  # closed below -underlap
    assert edge_opening(-w, w) == 0.0
    assert edge_opening(0.0, w) == pytest.approx(w / (1.0 + w), rel=1e-15)  # centre leak
    assert edge_opening(1.0, w) == 1.0  # fully open
    assert edge_opening(1.5, w) == 1.0  # clipped
    s = np.linspace(-1.2, 1.2, 241)
    f = np.array([edge_opening(x, w) for x in s])
    assert np.all(np.diff(f) >= 0.0) and f.min() == 0.0 and f.max() == 1.0


def _openings(s: float, w: float) -> dict[str, float]:
    """Open fractions of the four metering edges at spool position ``s`` as the Valve
    docstring specifies them: +s for P->A and B->R, -s for P->B and A->R."""
    return {"PA": edge_opening(s, w), "BR": edge_opening(s, w),
            "PB": edge_opening(-s, w), "AR": edge_opening(-s, w)}


def test_edge_openings_mirror_for_opposite_commands() -> None:
    """P->A at +u opens as P->B at -u, and B->R at +u as A->R at -u."""
    w = Valve().underlap
    for u in np.linspace(-1.0, 1.0, 41):
        pos, neg = _openings(u, w), _openings(-u, w)
        assert pos["PA"] == neg["PB"] and pos["BR"] == neg["AR"]
        assert pos["PB"] == neg["PA"] and pos["AR"] == neg["BR"]
        # beyond the underlap a 5/3 valve connects each chamber to one side only
        if abs(u) > w:
            assert min(pos["PA"], pos["AR"]) == 0.0 and min(pos["PB"], pos["BR"]) == 0.0


def _chamber_flows(params: PlantParams, spool: float, p_cap: float, p_rod: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Net mass flows (kg/s) into the cap and rod chambers of all legs from the rhs, with
    the spool at ``spool`` and the pistons held (mode STUCK)."""
    pk = pack(params)
    y, _ = initial_state(pk, InitialState(pressures=(p_cap, p_rod)))
    for c in range(3):
        y[c * plant_layout.N_CYL_STATE + plant_layout.S_SPOOL] = spool
    mode = np.full(3, plant_layout.MODE_STUCK, dtype=np.int64)
    dydt = np.zeros(plant_layout.N_STATE)
    rhs(y, mode, np.full(3, spool), pk.cyl, pk.glob, pk.mass, pk.coupled, dydt, np.zeros(3),
        np.zeros(3), np.zeros(3), np.zeros((3, 4)))
    idx = np.arange(3) * plant_layout.N_CYL_STATE
    return dydt[idx + plant_layout.S_MASS_IN_CAP], dydt[idx + plant_layout.S_MASS_IN_ROD]


@pytest.mark.parametrize("u", [0.005, 0.05, 0.3, 1.0])
@pytest.mark.parametrize(("pa", "pb"), [(2.0e5, 5.0e5), (6.5e5, 1.2e5), (4.0e5, 4.0e5)])
def test_mirrored_chamber_flows_for_opposite_commands(u: float, pa: float, pb: float) -> None:
    """The cap chamber at +u and pressures (pa, pb) receives exactly what the rod chamber
    receives at -u with the pressures swapped: the 5/3 valve is symmetric (no null offset)."""
    p = preset("ideal")
    cap_pos, rod_pos = _chamber_flows(p, u, pa, pb)
    cap_neg, rod_neg = _chamber_flows(p, -u, pb, pa)
    np.testing.assert_array_equal(cap_pos, rod_neg)
    np.testing.assert_array_equal(rod_pos, cap_neg)
    if pa != pb:
        assert np.all(cap_pos != 0.0)


def test_mirrored_pressure_trajectories_of_a_rodless_cylinder() -> None:
    """With equal chamber areas (rod_diameter = 0, so A_u = A_d), equal dead volumes, no
    gravity and the piston held at mid-stroke, p_cap under +u equals p_rod under -u over
    a whole run (and vice versa). With the real rod the areas differ, so this symmetry is
    only tested at the valve level above."""
    p = preset("ideal").replace(
        cylinder={"rod_diameter": 0.0, "gravity": 0.0},
        friction={"coulomb": 1e5, "static": 1e5},
    )
    t = np.arange(600) * 1e-3
    u = np.stack([0.6 * np.sin(2 * np.pi * 3 * t), np.full_like(t, 0.2),
                  np.where(t < 0.3, 1.0, -0.05)], axis=1)
    init = InitialState(pressures="atmospheric")
    pos = simulate_open_loop(u, p, initial=init)
    neg = simulate_open_loop(-u, p, initial=init)
    assert np.all(pos.x == 0.0) and np.all(neg.x == 0.0)
    np.testing.assert_allclose(pos.p_cap, neg.p_rod, rtol=1e-12)
    np.testing.assert_allclose(pos.p_rod, neg.p_cap, rtol=1e-12)
    assert np.ptp(pos.p_cap) > 1e5  # the run did something
