"""Tests of pneuma_gym.controllers.cooperative_errors (paper Eq. 18-22)."""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym.controllers.cooperative_errors import (
    FORMS,
    average_matrix,
    cooperative_errors,
    difference_matrix,
)
from pneuma_gym.errors import CommandError, ParameterError

RNG = np.random.default_rng(12345)


def _random_case(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    demand = RNG.uniform(-0.04, 0.04, size=shape)
    position = demand + RNG.normal(0.0, 0.005, size=shape)
    return demand, position


def test_average_matrix_n3_matches_eq22() -> None:
    expected = 0.5 * np.array([[1, 1, 0], [0, 1, 1], [1, 0, 1]], dtype=float)
    np.testing.assert_array_equal(average_matrix(3), expected)


def test_difference_matrix_n3_matches_eq22() -> None:
    d1, d2, d3 = 0.01, 0.02, 0.03
    expected = np.array([[-d2, d1, 0.0], [0.0, -d3, d2], [d3, 0.0, -d1]])
    np.testing.assert_allclose(difference_matrix([d1, d2, d3]), expected)


def test_difference_matrix_rows_equal_eq20() -> None:
    demand, position = _random_case((4,))
    e = demand - position
    c2e = difference_matrix(demand) @ e
    n = 4
    eq20 = [demand[i] * e[(i + 1) % n] - demand[(i + 1) % n] * e[i] for i in range(n)]
    np.testing.assert_allclose(c2e, eq20)


def test_difference_matrix_batched_shape() -> None:
    demand, _ = _random_case((7, 3))
    c2 = difference_matrix(demand)
    assert c2.shape == (7, 3, 3)
    np.testing.assert_allclose(c2[5], difference_matrix(demand[5]))


@pytest.mark.parametrize("form", FORMS)
def test_equal_errors_give_zero_difference_error(form: str) -> None:
    # Same demand on every leg and the same error: perfectly synchronised.
    demand = np.full((50, 3), 0.02)
    position = demand - 0.003
    _, eps_d = cooperative_errors(demand, position, form=form)
    np.testing.assert_allclose(eps_d, 0.0, atol=1e-15)


def test_equal_errors_different_demands_plain_difference_is_zero() -> None:
    demand, _ = _random_case((20, 3))
    position = demand - 0.004
    _, eps_d = cooperative_errors(demand, position)
    np.testing.assert_allclose(eps_d, 0.0, atol=1e-15)


def test_average_error_is_c1_e() -> None:
    demand, position = _random_case((100, 3))
    eps_a, _ = cooperative_errors(demand, position)
    e = demand - position
    np.testing.assert_allclose(eps_a, e @ average_matrix(3).T)
    # Eq. 18 written out for pair C = (3, 1).
    np.testing.assert_allclose(eps_a[:, 2], (e[:, 2] + e[:, 0]) / 2)


def test_plain_difference_is_demand_difference_minus_measured_difference() -> None:
    demand, position = _random_case((30, 3))
    _, eps_d = cooperative_errors(demand, position, form="difference")
    for i, j in ((0, 1), (1, 2), (2, 0)):
        expected = (demand[:, i] - demand[:, j]) - (position[:, i] - position[:, j])
        np.testing.assert_allclose(eps_d[:, i], expected)


def test_ratio_form_equals_eq19_directly() -> None:
    demand, position = _random_case((40, 3))
    off = 0.05
    _, eps_d = cooperative_errors(demand, position, form="ratio", offset_m=off)
    p, pd = position + off, demand + off
    for i in range(3):
        j = (i + 1) % 3
        expected = p[:, j] / pd[:, j] - p[:, i] / pd[:, i]
        np.testing.assert_allclose(eps_d[:, i], expected, rtol=1e-12)


def test_product_form_equals_c2_e() -> None:
    demand, position = _random_case((40, 3))
    off = 0.05
    _, eps_d = cooperative_errors(demand, position, form="product", offset_m=off)
    c2 = difference_matrix(demand + off)  # (N, 3, 3)
    e = demand - position
    np.testing.assert_allclose(eps_d, np.einsum("nij,nj->ni", c2, e), atol=1e-18)


def test_product_is_minus_demand_product_times_ratio() -> None:
    demand, position = _random_case((40, 3))
    _, ratio = cooperative_errors(demand, position, form="ratio")
    _, prod = cooperative_errors(demand, position, form="product")
    pd = demand + 0.05
    np.testing.assert_allclose(prod, -pd * np.roll(pd, -1, axis=-1) * ratio, atol=1e-15)


def test_n4_ring() -> None:
    demand, position = _random_case((10, 4))
    eps_a, eps_d = cooperative_errors(demand, position, form="product")
    assert eps_a.shape == eps_d.shape == (10, 4)
    e = demand - position
    np.testing.assert_allclose(eps_a, e @ average_matrix(4).T)
    np.testing.assert_allclose(
        eps_d, np.einsum("nij,nj->ni", difference_matrix(demand + 0.05), e), atol=1e-18
    )
    # Wrap-around pair (4, 1).
    np.testing.assert_allclose(eps_a[:, 3], (e[:, 3] + e[:, 0]) / 2)


def test_broadcast_constant_demand() -> None:
    demand = np.array([0.01, -0.02, 0.0])
    _, position = _random_case((6, 3))
    eps_a, eps_d = cooperative_errors(demand, position)
    assert eps_a.shape == eps_d.shape == (6, 3)
    ref_a, ref_d = cooperative_errors(np.broadcast_to(demand, (6, 3)), position)
    np.testing.assert_array_equal(eps_a, ref_a)
    np.testing.assert_array_equal(eps_d, ref_d)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_n_less_than_3_raises(n: int) -> None:
    with pytest.raises(ValueError, match="n >= 3"):
        average_matrix(n)
    arr = np.zeros((5, n))
    with pytest.raises(ValueError, match="n >= 3"):
        cooperative_errors(arr, arr)
    with pytest.raises(ValueError, match="n >= 3"):
        difference_matrix(np.zeros(n))


def test_ratio_form_singular_demand_raises() -> None:
    demand = np.array([[0.01, -0.05, 0.02]])  # -0.05 + 0.05 offset = 0
    with pytest.raises(CommandError, match="singular"):
        cooperative_errors(demand, demand, form="ratio")
    with pytest.raises(ValueError, match="singular"):
        cooperative_errors(np.zeros((3, 3)), np.zeros((3, 3)), form="ratio", offset_m=0.0)
    # The product form has no singularity.
    cooperative_errors(demand, demand, form="product")


def test_unknown_form_lists_choices() -> None:
    z = np.zeros((2, 3))
    with pytest.raises(ParameterError, match="difference, product, ratio") as info:
        cooperative_errors(z, z, form="ration")  # type: ignore[arg-type]
    assert isinstance(info.value, ValueError)
    assert "did you mean 'ratio'" in str(info.value)


def test_bad_inputs_raise() -> None:
    with pytest.raises(CommandError, match="position contains NaN"):
        cooperative_errors(np.zeros(3), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(CommandError, match="same number of actuators"):
        cooperative_errors(np.zeros((4, 3)), np.zeros((4, 4)))
    with pytest.raises(CommandError, match="do not broadcast"):
        cooperative_errors(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ParameterError, match="integer"):
        average_matrix(3.0)  # type: ignore[arg-type]
