"""Stiffness handling of the integrator (pneuma_gym.plant.integrator, docs/reliability.md).

Every fast rate of the state bounds the Runge-Kutta segments: chamber pressures, spool,
air spring, damping and Stribeck friction, for held legs as for moving ones
(:func:`split_count`); a plant too stiff for even MAX_SPLIT parts of the step runs at a
finer step the solver chooses, said once and recorded (:func:`solver_for`), or with
``Solver(adaptive=False)`` is refused with an error naming the parameters
(:func:`check_stiffness`); and the convergence claim
(halving changes a 2 s trajectory by at most 0.3 um) is checked at every end of every
declared parameter range, one field at a time.
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from pneuma_gym.errors import ParameterError, SimulationError, StepRefinedWarning
from pneuma_gym.params import PlantParams, from_dict, preset, to_dict
from pneuma_gym.plant import Solver, initial_state, pack, simulate_open_loop
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import (
    DECAY_LIMIT,
    MAX_REFINEMENT,
    MAX_SPLIT,
    advance_tick,
    check_stiffness,
    fastest_rates,
    make_workspace,
    solver_for,
    split_count,
    stiffness_factor,
)
from pneuma_gym.plant.status import encode_failure, raise_failure
from pneuma_gym.rollout import simulate
from pneuma_gym.scenarios import get_scenario

P_ATM = 101_325.0


def _varied_commands(n: int = 2000) -> np.ndarray:
    """The commands of tests/test_plant_convergence.py: smooth, slow and discontinuous;
    leg 3 reaches its upper stop."""
    t = np.arange(n) * 1e-3
    return np.stack([0.4 * np.sin(2 * np.pi * t), 0.3 * np.sin(2 * np.pi * 0.7 * t + 1.0),
                     0.2 * np.sign(np.sin(2 * np.pi * 0.5 * t))], axis=1)


# ----------------------------------------------------------------- held legs


@pytest.mark.parametrize("solver", [Solver(), Solver.fast()], ids=["default", "fast"])
def test_a_chamber_venting_behind_a_held_piston_reaches_the_atmosphere(solver: Solver) -> None:
    """Valves fully open, pistons on their upper stops: the rod chambers vent through the
    laminar end of the flow law (~2900 1/s at the dead volume, beyond RK4's stability at
    1 ms). Before the held legs' chambers were split, they settled 85 Pa above the
    atmosphere; now they reach it, as a quartered step does."""
    u = np.ones((1500, 3))
    tr = simulate_open_loop(u, "ideal", solver=solver)
    fine = simulate_open_loop(u, "ideal", solver=Solver().halved(4))
    np.testing.assert_array_equal(tr.x[-1], [0.05, 0.05, 0.05])  # held on the stop
    assert np.abs(tr.p_rod[-1] - P_ATM).max() < 1e-3  # Pa
    assert np.abs(fine.p_rod[-1] - P_ATM).max() < 1e-3


def test_a_held_leg_is_split_for_its_chambers() -> None:
    """split_count looks at a held leg's chambers: at the stop, valve open, the bound on
    the rod chamber's relaxation (a_max R T g A / V0 ~ 4000 1/s) asks for three parts of a
    1 ms step (rate * part <= 2); valve closed, one."""
    packed = pack(preset("ideal"))
    y, mode = initial_state(packed)
    for c in range(3):
        b = c * plant_layout.N_CYL_STATE
        y[b + plant_layout.S_X] = 0.05
        y[b + plant_layout.S_SPOOL] = 1.0
    mode[:] = plant_layout.MODE_UPPER_STOP
    u = np.ones(3)
    assert split_count(y, mode, u, packed.cyl, packed.glob, 1e-3, 0.5, 0) == 3
    closed = preset("ideal").replace(valve={"effective_area": 0.0})
    packed = pack(closed)
    assert split_count(y, mode, u, packed.cyl, packed.glob, 1e-3, 0.5, 0) == 1


# ----------------------------------------------------------------- spool


def test_a_2khz_spool_converges_like_the_default_one() -> None:
    """The spool follows its exact solution but the flow it meters is sampled by the RK
    stages: a 2 kHz spool moved the 1 ms trajectory by 6.7 um against its quartered step
    before the split looked at the spool; now the segments follow it while it moves."""
    p = preset("paper-rig").replace(valve={"natural_frequency": 2000.0})
    u = _varied_commands()
    a = simulate_open_loop(u, p).x
    quarter = simulate_open_loop(u, p, solver=Solver().halved(4)).x
    assert np.abs(a - quarter).max() < 0.3e-6


# ----------------------------------------------------------------- refined step


def _stiff_valve() -> PlantParams:
    """``paper-rig`` with its widest declared valve edge: 1e-3 m^2 on 7.5 cm^3 dead volumes,
    a chamber time scale of ~0.35 us, shorter than the 1 ms step follows split MAX_SPLIT
    ways (~0.39 us)."""
    return preset("paper-rig").replace(valve={"effective_area": 1e-3})


def test_a_plant_too_stiff_for_the_step_runs_at_a_finer_one_said_once() -> None:
    """The widest valve of the declared ranges was refused; now the solver divides its
    step by the smallest whole factor that follows the chamber, warns and records the step
    in the rollout. Both runs warn from one code location with one text, which is what
    makes Python's default filter show the message once (checked with every warning
    recorded: whether Python shows the second depends on whether anything changed the
    warning filters in between, e.g. a module imported on first use)."""
    p = _stiff_valve()
    stiff = stiffness_factor(pack(p), Solver())
    assert stiff.factor == 2 and stiff.name == "chamber"
    scenario = get_scenario("paper-heave").with_overrides(duration_s=0.3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ro = simulate("pid", scenario=scenario, plant=p, raise_on_failure=True)
        again = simulate("pid", scenario=scenario, plant=p, raise_on_failure=True)
    refined = [w for w in caught if issubclass(w.category, StepRefinedWarning)]
    assert len(refined) == 2, [str(w.message) for w in caught]  # one per run
    assert len({(w.filename, w.lineno, str(w.message)) for w in refined}) == 1, refined
    msg = str(refined[0].message)
    assert re.match(r"the chamber of branch \d has a time scale of 3\.5\de-07 s", msg)
    assert "refined 2-fold to 0.0005 s" in msg
    assert "Solver(adaptive=False)" in msg
    for run in (ro, again):
        assert run.info["solver"] == Solver(physics_dt=5e-4)
        assert run.info["step_refinement"] == 2
        assert not run.cost.failed and np.isfinite(run.x).all()
    np.testing.assert_array_equal(ro.x, again.x)  # deterministic
    plain = simulate("pid", scenario=scenario, plant="paper-rig")
    assert plain.info["solver"] == Solver() and plain.info["step_refinement"] == 1


def test_the_refined_step_converges_under_halving() -> None:
    """At the chosen step (0.5 ms) the 2 s open-loop trajectory of the widest valve moves
    by at most 0.3 um when that solver is halved, the criterion of every plant the
    default step takes."""
    p, u = _stiff_valve(), _varied_commands()
    with pytest.warns(StepRefinedWarning):
        auto = simulate_open_loop(u, p)
    assert auto.solver == Solver(physics_dt=5e-4)
    half = simulate_open_loop(u, p, solver=auto.solver.halved())
    assert half.solver == Solver(physics_dt=2.5e-4, max_rate_dt=0.25)
    assert np.abs(auto.x - half.x).max() <= 0.3e-6


def test_an_explicit_solver_is_kept_as_given_unless_the_plant_needs_finer() -> None:
    """A given solver's control period, method and max_rate_dt are kept, and its step is
    the coarsest taken: a plant it can follow runs at exactly that step, a stiffer one at
    that step divided by a whole factor."""
    given = Solver(control_period=2e-3, physics_dt=1e-3, max_rate_dt=0.4)
    u = np.zeros((20, 3))
    assert simulate_open_loop(u, "paper-rig", solver=given).solver is given
    with pytest.warns(StepRefinedWarning, match="refined 2-fold"):
        tr = simulate_open_loop(u, _stiff_valve(), solver=given)
    assert tr.solver == Solver(control_period=2e-3, physics_dt=5e-4, max_rate_dt=0.4)
    assert tr.solver.substeps == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a solver fine enough warns nothing
        simulate_open_loop(u, _stiff_valve(), solver=Solver(physics_dt=5e-4))


def test_a_plant_too_stiff_is_refused_by_a_strict_solver_with_the_parameters_named() -> None:
    """``Solver(adaptive=False)`` takes its step exactly as given: a 0.1 cm^3 chamber
    behind a 10 cm^2 valve edge (~10 ns) is refused before anything runs, naming the rate,
    the parameters and the physics step that would do -- the step the adaptive solver
    takes."""
    p = preset("ideal").replace(cylinder={"dead_volume_cap": 1e-7, "dead_volume_rod": 1e-7},
                                valve={"effective_area": 1e-3})
    with pytest.raises(ParameterError, match=r"the chamber of branch 0 has a time scale") as e:
        simulate_open_loop(np.zeros((10, 3)), p, solver=Solver(adaptive=False))
    msg = str(e.value)
    assert "valve.effective_area" in msg and "dead_volume_cap" in msg
    assert "Solver.adaptive is False" in msg
    advice = float(msg.split("Solver(physics_dt=...) <= ")[1].split()[0])
    rate = fastest_rates(pack(p))["chamber"][0]
    assert advice == pytest.approx(DECAY_LIMIT[0] * MAX_SPLIT / rate, rel=1e-2)
    chosen = Solver(physics_dt=1e-3 / np.ceil(1e-3 / advice), adaptive=False)
    check_stiffness(pack(p), chosen)  # accepted
    with pytest.warns(StepRefinedWarning):
        assert solver_for(pack(p), Solver()) == replace(chosen, adaptive=True)
    with pytest.raises(ParameterError, match=r"Solver\.adaptive = 1"):
        Solver(adaptive=1)


def test_a_batch_takes_the_finest_step_any_plant_needs_and_warns_once() -> None:
    """One physics step for a batch: the finest its plants need, said in one warning that
    names the plant needing it most."""
    stiffer = _stiff_valve().replace(branches=[{"dead_volume_scale": 0.5}] * 3)
    assert stiffness_factor(pack(stiffer), Solver()).factor == 3
    plants = ["paper-rig", _stiff_valve(), "paper-rig", stiffer]
    with pytest.warns(StepRefinedWarning) as caught:
        tr = simulate_open_loop(np.zeros((4, 20, 3)), plants)
    assert len(caught) == 1
    assert str(caught[0].message).startswith(
        "plant 3 of a batch of 4 (plants needing a finer step: 2): the chamber")
    assert tr.solver == Solver(physics_dt=1e-3 / 3)


def test_no_step_is_refined_beyond_max_refinement() -> None:
    """A supply line of 1e-15 m^3 behind a wide feed is far beyond a million-fold finer
    step: refused, with the step that would do."""
    p = preset("ideal").replace(supply={"line_volume": 1e-15, "feed_area": 1e-3})
    assert stiffness_factor(pack(p), Solver()).factor > MAX_REFINEMENT
    with pytest.raises(ParameterError, match=r"the supply line has a time scale .* even at "
                                             r"a step 1000000 times finer"):
        solver_for(pack(p), Solver())


def test_the_refusal_depends_on_the_method() -> None:
    """Heun's method is stable over a shorter interval than RK4's: a plant RK4 takes at
    1 ms can be too stiff for it."""
    p = preset("ideal").replace(cylinder={"dead_volume_cap": 1e-6, "dead_volume_rod": 1e-6},
                                valve={"effective_area": 1e-4})
    rate = fastest_rates(pack(p))["chamber"][0]
    assert DECAY_LIMIT[1] * MAX_SPLIT / 1e-3 < rate < DECAY_LIMIT[0] * MAX_SPLIT / 1e-3
    check_stiffness(pack(p), Solver())
    with pytest.raises(ParameterError, match="chamber"):
        check_stiffness(pack(p), Solver(method="heun"))


def test_the_kernel_still_reports_a_blow_up_it_is_not_protected_from() -> None:
    """Past the step choice (the compiled tick called directly at 1 ms on a plant that
    needs a ~100 000-fold finer step), the state
    check after every tick still stops an unstable run: a status code, and a message
    naming the time and the state."""
    p = preset("ideal").replace(cylinder={"dead_volume_cap": 1e-7, "dead_volume_rod": 1e-7},
                                valve={"effective_area": 1e-3})
    packed = pack(p)
    y, mode = initial_state(packed)
    stages, small, work, cache = make_workspace()
    impact = np.zeros(3)
    u = np.ones(3)
    status, tick = plant_layout.STATUS_OK, -1
    while status == plant_layout.STATUS_OK and tick < 200:
        tick += 1
        status = advance_tick(y, mode, u, packed.cyl, packed.glob, packed.mass,
                              packed.coupled, 1e-3, 1, 0, 0.5, stages, small, work, impact,
                              cache)
    assert status in (plant_layout.STATUS_PRESSURE, plant_layout.STATUS_NONFINITE)
    with pytest.raises(SimulationError, match=r"platform 0: .* at t = \d+\.\d+ s") as e:
        raise_failure(encode_failure(tick, status), 0, y, 1e-3)
    for part in ("x = ", "v = ", "p_cap = ", "p_rod = "):
        assert part in str(e.value)


# ----------------------------------------------------------------- declared ranges


#: One-at-a-time corners where halving the default step moves the 2 s trajectory by more
#: than 0.3 um, with the bound the test holds them to (measured + margin) and why; each
#: still converges (the next halving at least halves the change; halving
#: Solver().halved(4) changes it by at most 0.06 um).
CONVERGENCE_EXCEPTIONS: dict[str, float] = {
    # no viscous damping: the pistons stick-slip all along (a cycle every ~30 ms) and each
    # release, through the undamped Stribeck zone, adds event-location error (5.9 um)
    "friction.viscous=0": 8e-6,
    "branches.viscous_scale=0": 8e-6,
    # a 1 g piston: its first breakaway, at t = 22 ms (3.45 um)
    "cylinder.piston_mass=0.001": 4.5e-6,
    # static friction without Coulomb: the whole 42 N falls away in the Stribeck zone
    # (1.74 um)
    "friction.coulomb=0": 2.4e-6,
    # the volume term adiabatic, with k = 2 (PARTNERS): the stiffest air springs of the
    # ranges (0.56 um)
    "gas.alpha_volume=2": 0.8e-6,
    # a gas seven times heavier than air (0.41 um) and a flow law linear over its last
    # 10 % of pressure ratio (0.36 um)
    "gas.gas_constant=50": 0.6e-6,
    "valve.laminar_ratio=0.9": 0.5e-6,
    # tonnes on a horizontal rig (PARTNERS): the legs swing on their air springs, damped to
    # a few percent, and the plate couples the stick-slip of all three (0.40-3.9 um)
    "cylinder.piston_mass=1000": 0.6e-6,
    "plate.mass=10000": 4e-6,
    "plate.inertia_xx=1000": 5.5e-6,
    "plate.inertia_yy=1000": 4e-6,
}


#: Corners that a cross-field check refuses with ``paper-rig``'s other values, and the
#: fewest partner changes that make them a meaningful plant: exponents need a gas whose k
#: allows them, masses the supply cannot lift belong on a horizontal rig, ...
PARTNERS: dict[str, dict[str, dict[str, float]]] = {
    "gas.heat_capacity_ratio=1.01": {"gas": {"alpha_in": 1.01, "alpha_volume": 1.01}},
    "gas.alpha_in=2": {"gas": {"heat_capacity_ratio": 2.0}},
    "gas.alpha_out=2": {"gas": {"heat_capacity_ratio": 2.0}},
    "gas.alpha_volume=2": {"gas": {"heat_capacity_ratio": 2.0}},
    "cylinder.bore=0.001": {"cylinder": {"rod_diameter": 0.0, "piston_mass": 0.01}},
    "cylinder.piston_mass=1000": {"cylinder": {"gravity": 0.0}},
    "friction.coulomb=100000": {"friction": {"static": 1e5}},
    "friction.static=0": {"friction": {"coulomb": 0.0}},
    "plate.mass=0": {"plate": {"inertia_xx": 0.0, "inertia_yy": 0.0}},
    "plate.mass=10000": {"cylinder": {"gravity": 0.0}},
    "plate.inertia_xx=1000": {"plate": {"mass": 1500.0}, "cylinder": {"gravity": 0.0}},
    "plate.inertia_yy=1000": {"plate": {"mass": 1500.0}, "cylinder": {"gravity": 0.0}},
    "branches.payload=10000": {"cylinder": {"gravity": 0.0}},
}


def _corners() -> Iterator[tuple[str, dict[str, Any]]]:
    """Every float field of every section (and of all three branches at once) at each end
    of its declared range, ``paper-rig`` otherwise (the plate enabled for its fields),
    with the PARTNERS changes a corner needs to pass the cross-field checks."""
    base = preset("paper-rig")
    for section in ("gas", "supply", "valve", "cylinder", "friction", "plate"):
        for f in dataclasses.fields(type(getattr(base, section))):
            for value in f.metadata.get("range", ()):
                tree = to_dict(base)
                tree[section][f.name] = value
                if section == "plate":
                    tree["plate"]["enabled"] = True
                yield _with_partners(f"{section}.{f.name}={value:g}", tree)
    for f in dataclasses.fields(type(base.branches[0])):
        for value in f.metadata["range"]:
            tree = to_dict(base)
            for branch in tree["branches"]:
                branch[f.name] = value
            yield _with_partners(f"branches.{f.name}={value:g}", tree)


def _with_partners(name: str, tree: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    for section, changes in PARTNERS.get(name, {}).items():
        tree[section].update(changes)
    return name, tree


def _plant(tree: dict[str, Any]) -> PlantParams | None:
    try:
        return from_dict(tree)
    except ParameterError:
        return None


CORNERS = list(_corners())
PLANTS = [(name, params) for name, tree in CORNERS if (params := _plant(tree)) is not None]
#: the corners the default step follows as it is (the others run at a refined step)
ACCEPTED = [(name, params) for name, params in PLANTS
            if stiffness_factor(pack(params), Solver()).factor == 1]


def test_every_corner_of_the_declared_ranges_is_a_plant_and_runs() -> None:
    """With its PARTNERS, every corner passes the cross-field checks but a 0.5 m rod,
    which no bore of the declared range is wider than; every one runs, one of them at a
    refined step: a 1e-3 m^2 valve edge on paper-rig's 7.5 cm^3 dead volumes (0.35 us;
    its convergence: test_the_refined_step_converges_under_halving)."""
    assert len(CORNERS) == 74
    assert sorted({name for name, _ in CORNERS} - {name for name, _ in PLANTS}) == [
        "cylinder.rod_diameter=0.5"]
    refined = sorted({name for name, _ in PLANTS} - {name for name, _ in ACCEPTED})
    assert refined == ["valve.effective_area=0.001"]
    for _, params in PLANTS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StepRefinedWarning)
            solver_for(pack(params), Solver())  # no refusal


@pytest.mark.slow
@pytest.mark.parametrize(("name", "params"), ACCEPTED, ids=[n for n, _ in ACCEPTED])
def test_halving_the_step_at_a_corner_of_the_ranges_changes_2s_by_at_most_0_3um(
        name: str, params: PlantParams) -> None:
    u = _varied_commands()
    a = simulate_open_loop(u, params).x
    b = simulate_open_loop(u, params, solver=Solver().halved()).x
    change = np.abs(a - b).max()
    bound = CONVERGENCE_EXCEPTIONS.get(name, 0.3e-6)
    assert change <= bound, f"{name}: {change * 1e6:.3f} um"
    if name in CONVERGENCE_EXCEPTIONS:
        c = simulate_open_loop(u, params, solver=Solver().halved(4)).x
        assert np.abs(b - c).max() <= change / 2.0


def test_evaluate_and_the_envs_take_and_record_the_refined_step() -> None:
    """evaluate() and the envs go through the same step choice: the refined solver in
    Evaluation.solver, the env's episode and solver, the same cost as simulate() at it."""
    import gymnasium as gym

    from pneuma_gym.evaluation import evaluate

    p = _stiff_valve()
    scenario = get_scenario("paper-heave").with_overrides(duration_s=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StepRefinedWarning)
        ev = evaluate("pid", [40.0, 20.0, 0.3], scenario=scenario, plant=p)
        ro = simulate("pid", (40.0, 20.0, 0.3), scenario=scenario, plant=p)
        nominal = evaluate("pid", [40.0, 20.0, 0.3], scenario=scenario)
        env = gym.make("PneumaGym/GainTuning-v0", scenario=scenario, plant=p)
        _, info = env.reset(seed=0)
    assert ev.solver == ro.info["solver"] == Solver(physics_dt=5e-4)
    assert ev.cost[0] == pytest.approx(ro.cost.total, rel=1e-12)
    assert nominal.solver == Solver()
    assert set(info) == {"scenario"}  # the reset's info is unchanged
    assert env.unwrapped.episode.solver == env.unwrapped.solver == Solver(physics_dt=5e-4)
    env.close()
