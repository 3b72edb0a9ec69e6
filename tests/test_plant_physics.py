"""Open-loop invariants of the plant (pneuma_gym.plant): docs/model.md sections 2-7.

Each test states the physical law it checks. A piston is "held" by giving it static and
Coulomb friction (1e5 N) far above any pneumatic force (< 1 kN), so that the chamber
pressures can be studied at a fixed volume.
"""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym import kinematics
from pneuma_gym.errors import CommandError
from pneuma_gym.params import PlantParams, preset
from pneuma_gym.plant import InitialState, PlantTrajectory, Solver, pack, simulate_open_loop
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.dynamics import rhs
from pneuma_gym.plant.pack import (
    PackedPlant,
    PlantBatch,
    centred_equilibrium_pressure,
    leg_mass_matrix,
    plant_row,
    stack_packed,
)
from pneuma_gym.plant.sensors import measure, platform_seeds
from pneuma_gym.plant.state import initial_state

P_S = 7.013e5
P_ATM = 101_325.0
HOLD = {"coulomb": 1e5, "static": 1e5}
NO_FRICTION = {"coulomb": 0.0, "static": 0.0}


def _held(name: str = "ideal", **changes: object) -> PlantParams:
    return preset(name).replace(friction=HOLD, **changes)


def _volumes(params: PlantParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chamber volumes (m^3) of the nominal cylinder at positions x (m):
    V_d = V_0d + A_d (L/2 + x), V_u = V_0u + A_u (L/2 - x)."""
    c = params.cylinder
    return (c.dead_volume_cap + c.area_cap * (c.half_stroke + x),
            c.dead_volume_rod + c.area_rod_side * (c.half_stroke - x))


def _mixed_commands(n: int = 2000) -> np.ndarray:
    t = np.arange(n) * 1e-3
    return np.stack([0.3 * np.sin(2 * np.pi * t), 0.2 * np.sin(2 * np.pi * 1.5 * t + 1.0),
                     -0.25 * np.ones_like(t)], axis=1)


# ----------------------------------------------------------------- pressure bounds


_COMMANDS = [-1.0, -0.3, 0.0, 0.4, 1.0, "random"]


@pytest.mark.parametrize("plant", ["ideal", "paper-rig"])
@pytest.mark.parametrize("start", ["atmospheric", "balanced"])
@pytest.mark.parametrize("command", _COMMANDS, ids=[str(c) for c in _COMMANDS])
def test_pressures_stay_between_atmosphere_and_supply(plant: str, start: str,
                                                      command: float | str) -> None:
    """With the piston fixed, chambers only exchange air with the supply and the
    atmosphere, so their pressures can never leave [p_atm, p_s]."""
    if command == "random":
        u = np.random.default_rng(11).uniform(-1.0, 1.0, (2000, 3))
    else:
        u = np.full((2000, 3), command)
    tr = simulate_open_loop(u, _held(plant), initial=InitialState(pressures=start))
    assert np.all(tr.x == 0.0)
    idx = np.arange(3) * plant_layout.N_CYL_STATE
    final = tr.final_state[0]
    p = np.concatenate([tr.p_cap.ravel(), tr.p_rod.ravel(), final[idx + plant_layout.S_P_CAP],
                        final[idx + plant_layout.S_P_ROD]])
    assert p.min() >= P_ATM * (1.0 - 1e-6)
    assert p.max() <= P_S * (1.0 + 1e-6)


# ----------------------------------------------------------------- closed valve


@pytest.mark.parametrize("alpha", [1.0, 1.2, 1.4])
def test_closed_valve_keeps_p_v_alpha_constant(alpha: float) -> None:
    """Closed valve (effective_area = 0): no mass enters, so dp/dt = -a p V'/V and
    p V^a is a constant of motion per chamber while the piston bounces on its air springs.

    A 2 kg payload keeps the air-spring oscillation (~10 Hz, 1.3 m/s peak) well resolved
    by the default step, which conserves p V^a to ~2e-6 relative over 2 s; the drift is
    truncation error, so it must fall ~16-fold (RK4) when the steps are halved.
    """
    p = preset("ideal").replace(
        valve={"effective_area": 0.0},
        friction={**NO_FRICTION, "viscous": 0.0},
        gas={"alpha_volume": alpha},
        branches=[{"payload": 2.0}] * 3,
    )
    drifts = []
    for solver in (Solver(), Solver().halved()):
        tr = simulate_open_loop(np.zeros((2000, 3)), p, solver=solver,
                                initial=InitialState(pressures=(4e5, 2e5)))
        assert np.ptp(tr.x) > 0.02  # the piston really moves
        assert np.all(np.abs(tr.x) < p.cylinder.half_stroke)
        vd, vu = _volumes(p, tr.x)
        inv_d = tr.p_cap * vd**alpha
        inv_u = tr.p_rod * vu**alpha
        drifts.append(max(np.abs(inv_d / inv_d[0] - 1.0).max(),
                          np.abs(inv_u / inv_u[0] - 1.0).max()))
    assert drifts[0] < 5e-6
    assert drifts[1] < drifts[0] / 10.0


# ----------------------------------------------------------------- mass conservation


@pytest.mark.parametrize("friction", [NO_FRICTION, {}], ids=["frictionless", "default"])
@pytest.mark.parametrize("ticks", [500, 2000])
def test_mass_conservation_isothermal(friction: dict, ticks: int) -> None:
    """Isothermal chambers (alpha_in = alpha_out = alpha_volume = 1): the air mass
    pV/(RT) changes by exactly the integrated net valve flow (diagnostic states
    S_MASS_IN_CAP / S_MASS_IN_ROD), with the pistons moving and the valves open. Leg 3 is
    driven onto its lower stop (the stop must not create or destroy air either)."""
    p = preset("ideal").replace(gas={"alpha_in": 1.0, "alpha_out": 1.0, "alpha_volume": 1.0},
                                friction=friction)
    tr = simulate_open_loop(_mixed_commands(ticks), p)
    rt = p.gas.gas_constant * p.gas.temperature
    idx = np.arange(3) * plant_layout.N_CYL_STATE
    final = tr.final_state[0]
    vd0, vu0 = _volumes(p, tr.x[0])
    vd1, vu1 = _volumes(p, final[idx + plant_layout.S_X])
    dm_cap = (final[idx + plant_layout.S_P_CAP] * vd1 - tr.p_cap[0] * vd0) / rt
    dm_rod = (final[idx + plant_layout.S_P_ROD] * vu1 - tr.p_rod[0] * vu0) / rt
    flow_cap = final[idx + plant_layout.S_MASS_IN_CAP]
    flow_rod = final[idx + plant_layout.S_MASS_IN_ROD]
    assert np.all(np.abs(flow_cap) > 1e-6) and np.all(np.abs(flow_rod) > 1e-6)  # kg
    assert np.ptp(tr.x[:, 0]) > 0.01
    np.testing.assert_allclose(dm_cap, flow_cap, rtol=1e-6)
    np.testing.assert_allclose(dm_rod, flow_rod, rtol=1e-6)


# ----------------------------------------------------------------- centred spool


@pytest.mark.parametrize(
    ("gas", "expected"),
    [({}, 0.892), ({"alpha_in": 1.0, "alpha_out": 1.0, "alpha_volume": 1.0}, 0.807)],
    ids=["a_in=1.4,a_out=1.0", "isothermal"],
)
@pytest.mark.parametrize("start", ["atmospheric", (0.99 * P_S, 0.5 * P_S)],
                         ids=["from-atm", "from-mixed"])
def test_centred_spool_settles_near_0p8_supply(gas: dict, expected: float,
                                               start: str | tuple[float, float]) -> None:
    """Centred spool, symmetric underlap, no null offset, piston fixed: each chamber is fed
    through a P edge and drained through an R edge of the same (leak) area, and settles
    where a_in m_in(p) = a_out m_out(p).

    With a_in = a_out (isothermal, or both = k) the exponents cancel and the balance is
    m_in = m_out: 0.807 p_s for 6 bar gauge supply. The default Richer-Hurmuzlu exponents
    (a_in = k = 1.4 charging, a_out = 1.0 discharging) weight the inflow by 1.4, which
    lifts the balance to 0.892 p_s. The leak area itself (underlap) and the volume only
    set how fast it settles, not where; underlap 0.2 is used to settle within 5 s.
    """
    p = _held("ideal", gas=gas, valve={"underlap": 0.2})
    p_eq = centred_equilibrium_pressure(pack(p))
    assert p_eq / P_S == pytest.approx(expected, abs=1e-3)
    assert p_eq == pytest.approx(centred_equilibrium_pressure(pack(_held("ideal", gas=gas))),
                                 rel=1e-9)
    tr = simulate_open_loop(np.zeros((5000, 3)), p, initial=InitialState(pressures=start),
                            record_every=100)
    idx = np.arange(3) * plant_layout.N_CYL_STATE
    for chamber in (plant_layout.S_P_CAP, plant_layout.S_P_ROD):
        final = tr.final_state[0, idx + chamber]
        assert np.all((final > 0.75 * P_S) & (final < 0.92 * P_S))
        np.testing.assert_allclose(final, p_eq, rtol=5e-3)


def test_null_offset_unbalances_the_centred_valve() -> None:
    """A valve null offset opens one pair of edges more: at u = 0 the chambers of the
    paper-rig branches settle apart (offset +: cap above rod), unlike the ideal valve."""
    p = _held("paper-rig", valve={"underlap": 0.2})
    tr = simulate_open_loop(np.zeros((3000, 3)), p, record_every=100)
    d = tr.p_cap[-1] - tr.p_rod[-1]
    offsets = np.array([b.null_offset for b in p.branches])
    assert np.all(np.sign(d) == np.sign(offsets))
    assert np.all(np.abs(d) > 0.01 * P_S)


# ----------------------------------------------------------------- stick / breakaway


def test_stuck_piston_does_not_chatter() -> None:
    """u = 0 from a balanced start with gravity: friction holds, and a held piston is
    exactly at rest (x == 0.0, v == 0.0 every tick) instead of chattering around v = 0."""
    tr = simulate_open_loop(np.zeros((2000, 3)), "ideal")
    assert np.all(tr.x == 0.0)
    assert np.all(tr.v == 0.0)
    assert np.all(tr.final_mode == plant_layout.MODE_STUCK)


def test_piston_sticks_again_after_moving() -> None:
    """A short valve pulse moves the pistons; once they stop, friction holds them exactly
    (constant x, v == 0) while the pressures keep relaxing below breakaway."""
    u = np.zeros((1000, 3))
    u[:100] = 0.05
    u[:100, 1] = -0.08
    tr = simulate_open_loop(u, "ideal")
    assert np.all(np.abs(tr.x[150]) > 5e-4)  # they moved
    window = slice(300, 1000)
    assert np.all(tr.v[window] == 0.0)
    assert np.all(tr.x[window] == tr.x[300])
    assert np.ptp(tr.p_cap[window, 0]) > 100.0  # while the pressures still change


@pytest.mark.parametrize("u", [0.01, 0.02, 0.05, -0.02])
def test_breakaway_when_the_net_force_exceeds_static_friction(u: float) -> None:
    """A large enough command builds up pressure until the net force reaches the static
    friction F_s = 42 N: stuck below it, sliding from there, in the command's direction."""
    p = preset("ideal")
    c, fs = p.cylinder, p.friction.static
    tr = simulate_open_loop(np.full((1000, 3), u), p)
    assert np.all(np.sign(tr.x[-1]) == np.sign(u)) and np.all(np.abs(tr.x[-1]) > 1e-3)
    k = int(np.nonzero(tr.x[:, 0])[0][0])  # first tick that starts with the piston moved
    f = (tr.p_cap[:, 0] * c.area_cap - tr.p_rod[:, 0] * c.area_rod_side
         - P_ATM * c.area_rod - c.piston_mass * c.gravity)
    assert np.all(np.abs(f[:k]) <= fs)
    assert abs(f[k]) >= 0.99 * fs


# ----------------------------------------------------------------- end stops


@pytest.mark.parametrize("plant", ["ideal", "paper-rig"])
@pytest.mark.parametrize("u", [1.0, -1.0])
def test_end_stops_hold_exactly(plant: str, u: float) -> None:
    """Full command for 2 s drives every piston onto its stop: it ends exactly at
    +-stroke/2, never beyond it (zero penetration), and hit it at a positive speed."""
    tr = simulate_open_loop(np.full((2000, 3), u), plant)
    hs = preset(plant).cylinder.half_stroke
    idx = np.arange(3) * plant_layout.N_CYL_STATE
    final = tr.final_state[0]
    np.testing.assert_array_equal(final[idx + plant_layout.S_X], np.full(3, u * hs))
    np.testing.assert_array_equal(tr.x[-1], np.full(3, u * hs))
    assert np.all(final[idx + plant_layout.S_V] == 0.0)
    assert tr.x.max() <= hs and tr.x.min() >= -hs
    assert np.all(tr.impact_speed > 0.0)
    expected = plant_layout.MODE_UPPER_STOP if u > 0 else plant_layout.MODE_LOWER_STOP
    assert np.all(tr.final_mode == expected)


# ----------------------------------------------------------------- commands


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_commands_raise_naming_tick_and_cylinder(bad: float) -> None:
    u = np.zeros((100, 3))
    u[17, 1] = bad
    with pytest.raises(CommandError, match=r"cylinder 2 at tick 17"):
        simulate_open_loop(u)
    ub = np.zeros((2, 50, 3))
    ub[1, 42, 2] = bad
    with pytest.raises(CommandError, match=r"cylinder 3 at tick 42 \(platform 1\)"):
        simulate_open_loop(ub)


def test_malformed_command_shapes_raise() -> None:
    for shape in [(100,), (100, 2), (0, 3), (2, 3, 3, 3)]:
        with pytest.raises(CommandError, match="shape"):
            simulate_open_loop(np.zeros(shape))


def test_commands_outside_range_saturate() -> None:
    """The valve cannot open beyond fully open: u = 5 is u = 1, u = -7 is u = -1."""
    u = np.full((1500, 3), 5.0)
    u[:, 1] = -7.0
    u[700:, 2] = 0.3
    big = simulate_open_loop(u, "paper-rig")
    clipped = simulate_open_loop(np.clip(u, -1.0, 1.0), "paper-rig")
    np.testing.assert_array_equal(big.records, clipped.records)
    np.testing.assert_array_equal(big.final_state, clipped.final_state)
    np.testing.assert_array_equal(big.command[0], [1.0, -1.0, 1.0])
    assert np.all(big.command[:, 0] == 1.0) and np.all(big.command[:, 1] == -1.0)


# ----------------------------------------------------------------- divergence


def test_a_20ms_step_stays_stable_where_the_chambers_need_it() -> None:
    """A 20 ms quick solver (no accuracy splits) on a plant whose chambers relax at up to
    ~2900 1/s: the integrator still splits where RK4 would be unstable (rate * segment
    <= 2), so every pressure stays between the atmosphere and the supply. (Plants beyond
    what any split can follow are refused up front, and the kernel's own state check
    still stops a run that blows up: tests/test_integrator_stiffness.py.)"""
    plant = preset("ideal").replace(sensors={"position_rate": 50.0})
    solver = Solver(control_period=0.02, physics_dt=0.02, max_rate_dt=1e3)
    tr = simulate_open_loop(np.full((2000, 3), 1.0), plant, solver=solver)
    np.testing.assert_array_equal(tr.x[-1], [0.05, 0.05, 0.05])
    for p in (tr.p_cap, tr.p_rod):
        assert p.min() >= P_ATM * (1.0 - 1e-9) and p.max() <= P_S * (1.0 + 1e-9)


# ----------------------------------------------------------------- determinism / batches


def test_same_seed_is_bitwise_reproducible() -> None:
    u = np.random.default_rng(5).uniform(-0.5, 0.5, (1000, 3))
    a = simulate_open_loop(u, "paper-rig", seed=7)
    b = simulate_open_loop(u, "paper-rig", seed=7)
    np.testing.assert_array_equal(a.records, b.records)
    np.testing.assert_array_equal(a.final_state, b.final_state)
    np.testing.assert_array_equal(a.impact_speed, b.impact_speed)


def test_seed_changes_only_the_sensors() -> None:
    """Sensor noise does not feed back into the open-loop plant: a different seed changes
    the readings, never the physical state."""
    u = np.random.default_rng(5).uniform(-0.5, 0.5, (1000, 3))
    a = simulate_open_loop(u, "paper-rig", seed=7)
    b = simulate_open_loop(u, "paper-rig", seed=8)
    for ch in ("x", "v", "p_cap", "p_rod", "spool", "command", "p_line"):
        np.testing.assert_array_equal(getattr(a, ch), getattr(b, ch))
    # readings are quantised (10 um, 100 Pa), so two seeds sometimes round alike
    assert np.mean(a.x_meas != b.x_meas) > 0.7
    assert np.mean(a.p_meas != b.p_meas) > 0.7


def _four_plants() -> list[PlantParams]:
    rig = preset("paper-rig")
    return [rig, rig.replace(friction={"coulomb": 20.0, "static": 30.0}), preset("ideal"),
            rig.replace(valve={"flow_model": "iso6358"}, supply={"line_volume": 1e-4})]


def _reconstruct_measurements(tr: PlantTrajectory, b: int, seed: np.uint64, params: PlantParams,
                              n: int) -> tuple[np.ndarray, np.ndarray]:
    """Sensor readings of platform ``b`` recomputed from its recorded state and the given
    per-platform noise seed (sensors.measure is a pure function of state, tick, seed)."""
    gp = pack(params).glob
    y = np.zeros(plant_layout.N_STATE)
    mx, mp = np.zeros(3), np.zeros(3)
    xs, ps = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        for c in range(3):
            y[c * plant_layout.N_CYL_STATE + plant_layout.S_X] = tr.x[b, k, c]
            y[c * plant_layout.N_CYL_STATE + plant_layout.S_P_CAP] = tr.p_cap[b, k, c]
        measure(y, k, seed, gp, mx, mp)
        xs[k], ps[k] = mx, mp
    return xs, ps


def test_batch_equals_single_runs() -> None:
    """A batch of 4 different plants gives each platform exactly its single-run physics.
    Noise: platform b uses platform_seeds(seed, B)[b], the b-th child of
    SeedSequence(seed), so platform 0 equals a single run with the same seed, a platform's
    stream does not depend on the batch size, and every platform's readings are
    reproduced from its own seed."""
    plants = _four_plants()
    u = np.random.default_rng(0).uniform(-0.3, 0.3, (4, 800, 3))
    batch = simulate_open_loop(u, plants, seed=3)
    assert batch.x.shape == (4, 800, 3)
    for b in range(4):
        single = simulate_open_loop(u[b], plants[b], seed=3)
        for ch in ("x", "v", "p_cap", "p_rod", "spool", "command", "p_line"):
            np.testing.assert_array_equal(getattr(single, ch), getattr(batch, ch)[b])
        np.testing.assert_array_equal(single.final_state[0], batch.final_state[b])
        np.testing.assert_array_equal(single.final_mode[0], batch.final_mode[b])
    single0 = simulate_open_loop(u[0], plants[0], seed=3)
    np.testing.assert_array_equal(single0.x_meas, batch.x_meas[0])
    np.testing.assert_array_equal(single0.p_meas, batch.p_meas[0])
    # the noise stream of platform b does not depend on the batch size
    seeds = platform_seeds(3, 4)
    np.testing.assert_array_equal(platform_seeds(3, 6)[:4], seeds)
    assert len(set(seeds.tolist())) == 4
    u6 = np.concatenate([u, u[:2]])
    batch6 = simulate_open_loop(u6, [*plants, *plants[:2]], seed=3)
    np.testing.assert_array_equal(batch6.records[:4], batch.records)
    # and every platform's readings come from its own per-platform seed
    for b in range(4):
        xs, ps = _reconstruct_measurements(batch, b, seeds[b], plants[b], 100)
        np.testing.assert_array_equal(xs, batch.x_meas[b, :100])
        np.testing.assert_array_equal(ps, batch.p_meas[b, :100])


def test_batch_with_one_plant_for_all_platforms() -> None:
    u = np.random.default_rng(1).uniform(-0.3, 0.3, (3, 500, 3))
    batch = simulate_open_loop(u, "paper-rig", seed=1)
    for b in range(3):
        single = simulate_open_loop(u[b], "paper-rig", seed=1)
        np.testing.assert_array_equal(single.x, batch.x[b])


def test_threads_do_not_change_results() -> None:
    u = np.random.default_rng(2).uniform(-0.4, 0.4, (4, 800, 3))
    one = simulate_open_loop(u, _four_plants(), seed=9, threads=1)
    two = simulate_open_loop(u, _four_plants(), seed=9, threads=2)
    np.testing.assert_array_equal(one.records, two.records)
    np.testing.assert_array_equal(one.final_state, two.final_state)
    np.testing.assert_array_equal(one.impact_speed, two.impact_speed)


# ----------------------------------------------------------------- sensors


def test_sensor_noise_statistics() -> None:
    """With the pistons held at x = 0 and no quantisation, the readings are pure noise
    with the configured standard deviations (21 000 samples: the std is within ~1 %)."""
    p = _held("ideal", sensors={"position_resolution": 0.0, "pressure_resolution": 0.0})
    tr = simulate_open_loop(np.zeros((7000, 3)), p, seed=4)
    assert np.all(tr.x == 0.0)
    noise_x = tr.x_meas.ravel()
    noise_p = (tr.p_meas - tr.p_cap).ravel()
    assert noise_x.size >= 20_000
    sx, sp = p.sensors.position_noise, p.sensors.pressure_noise
    assert np.std(noise_x) == pytest.approx(sx, rel=0.10)
    assert np.std(noise_p) == pytest.approx(sp, rel=0.10)
    assert abs(np.mean(noise_x)) < 4 * sx / np.sqrt(noise_x.size)
    # the three cylinders' noises are independent
    assert abs(np.corrcoef(tr.x_meas[:, 0], tr.x_meas[:, 1])[0, 1]) < 0.05


@pytest.mark.parametrize("position_rate", [1000.0, 250.0])
def test_skipping_the_pressure_channel_leaves_positions_unchanged(position_rate) -> None:
    """Loops that read no pressure (closed-loop evaluation, unrecorded ticks) call
    measure(..., pressure=False): the position readings are the same to the last bit,
    and the pressure readings are left as they were."""
    pk = pack(preset("paper-rig").replace(sensors={"position_rate": position_rate}))
    y, _ = initial_state(pk)
    rng = np.random.default_rng(1)
    both_x, both_p = np.zeros(3), np.zeros(3)
    only_x, kept_p = np.zeros(3), np.full(3, -1.0)
    seed = np.uint64(7)
    for tick in range(400):
        y[np.arange(3) * plant_layout.N_CYL_STATE + plant_layout.S_X] = rng.uniform(-0.04, 0.04, 3)
        measure(y, tick, seed, pk.glob, both_x, both_p, True)
        measure(y, tick, seed, pk.glob, only_x, kept_p, False)
        np.testing.assert_array_equal(only_x, both_x)
    assert np.all(kept_p == -1.0) and np.all(both_p > 1e5)


def test_recorded_sensor_readings_do_not_depend_on_record_every() -> None:
    """The open loop measures pressure only on recorded ticks; every 5th row of a full
    record equals the record taken every 5th tick."""
    u = _mixed_commands(500)
    full = simulate_open_loop(u, "paper-rig", seed=3)
    sparse = simulate_open_loop(u, "paper-rig", seed=3, record_every=5)
    np.testing.assert_array_equal(sparse.records, full.records[:, ::5])


def test_sensor_quantisation() -> None:
    """Without noise, readings are the true values rounded to the sensor resolution."""
    p = preset("ideal").replace(sensors={"position_noise": 0.0, "pressure_noise": 0.0})
    tr = simulate_open_loop(_mixed_commands(1500), p)
    rx, rp = p.sensors.position_resolution, p.sensors.pressure_resolution
    assert np.ptp(tr.x) > 0.01
    np.testing.assert_allclose(tr.x_meas / rx, np.round(tr.x_meas / rx), atol=1e-6)
    np.testing.assert_allclose(tr.p_meas / rp, np.round(tr.p_meas / rp), atol=1e-6)
    assert np.all(np.abs(tr.x_meas - tr.x) <= 0.5 * rx * (1 + 1e-9))
    assert np.all(np.abs(tr.p_meas - tr.p_cap) <= 0.5 * rp * (1 + 1e-9))


def test_position_sample_and_hold_at_250_hz() -> None:
    """position_rate = 250 Hz at a 1 kHz loop: a new position reading every 4th tick,
    held in between; the pressure sensor still samples every tick."""
    p = preset("ideal").replace(sensors={"position_rate": 250.0})
    tr = simulate_open_loop(_mixed_commands(1000), p, seed=2)
    k = np.arange(1000)
    np.testing.assert_array_equal(tr.x_meas, tr.x_meas[4 * (k // 4)])
    changes = np.any(np.diff(tr.x_meas, axis=0) != 0.0, axis=1)
    assert np.all(changes[3::4])  # ticks 4, 8, ...: fresh noisy samples
    assert np.mean(np.any(np.diff(tr.p_meas, axis=0) != 0.0, axis=1)) > 0.95
    # with noise off a held reading is the quantised position of its sample tick
    quiet = simulate_open_loop(_mixed_commands(1000), p.replace(
        sensors={"position_noise": 0.0, "position_resolution": 0.0}))
    np.testing.assert_array_equal(quiet.x_meas, quiet.x[4 * (k // 4)])


# ----------------------------------------------------------------- supply line


def test_supply_line_sags_when_valves_draw_together_and_recovers() -> None:
    """A finite supply line (100 cm^3 behind the regulator orifice) sags when all three
    valves open into empty chambers, much more than for one valve, never rises above the
    regulator pressure, and recovers once the valves close."""
    p = _held("ideal", supply={"line_volume": 1e-4})
    init = InitialState(pressures="atmospheric")
    lines = {}
    for name, open_ in (("all", (1.0, 1.0, 1.0)), ("one", (1.0, 0.0, 0.0))):
        u = np.zeros((1000, 3))
        u[:50] = open_
        lines[name] = simulate_open_loop(u, p, initial=init).p_line
    line = lines["all"]
    assert line[0] == P_S
    assert line.max() <= P_S
    sag_all = P_S - line[:50].min()
    sag_one = P_S - lines["one"][:50].min()
    assert sag_all > 0.05 * P_S
    assert sag_all > 3.0 * sag_one > 0.0
    # closed (centred) valves only leak: the line recovers to within 0.1 % of p_s
    assert line[-1] > 0.999 * P_S
    assert np.all(np.diff(line[100:]) >= 0.0)


def test_ideal_supply_stays_exactly_at_supply_pressure() -> None:
    p = _held("ideal")
    assert p.supply.line_volume == 0.0
    tr = simulate_open_loop(np.ones((500, 3)), p, initial=InitialState(pressures="atmospheric"))
    assert np.all(tr.p_line == P_S)
    assert tr.final_state[0, plant_layout.S_P_LINE] == P_S


# ----------------------------------------------------------------- plate


def _plate(name: str = "ideal", **changes: object) -> PlantParams:
    return preset(name).replace(plate={"enabled": True}, **changes)


def test_plate_mass_matrix_and_weight_shares() -> None:
    """The plate adds A^T diag(I_yy, I_xx, m) A to the leg mass matrix: symmetric,
    positive definite; a common (heave) motion of all legs carries m/3 per leg, and each
    leg carries a third of the plate's weight."""
    p = _plate()
    pk = pack(p)
    m_p, m = p.cylinder.piston_mass, p.plate.mass
    assert pk.coupled and not pack(preset("ideal")).coupled
    np.testing.assert_array_equal(pack(preset("ideal")).mass, np.diag([m_p] * 3))
    np.testing.assert_allclose(pk.mass, pk.mass.T, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(pk.mass) > 0.0)
    np.testing.assert_allclose(pk.mass @ np.ones(3), (m_p + m / 3.0) * np.ones(3), rtol=1e-12)
    np.testing.assert_allclose(pk.cyl[:, plant_layout.C_WEIGHT],
                               (m_p + m / 3.0) * p.cylinder.gravity, rtol=1e-15)
    assert np.ones(3) @ pk.mass @ np.ones(3) == pytest.approx(3 * m_p + m, rel=1e-12)


def test_plate_mass_matrix_uses_the_kinematics_small_angle_map() -> None:
    """The plate term is built from kinematics.A_matrix, bit for bit the explicit Eq. 9
    matrix it replaced (rows (-2, 1, 1)/(3r), (0, sqrt 3, -sqrt 3)/(3r), (1, 1, 1)/3)."""
    p = _plate()
    r = p.geometry.radius
    a = np.array([[-2.0, 1.0, 1.0], [0.0, np.sqrt(3.0), -np.sqrt(3.0)],
                  [1.0, 1.0, 1.0]]) / np.array([[3.0 * r], [3.0 * r], [3.0]])
    np.testing.assert_array_equal(kinematics.A_matrix(r), a)
    d = np.diag([p.plate.inertia_yy, p.plate.inertia_xx, p.plate.mass])
    legs = np.diag([p.cylinder.piston_mass + b.payload for b in p.branches])
    np.testing.assert_array_equal(leg_mass_matrix(p), legs + a.T @ d @ a)


def test_stack_packed_and_plant_row() -> None:
    """A PlantBatch stacks the fields of its plants; plant_row gives plant j back."""
    packed = [pack(preset("paper-rig")), pack(_plate())]
    batch = stack_packed(packed)
    assert isinstance(batch, PlantBatch) and batch.cyl.shape == (2, 3, plant_layout.N_CYL_PARAMS)
    assert batch.glob.shape == (2, plant_layout.N_GLOBAL_PARAMS)
    np.testing.assert_array_equal(batch.coupled, [False, True])
    for j, one in enumerate(packed):
        row = plant_row(*batch, j)
        assert isinstance(row, PackedPlant)
        for got, want in zip(row, one, strict=True):
            np.testing.assert_array_equal(got, want)


def test_global_layout_indices_are_distinct_and_fill_the_vector() -> None:
    """Every G_* slot of the packed global vector is used once and nothing is left over
    (the unused gravity slot was removed and the later slots moved up)."""
    slots = sorted(v for k, v in vars(plant_layout).items()
                   if k.startswith("G_") and k != "G_PSI")
    series = list(range(plant_layout.G_PSI, plant_layout.G_PSI + plant_layout.PSI_DEGREE + 1))
    assert sorted(slots + series) == list(range(plant_layout.N_GLOBAL_PARAMS))
    assert not hasattr(plant_layout, "G_GRAVITY")


def _accelerations(params: PlantParams, dp_cap: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """Leg accelerations (m/s^2) from the rhs at the balanced start with the cap pressures
    raised by ``dp_cap`` (Pa), friction off, in the given modes."""
    pk = pack(params)
    y, _ = initial_state(pk)
    idx = np.arange(3) * plant_layout.N_CYL_STATE
    y[idx + plant_layout.S_P_CAP] += dp_cap
    dydt = np.zeros(plant_layout.N_STATE)
    rhs(y, mode, np.zeros(3), pk.cyl, pk.glob, pk.mass, pk.coupled, dydt, np.zeros(3),
        np.zeros(3), np.zeros(3), np.zeros((3, 4)))
    return dydt[idx + plant_layout.S_V]


SLIDING = np.full(3, plant_layout.MODE_SLIDING_UP, dtype=np.int64)


def test_plate_heave_equals_a_third_of_the_plate_on_each_leg() -> None:
    """Equal forces on the three legs accelerate them equally, as if each carried m/3."""
    m = preset("ideal").plate.mass
    dp = np.full(3, 2.0e4)
    with_plate = _accelerations(_plate(friction=NO_FRICTION), dp, SLIDING)
    payload = _accelerations(preset("ideal").replace(
        friction=NO_FRICTION, branches=[{"payload": m / 3.0}] * 3), dp, SLIDING)
    assert np.all(with_plate > 1.0)
    np.testing.assert_allclose(with_plate, payload, rtol=1e-12)
    np.testing.assert_allclose(with_plate, with_plate[0], rtol=1e-12)


def test_plate_couples_the_legs_through_its_inertia() -> None:
    """A force on leg 1 alone accelerates the free legs 2 and 3 too: a = M^-1 F. The
    plate's radius of gyration (~29 mm) is well inside the leg circle (83 mm), so, like
    a free bar pushed at one end, the plate pivots and pushes legs 2 and 3 *down*. With
    legs 2 and 3 held (stuck), leg 1 moves against its own row of the mass matrix only."""
    p = _plate(friction=NO_FRICTION)
    pk = pack(p)
    dp = np.array([2.0e4, 0.0, 0.0])
    acc = _accelerations(p, dp, SLIDING)
    force = dp * p.cylinder.area_cap
    np.testing.assert_allclose(acc, np.linalg.solve(pk.mass, force), rtol=1e-9, atol=1e-12)
    assert acc[0] > 0.0 and acc[1] < 0.0 and acc[2] < 0.0
    assert acc[1] == pytest.approx(acc[2], rel=1e-12)
    held = np.array([plant_layout.MODE_SLIDING_UP, plant_layout.MODE_STUCK,
                     plant_layout.MODE_STUCK], dtype=np.int64)
    acc_held = _accelerations(p, dp, held)
    assert acc_held[1] == 0.0 and acc_held[2] == 0.0
    assert acc_held[0] == pytest.approx(force[0] / pk.mass[0, 0], rel=1e-12)
    # without the plate nothing is transmitted
    acc_free = _accelerations(preset("ideal").replace(friction=NO_FRICTION), dp, SLIDING)
    np.testing.assert_allclose(acc_free[1:], 0.0, atol=1e-9)  # balanced legs stay balanced


def test_plate_balanced_start_is_at_rest() -> None:
    """The balanced start accounts for each leg's share of the plate weight: with the
    valves centred the platform stays exactly where it is."""
    tr = simulate_open_loop(np.zeros((1000, 3)), _plate())
    assert np.all(tr.x == 0.0) and np.all(tr.v == 0.0)
    acc = _accelerations(_plate(friction=NO_FRICTION), np.zeros(3), SLIDING)
    np.testing.assert_allclose(acc, 0.0, atol=1e-9)


@pytest.mark.parametrize("plant", ["ideal", "paper-rig"])
def test_plate_run_is_stable(plant: str) -> None:
    """Different commands per leg with the plate: the coupled run stays finite, inside
    the stroke, and reaches a stop without penetrating it."""
    t = np.arange(2000) * 1e-3
    u = np.stack([0.3 * np.sin(2 * np.pi * t), np.full_like(t, 0.15),
                  -0.1 * np.sign(np.sin(2 * np.pi * 0.5 * t))], axis=1)
    tr = simulate_open_loop(u, _plate(plant))
    hs = preset(plant).cylinder.half_stroke
    assert np.all(np.isfinite(tr.records))
    assert tr.x.max() <= hs and tr.x.min() >= -hs
    assert tr.x[:, 1].max() == hs  # leg 2 is driven onto its upper stop
    assert np.ptp(tr.x[:, 0]) > 0.01


# ----------------------------------------------------------------- symmetry


@pytest.mark.parametrize(
    ("friction", "commands"),
    [
        (NO_FRICTION, np.repeat(np.array([[-0.05], [0.04], [-0.05], [0.04]]), 100, axis=0)),
        ({}, 0.4 * np.sin(2 * np.pi * np.arange(2000) * 1e-3)[:, None]),
    ],
    ids=["frictionless-steps", "default-friction-sine"],
)
def test_identical_legs_under_identical_commands_move_identically(
        friction: dict, commands: np.ndarray) -> None:
    """Three identical branches (ideal preset, no plate) driven by the same command obey
    the same ODE from the same state, so they must move identically; here the velocity
    reversals of all three legs fall into the same physics step."""
    p = preset("ideal").replace(friction=friction)
    tr = simulate_open_loop(np.repeat(commands, 3, axis=1), p)
    assert np.ptp(tr.x) > 1e-3
    np.testing.assert_allclose(tr.x[:, 1:], np.repeat(tr.x[:, :1], 2, axis=1), rtol=0,
                               atol=1e-9)
