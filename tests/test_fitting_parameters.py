"""The fit's parameter space: dotted names, default and given bounds, scaling, plants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pneuma_gym.errors import ParameterError
from pneuma_gym.fitting.parameters import (
    DEFAULT_FACTOR,
    DEFAULT_PARAMETERS,
    SIGNED_HALF_WIDTH,
    expand_names,
    parameter_space,
)
from pneuma_gym.params import preset

BASE = preset("paper-rig")


def test_names_expand_split_and_keep_order() -> None:
    assert expand_names("friction.coulomb, branches[*].null_offset") == [
        "friction.coulomb", "branches[0].null_offset", "branches[1].null_offset",
        "branches[2].null_offset"]
    assert expand_names(["branches.payload", "valve.effective_area"]) == [
        "branches.payload", "valve.effective_area"]
    assert len(expand_names(DEFAULT_PARAMETERS)) == 8


@pytest.mark.parametrize(("names", "match"), [
    ("friction", "is not 'section.field'"),
    ("branches[3].payload", r"branch index '3'"),
    ("valve[1].underlap", "only branches take an index"),
    ("friction.coulomb,friction.coulomb", "named twice"),
    ("branches.payload,branches[1].payload", "set the same field"),
    ("", "no fit parameters"),
])
def test_bad_names_are_refused(names: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        expand_names(names)


@pytest.mark.parametrize(("name", "match"), [
    ("fiction.coulomb", "did you mean 'friction'"),
    ("friction.colomb", "did you mean 'coulomb'"),
    ("valve.flow_model", "not a numeric field"),
    ("plate.enabled", "not a numeric field"),
])
def test_unknown_sections_and_fields_suggest_the_valid_ones(name: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        parameter_space(BASE, name)


def test_default_bounds_scale_around_the_base_value() -> None:
    space = parameter_space(BASE, "friction.viscous,branches[1].null_offset")
    visc, offset = space.parameters
    v = BASE.friction.viscous
    assert (visc.low, visc.high) == pytest.approx((v / DEFAULT_FACTOR, v * DEFAULT_FACTOR))
    assert visc.log and visc.unit == "N s/m"
    o = BASE.branches[1].null_offset
    assert (offset.low, offset.high) == pytest.approx((o - SIGNED_HALF_WIDTH,
                                                       o + SIGNED_HALF_WIDTH))
    assert not offset.log
    np.testing.assert_allclose(space.base_values(), [v, o])


def test_default_bounds_stay_in_the_declared_range() -> None:
    (under,) = parameter_space(BASE, "valve.underlap").parameters
    assert under.low >= 0.0 and under.high <= 0.5  # declared range [0, 0.5]


def test_a_zero_base_value_needs_bounds_and_given_bounds_apply() -> None:
    with pytest.raises(ParameterError, match=r"--bounds branches.payload=LO:HI"):
        parameter_space(BASE, "branches.payload")
    (payload,) = parameter_space(BASE, "branches.payload",
                                 {"branches.payload": (0.0, 2.0)}).parameters
    assert (payload.low, payload.high, payload.log) == (0.0, 2.0, False)


@pytest.mark.parametrize(("bounds", "match"), [
    ({"friction.viscous": (10.0, 2e5)}, r"leave its valid range \[0, 100000\]"),
    ({"friction.viscous": (50.0, 50.0)}, "low < high"),
    ({"friction.viscous": (math.nan, 50.0)}, "finite"),
    ({"friction.coulomb": (1.0, 2.0)}, "not fitted"),
])
def test_bad_bounds_are_refused(bounds: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        parameter_space(BASE, "friction.viscous", bounds)


def test_star_bounds_apply_to_the_three_branches() -> None:
    space = parameter_space(BASE, "branches[*].friction_scale",
                            {"branches[*].friction_scale": (0.5, 2.0)})
    assert [(p.low, p.high) for p in space.parameters] == [(0.5, 2.0)] * 3


def test_z_maps_onto_the_bounds_linearly_or_logarithmically() -> None:
    space = parameter_space(BASE, "friction.viscous,branches[0].null_offset")
    visc, off = space.parameters
    values = space.values(np.array([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]]))
    np.testing.assert_allclose(values[:, 0], [visc.low, math.sqrt(visc.low * visc.high),
                                              visc.high])
    np.testing.assert_allclose(values[:, 1], [off.low, 0.5 * (off.low + off.high), off.high])
    z = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    np.testing.assert_allclose(space.z(space.values(z)), z, atol=1e-12)


def test_apply_sets_shared_and_per_branch_fields() -> None:
    space = parameter_space(BASE, "branches.payload,branches[2].null_offset",
                            {"branches.payload": (0.0, 2.0)})
    plant = space.apply([0.7, -0.01])
    assert [b.payload for b in plant.branches] == [0.7, 0.7, 0.7]
    assert plant.branches[2].null_offset == -0.01
    assert plant.branches[1].null_offset == BASE.branches[1].null_offset
    assert plant.friction == BASE.friction  # everything else as it was


def test_fitting_coulomb_alone_keeps_the_static_ratio() -> None:
    space = parameter_space(BASE, "friction.coulomb")
    plant = space.apply([20.0])
    ratio = BASE.friction.static / BASE.friction.coulomb
    assert plant.friction.coulomb == 20.0
    assert plant.friction.static == pytest.approx(20.0 * ratio)
    both = parameter_space(BASE, "friction.coulomb,friction.static")
    with pytest.raises(ParameterError, match="static"):
        both.apply([40.0, 30.0])  # static below Coulomb: an infeasible candidate


def test_apply_checks_the_number_of_values() -> None:
    with pytest.raises(ParameterError, match="got 1 values for the 2 fit parameters"):
        parameter_space(BASE, "friction.viscous,valve.effective_area").apply([1.0])
