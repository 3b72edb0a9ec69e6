"""No numerical failure anywhere inside the declared parameter ranges (property-based).

Hypothesis draws cases of :mod:`pneuma_gym.robustness`: a plant anywhere in the declared
ranges (about 30 % of its fields perturbed, log-uniformly where a range is wide), a
controller with random gains and a library scenario; the closed loop must never leave its
physical bounds, and the simulator must never refuse the plant (a stiff one runs at a
finer step the solver picks). The CI runs ``PNEUMA_FUZZ_PLANTS`` cases (default 120,
~15 s); the full count is ``reliability/fuzz_plants.py --n 10000`` (docs/reliability.md).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneuma_gym.errors import ParameterError, StepRefinedWarning
from pneuma_gym.params import from_dict, to_dict
from pneuma_gym.plant import Solver, pack, simulate_open_loop
from pneuma_gym.plant.integrator import check_stiffness, stiffness_factor
from pneuma_gym.random_params import (
    draw_value,
    from_fields,
    perturbed_fields,
    random_valid_params,
)
from pneuma_gym.robustness import fuzz, run_case
from pneuma_gym.rollout import simulate
from pneuma_gym.scenarios import get_scenario

N_CASES = int(os.environ.get("PNEUMA_FUZZ_PLANTS", "120"))


@pytest.mark.slow
@settings(max_examples=N_CASES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(index=st.integers(0, 2**31 - 1), seed=st.integers(0, 2**16))
def test_no_valid_plant_fails_numerically_or_is_refused(index: int, seed: int) -> None:
    case = run_case(index, seed, duration=0.3)
    assert not case.error, (case.fields, case.controller, case.gains, case.scenario)
    assert not case.refused, (case.refused, case.fields)
    assert case.refinement >= 1


def test_the_drawn_plants_pass_every_check_and_spread_over_the_ranges() -> None:
    """Each draw is a valid plant (it packs) that differs from paper-rig in about 30 % of
    its fields, some by decades."""
    fields = []
    for i in range(40):
        params = random_valid_params(np.random.default_rng([7, i]))
        pack(params)  # the run-time checks
        assert from_dict(to_dict(params)) == params
        fields.append(perturbed_fields(params))
    counts = [len(f) for f in fields]
    assert 8 < np.mean(counts) < 25  # of ~60 fields
    areas = [f["valve.effective_area"] for f in fields if f.get("valve.effective_area", 0) > 0]
    assert max(areas) / min(areas) > 100


def test_draws_are_reproducible() -> None:
    a = random_valid_params(np.random.default_rng(3))
    assert a == random_valid_params(np.random.default_rng(3))
    assert a != random_valid_params(np.random.default_rng(4))
    first, again = vars(run_case(5, 1, 0.1)), vars(run_case(5, 1, 0.1))
    first.pop("wall_s"), again.pop("wall_s")
    assert first == again


def test_draw_value_respects_the_range_and_its_scale() -> None:
    rng = np.random.default_rng(0)
    wide = [draw_value(rng, 1e-6, 1.0) for _ in range(2000)]
    assert min(wide) >= 1e-6 and max(wide) <= 1.0
    assert np.mean(np.array(wide) < 1e-3) > 0.4  # log-uniform: half the draws below 1e-3
    narrow = [draw_value(rng, 0.9, 0.999) for _ in range(200)]
    assert min(narrow) >= 0.9 and max(narrow) <= 0.999
    zero = [draw_value(rng, 0.0, 1e-3) for _ in range(2000)]
    assert 0.05 < np.mean(np.array(zero) == 0.0) < 0.15
    with pytest.raises(ParameterError, match=r"fraction = 1.5"):
        random_valid_params(rng, fraction=1.5)


def test_the_report_counts_the_refined_cases_and_refuses_none() -> None:
    """fuzz() runs every case and refuses none; the few percent of draws too stiff for the
    default step run at a finer one, each counted with its factor."""
    report = fuzz(40, seed=11, duration=0.1)
    assert report.n == 40 and not report.failures and not report.rejected
    assert report.refused == 0 and not report.refusals
    cases = [run_case(i, 11, 0.1) for i in range(40)]
    assert [(i, f) for i, f, _ in report.refined] == [
        (c.index, c.refinement) for c in cases if c.refinement > 1]
    assert len(report.case_wall_s) == 40
    needing = [stiffness_factor(pack(random_valid_params(np.random.default_rng([11, i]))),
                                Solver()).factor for i in range(200)]
    assert 0 < sum(f > 1 for f in needing) < 30
    index = next(i for i, f in enumerate(needing) if f > 1)
    params = random_valid_params(np.random.default_rng([11, index]))
    with pytest.warns(StepRefinedWarning):
        tr = simulate_open_loop(np.zeros((20, 3)), params)
    assert tr.solver == Solver().refined(needing[index])
    with pytest.raises(ParameterError, match="too fast for this model"):
        check_stiffness(pack(params), Solver(adaptive=False))


#: Closed loops that once failed, as reliability/fuzz_plants.py reported them (the plant's
#: differences from paper-rig, the controller, its gains and the scenario, run for 0.5 s).
REGRESSIONS = {
    # a light leg chattering between stick and slip past the event budget: the rest of
    # the step was taken in one, unstable, segment
    "event-budget": ({
        "valve.effective_area": 7.928494176785067e-06, "valve.laminar_ratio": 0.9690051328693035,
        "valve.iso_critical_ratio": 0.2742995133326021,
        "valve.natural_frequency": 5.715238855480015, "valve.damping_ratio": 0.7771397137964517,
        "cylinder.piston_mass": 0.0034709641322127286,
        "sensors.position_resolution": 1.4676541757092263e-07,
        "sensors.position_rate": 1795.1367970922977,
        "branches[0].null_offset": 0.22381919895580682,
        "branches[0].valve_area_scale": 0.00040457446778729614,
        "branches[0].payload": 0.5677639100952033, "branches[1].null_offset": 0.039761059620802675,
        "branches[1].payload": 0.21091456329572056,
        "branches[2].friction_scale": 0.0844063356953803,
    }, "cooperative", [936.0808686904248, 86.5484523901013, 1.0876426695858306,
                       3.430439220269695], "multisine"),
    # a 4 g piston whose Stribeck slope cancels its viscous damping at one speed
    # (c/m = 2.8e5 1/s; the split looked only at the net damping)
    "viscous-decay": ({
        "valve.effective_area": 1.057860848670005e-05,
        "valve.iso_critical_ratio": 0.010415122092997461,
        "valve.natural_frequency": 36.32924282401733, "valve.damping_ratio": 0.10356594775907065,
        "cylinder.rod_diameter": 6.489455701513805e-05,
        "cylinder.piston_mass": 0.004137091414743771, "friction.viscous": 1150.4433912300583,
        "sensors.position_resolution": 2.700814262662043e-06,
        "branches[0].friction_scale": 0.4257574536715052,
        "branches[0].valve_area_scale": 5.6609674610827364e-05,
        "branches[2].viscous_scale": 0.08059668901515628,
        "branches[2].dead_volume_scale": 8.071740194067255,
    }, "cooperative", [19.91597073026783, 51.13970305001082, 2.9508412054266038,
                       20.503350999859453], "paper-single-0.5"),
}


@pytest.mark.parametrize("name", list(REGRESSIONS))
def test_closed_loops_that_once_failed_run(name: str) -> None:
    fields, controller, gains, scenario = REGRESSIONS[name]
    params = from_fields(fields)
    assert perturbed_fields(params) == fields
    ro = simulate(controller, gains, plant=params, seed=0, raise_on_failure=True,
                  scenario=get_scenario(scenario).with_overrides(duration_s=0.5))
    assert np.isfinite(ro.x).all() and not ro.cost.failed


def test_from_fields_refuses_a_bad_name() -> None:
    with pytest.raises(ParameterError, match=r"branches\[i\] needs i in 0..2"):
        from_fields({"branches[3].payload": 1.0})
    with pytest.raises(ParameterError, match=r"not section\.field"):
        from_fields({"payload": 1.0})
