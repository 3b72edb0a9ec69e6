"""prepare_run / sample_demand: the resolved, packed and sampled inputs of every run."""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import CooperativeOptions
from pneuma_gym.errors import ParameterError, ScenarioError
from pneuma_gym.params import preset
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.pack import pack
from pneuma_gym.run_inputs import prepare_run, sample_demand

SHORT = scenarios.get_scenario("roll-pitch", duration_s=0.5)


def test_prepare_run_resolves_packs_and_samples() -> None:
    solver = Solver(control_period=2e-3, physics_dt=1e-3)
    run = prepare_run("paper-rig", SHORT, solver)
    params = preset("paper-rig")
    assert run.params == params and run.scenario is SHORT
    for got, want in zip(run.packed, pack(params, solver.control_period), strict=True):
        np.testing.assert_array_equal(got, want)
    dem = SHORT.sample(solver.control_period, radius=params.geometry.radius,
                       stroke_limit_m=params.cylinder.half_stroke)
    legs = run.demand.legs
    assert legs.shape == (250, 3) and legs.flags.c_contiguous and legs.dtype == np.float64
    np.testing.assert_array_equal(legs, dem.legs)
    np.testing.assert_array_equal(run.demand.pose, dem.pose)
    assert run.demand.duration_s == dem.duration_s == pytest.approx(0.5)
    assert run.demand.n_ticks == 250 and run.demand.scenario == "roll-pitch"


def test_prepare_run_takes_names() -> None:
    run = prepare_run("ideal", "paper-heave")
    assert run.scenario.name == "paper-heave" and run.params == preset("ideal")
    assert run.demand.n_ticks == round(run.scenario.duration_s / Solver().control_period)


def test_sample_demand_uses_the_plants_geometry() -> None:
    """A wider platform needs smaller leg motions for the same pose."""
    base = preset("ideal")
    wide = base.replace(geometry={"radius": 2 * base.geometry.radius})
    narrow = sample_demand(SHORT, base, Solver())
    widened = sample_demand(SHORT, wide, Solver())
    np.testing.assert_array_equal(narrow.pose, widened.pose)
    assert np.abs(widened.legs).max() > np.abs(narrow.legs).max()


def test_sample_demand_checks_the_controller_options() -> None:
    offset = float(-sample_demand(SHORT, preset("ideal"), Solver()).legs.min())
    assert offset > 0.0
    with pytest.raises(ParameterError, match="ratio difference form is singular"):
        sample_demand(SHORT, preset("ideal"), Solver(),
                      CooperativeOptions(difference="ratio", ratio_offset_m=offset))
    sample_demand(SHORT, preset("ideal"), Solver(),
                  CooperativeOptions(difference="ratio", ratio_offset_m=offset + 0.01))


def test_prepare_run_rejects_unknown_names() -> None:
    with pytest.raises(ScenarioError, match="unknown scenario"):
        prepare_run("ideal", "no-such-scenario")
    with pytest.raises(ParameterError, match="no-such-plant"):
        prepare_run("no-such-plant", SHORT)
