"""Tests of pneuma_gym.kinematics (paper Sec. 3.1 Eq. 9-11, Sec. 4.2.1 Eq. 23-24)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pneuma_gym import kinematics as kin
from pneuma_gym.errors import ParameterError
from pneuma_gym.params import Geometry

R = Geometry().radius


def _random_workspace_poses(
    n: int, seed: int = 7, leg: float = 0.05
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random poses inside the workspace: forward kinematics of random legs in the box."""
    rng = np.random.default_rng(seed)
    H = rng.uniform(-leg, leg, size=(n, 3))
    return kin.forward(H)


# ----------------------------------------------------------------- matrices


def test_a_matrix_matches_eq9() -> None:
    r = 0.1
    s3 = math.sqrt(3.0)
    expected = np.array(
        [[-2 / (3 * r), 1 / (3 * r), 1 / (3 * r)], [0, s3 / (3 * r), -s3 / (3 * r)], [1 / 3] * 3]
    )
    np.testing.assert_allclose(kin.A_matrix(r), expected, rtol=1e-15)


@pytest.mark.parametrize("r", [0.05, R, 0.3])
def test_a_inverse_is_the_inverse(r: float) -> None:
    np.testing.assert_allclose(kin.A_inverse(r) @ kin.A_matrix(r), np.eye(3), atol=1e-14)
    np.testing.assert_allclose(
        kin.A_inverse(r), np.linalg.inv(kin.A_matrix(r)), rtol=1e-12, atol=1e-15
    )


def test_default_radius_is_geometry_default() -> None:
    assert kin.DEFAULT_RADIUS == R
    np.testing.assert_array_equal(kin.A_matrix(), kin.A_matrix(R))


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_radius_raises(bad: float) -> None:
    with pytest.raises(ParameterError, match="radius"):
        kin.forward(np.zeros(3), radius=bad)


# ----------------------------------------------------------------- forward / inverse


def test_forward_of_level_platform() -> None:
    alpha, beta, h = kin.forward([0.02, 0.02, 0.02])
    assert alpha == 0.0 and beta == 0.0
    assert h == pytest.approx(0.02, abs=1e-17)
    assert np.shape(alpha) == ()


def test_forward_satisfies_eq9() -> None:
    rng = np.random.default_rng(1)
    H = rng.uniform(-0.05, 0.05, size=(200, 3))
    alpha, beta, h = kin.forward(H)
    q = np.stack([np.tan(beta) / np.cos(alpha), np.tan(alpha), h], axis=-1)
    np.testing.assert_allclose(q, H @ kin.A_matrix().T, atol=1e-15)


def test_forward_matches_eq10_cos_alpha_form() -> None:
    rng = np.random.default_rng(2)
    H = rng.uniform(-0.05, 0.05, size=(100, 3))
    h1, h2, h3 = H.T
    alpha, beta, _ = kin.forward(H)
    alpha_eq = np.arctan(math.sqrt(3) * (h2 - h3) / (3 * R))
    beta_eq = np.arctan(np.cos(alpha_eq) * (-2 * h1 + h2 + h3) / (3 * R))
    np.testing.assert_allclose(alpha, alpha_eq, atol=1e-15)
    np.testing.assert_allclose(beta, beta_eq, atol=1e-15)


def test_h_is_mean_of_legs() -> None:
    rng = np.random.default_rng(3)
    H = rng.uniform(-0.05, 0.05, size=(50, 3))
    _, _, h = kin.forward(H)
    np.testing.assert_allclose(h, H.mean(axis=-1), atol=1e-17)
    legs = kin.inverse(0.1, -0.2, 0.013)
    assert legs.mean() == pytest.approx(0.013, abs=1e-16)


def test_sign_conventions() -> None:
    # Leg 2 (at +y) up, leg 3 (at -y) down: positive alpha. Leg 1 (at +x) down: positive beta.
    alpha, beta, _ = kin.forward([0.0, 0.01, -0.01])
    assert alpha > 0 and beta == pytest.approx(0.0, abs=1e-18)
    alpha, beta, _ = kin.forward([-0.02, 0.01, 0.01])
    assert beta > 0 and alpha == 0.0
    # Plane normal (Eq. 5) equals z_r of R_x R_y (Eq. 4).
    H = np.array([0.013, -0.021, 0.034])
    a, b, _ = kin.forward(H)
    h1, h2, h3 = H
    n = np.array([-2 * h1 + h2 + h3, -math.sqrt(3) * (h2 - h3), 3 * R])
    z_r = np.array([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])
    np.testing.assert_allclose(n / np.linalg.norm(n), z_r, atol=1e-15)


def test_round_trip_pose_to_legs_to_pose() -> None:
    alpha, beta, h = _random_workspace_poses(5000, seed=11)
    a2, b2, h2 = kin.forward(kin.inverse(alpha, beta, h))
    np.testing.assert_allclose(a2, alpha, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b2, beta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(h2, h, rtol=0, atol=1e-12)


def test_round_trip_legs_to_pose_to_legs() -> None:
    rng = np.random.default_rng(12)
    H = rng.uniform(-0.05, 0.05, size=(5000, 3))
    np.testing.assert_allclose(kin.inverse(*kin.forward(H)), H, rtol=0, atol=1e-12)


def test_round_trip_other_radius() -> None:
    rng = np.random.default_rng(13)
    H = rng.uniform(-0.05, 0.05, size=(100, 3))
    r = 0.2
    np.testing.assert_allclose(kin.inverse(*kin.forward(H, r), radius=r), H, atol=1e-12)
    # A different radius gives different angles: the radius is really used.
    assert not np.allclose(kin.forward(H, r)[0], kin.forward(H)[0])


def test_inverse_broadcasts() -> None:
    alpha = np.linspace(-0.2, 0.2, 4)[:, None]
    beta = np.linspace(-0.1, 0.1, 5)[None, :]
    legs = kin.inverse(alpha, beta, 0.01)
    assert legs.shape == (4, 5, 3)
    np.testing.assert_allclose(legs[2, 3], kin.inverse(alpha[2, 0], beta[0, 3], 0.01))
    assert kin.inverse(0.0, 0.0, 0.0).shape == (3,)


def test_heave_only_gives_equal_legs() -> None:
    h = np.array([-0.03, 0.0, 0.03])
    legs = kin.inverse(0.0, 0.0, h)
    np.testing.assert_array_equal(legs, np.repeat(h[:, None], 3, axis=1))


def test_forward_shapes() -> None:
    H = np.zeros((2, 7, 3))
    out = kin.forward(H)
    assert isinstance(out, tuple) and len(out) == 3
    assert all(o.shape == (2, 7) for o in out)


@pytest.mark.parametrize("shape", [(), (2,), (4, 2)])
def test_wrong_leg_shape_raises(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        kin.forward(np.zeros(shape))


# ----------------------------------------------------------------- Jacobians


def test_jacobian_matches_central_differences() -> None:
    rng = np.random.default_rng(21)
    H = rng.uniform(-0.05, 0.05, size=(64, 3))
    eps = 1e-6
    fd = np.empty((64, 3, 3))
    for j in range(3):
        dH = np.zeros(3)
        dH[j] = eps
        plus = np.stack(kin.forward(H + dH), axis=-1)
        minus = np.stack(kin.forward(H - dH), axis=-1)
        fd[:, :, j] = (plus - minus) / (2 * eps)
    J = kin.jacobian(H)
    assert J.shape == (64, 3, 3)
    np.testing.assert_allclose(J, fd, rtol=1e-7, atol=1e-7)


def test_jacobian_at_level_pose_equals_a_matrix() -> None:
    # At alpha = beta = 0, d(tan b / cos a, tan a, h) = d(b, a, h): rows 1 and 2 of A swap.
    J = kin.jacobian(np.zeros(3))
    A = kin.A_matrix()
    np.testing.assert_allclose(J, A[[1, 0, 2]], atol=1e-14)


def test_inverse_jacobian_matches_central_differences() -> None:
    alpha, beta, h = _random_workspace_poses(64, seed=22)
    eps = 1e-7
    pose = np.stack([alpha, beta, h], axis=-1)
    fd = np.empty((64, 3, 3))
    for j in range(3):
        dp = np.zeros(3)
        dp[j] = eps
        plus = kin.inverse(*(pose + dp).T)
        minus = kin.inverse(*(pose - dp).T)
        fd[:, :, j] = (plus - minus) / (2 * eps)
    np.testing.assert_allclose(kin.inverse_jacobian(alpha, beta, h), fd, rtol=1e-7, atol=1e-9)


def test_inverse_jacobian_is_matrix_inverse_of_jacobian() -> None:
    rng = np.random.default_rng(23)
    H = rng.uniform(-0.05, 0.05, size=(100, 3))
    prod = kin.jacobian(H) @ kin.inverse_jacobian(*kin.forward(H))
    np.testing.assert_allclose(prod, np.broadcast_to(np.eye(3), prod.shape), atol=1e-12)


# ----------------------------------------------------------------- workspace


def test_paper_tilt_range_22_63_deg() -> None:
    # Sec. 5.2: +-30 mm strokes give a tilt range of (-22.63 deg, 22.63 deg).
    alpha, _, _ = kin.forward([0.0, 0.03, -0.03])
    deg = math.degrees(float(alpha))
    assert deg == pytest.approx(math.degrees(math.atan(0.06 / (math.sqrt(3) * R))), abs=1e-12)
    # The paper's value is rounded to 0.01 deg. The default r = 83.14 mm (triangle side
    # 144 mm) gives 22.6195 deg, 0.0105 deg below 22.63; r = 83.10 mm gives 22.629 deg.
    assert deg == pytest.approx(22.63, abs=0.011)
    ext = kin.workspace_extent(-0.03, 0.03)
    assert ext.max_abs_alpha_deg == pytest.approx(deg, abs=1e-12)
    assert ext.max_abs_alpha_deg == pytest.approx(22.63, abs=0.011)


def test_workspace_extent_closed_form() -> None:
    for lo, hi, r in [(-0.05, 0.05, R), (-0.03, 0.03, R), (-0.01, 0.04, 0.12)]:
        ext = kin.workspace_extent(lo, hi, r)
        s = hi - lo
        assert ext.max_abs_alpha == pytest.approx(math.atan(s / (math.sqrt(3) * r)), rel=1e-14)
        assert ext.max_abs_beta == pytest.approx(math.atan(2 * s / (3 * r)), rel=1e-14)
        assert ext.h_min == pytest.approx(lo) and ext.h_max == pytest.approx(hi)
        assert ext.radius == r and ext.leg_min == lo and ext.leg_max == hi


def test_workspace_extent_bounds_random_legs() -> None:
    ext = kin.workspace_extent()
    rng = np.random.default_rng(31)
    alpha, beta, h = kin.forward(rng.uniform(-0.05, 0.05, size=(100_000, 3)))
    assert np.abs(alpha).max() <= ext.max_abs_alpha
    assert np.abs(beta).max() <= ext.max_abs_beta
    # The sampled extremes come close to the computed ones (they are attained).
    assert np.abs(alpha).max() > 0.9 * ext.max_abs_alpha
    assert np.abs(beta).max() > 0.9 * ext.max_abs_beta
    assert ext.h_min <= h.min() and h.max() <= ext.h_max


def test_workspace_extent_is_frozen_and_validates() -> None:
    ext = kin.workspace_extent()
    with pytest.raises(AttributeError):
        ext.max_abs_alpha = 0.0  # type: ignore[misc]
    with pytest.raises(ParameterError, match="leg_min < leg_max"):
        kin.workspace_extent(0.05, -0.05)


def test_pose_in_workspace() -> None:
    alpha, beta, h = _random_workspace_poses(1000, seed=41, leg=0.05)
    assert kin.pose_in_workspace(alpha, beta, h).all()
    # Same poses, tighter legs: some are out, and exactly those whose legs exceed 30 mm.
    inside = kin.pose_in_workspace(alpha, beta, h, leg_min=-0.03, leg_max=0.03)
    legs = kin.inverse(alpha, beta, h)
    np.testing.assert_array_equal(inside, np.all(np.abs(legs) <= 0.03, axis=-1))
    assert 0 < inside.sum() < inside.size
    assert inside.shape == (1000,)


def test_pose_in_workspace_boundaries() -> None:
    ext = kin.workspace_extent(-0.03, 0.03)
    # The extreme alpha (h2 = +30, h3 = -30, h1 = 0) is on the boundary: in, a bit more is out.
    assert kin.pose_in_workspace(ext.max_abs_alpha, 0.0, 0.0, -0.03, 0.03)
    assert not kin.pose_in_workspace(ext.max_abs_alpha + 1e-6, 0.0, 0.0, -0.03, 0.03)
    # Tilt capacity shrinks with height: a pose fine at h = 0 is out at h = 25 mm.
    assert kin.pose_in_workspace(0.2, 0.0, 0.0, -0.03, 0.03)
    assert not kin.pose_in_workspace(0.2, 0.0, 0.025, -0.03, 0.03)
    # Angles beyond +-90 deg are outside even though tan wraps around.
    assert not kin.pose_in_workspace(math.pi, 0.0, 0.0)
    assert not kin.pose_in_workspace(0.0, 0.0, 0.06)


# ----------------------------------------------------------------- signal selection


def test_selection_matrix_matches_eq23() -> None:
    T = kin.selection_matrix()
    assert T.shape == (9, 3)
    x = np.array([0.01, -0.02, 0.035])
    x1, x2, x3 = x
    expected = [
        (x1 + x2) / 2, (x2 + x3) / 2, (x3 + x1) / 2,
        x1 - x2, x2 - x3, x3 - x1,
        x1, x2, x3,
    ]  # fmt: skip
    np.testing.assert_allclose(T @ x, expected, atol=1e-17)
    np.testing.assert_allclose(kin.signals(x), expected, atol=1e-17)
    assert kin.signals(np.zeros((5, 2, 3))).shape == (5, 2, 9)
    T[0, 0] = 99.0  # a copy: the module's matrix is unchanged
    assert kin.selection_matrix()[0, 0] == 0.5


def test_known_independent_and_dependent_triples() -> None:
    assert kin.is_independent(("a12", "a23", "a31"))
    assert kin.is_independent(("x1", "x2", "x3"))
    assert kin.is_independent(["a12", "e23", "x3"])
    assert not kin.is_independent(("e12", "e23", "e31"))  # they sum to zero
    assert not kin.is_independent(("a12", "a23", "e31"))  # a12 - a23 = -e31/2
    assert not kin.is_independent(("x1", "x2", "a12"))  # a12 = (x1 + x2)/2


def test_signal_selection_count() -> None:
    # 84 triples; dependent ones lie in a plane: 3 coordinate planes with 4 signals each
    # (x_i, x_j, a_ij, e_ij -> C(4,3) = 4 triples each), sum-zero plane {e12, e23, e31}
    # (1), and the three {a_ij, a_jk, e_ki} (3): 84 - 12 - 1 - 3 = 68.
    selections = kin.signal_selections()
    assert len(selections) == 68
    assert len(set(selections)) == 68
    assert ("e12", "e23", "e31") not in selections
    assert ("a12", "a23", "a31") in selections
    assert ("x1", "x2", "x3") in selections


def test_signal_selections_order_and_rank() -> None:
    selections = kin.signal_selections()
    names = kin.SIGNAL_NAMES
    order = [tuple(names.index(n) for n in s) for s in selections]
    assert order == sorted(order)
    T = kin.selection_matrix()
    all_triples = list(itertools.combinations(range(9), 3))
    expected = [t for t in all_triples if abs(np.linalg.det(T[list(t)])) > 1e-9]
    assert order == expected


def test_every_selection_reconstructs_positions() -> None:
    rng = np.random.default_rng(51)
    x = rng.uniform(-0.05, 0.05, size=(20, 3))
    all_signals = kin.signals(x)
    for triple in kin.signal_selections():
        idx = [kin.SIGNAL_NAMES.index(n) for n in triple]
        Ts = kin.selection_rows(triple)
        np.testing.assert_array_equal(Ts, kin.selection_matrix()[idx])
        c = all_signals[:, idx]
        x_rec = np.linalg.solve(Ts, c.T).T
        np.testing.assert_allclose(x_rec, x, atol=1e-14)
        # ... and hence all nine signals (Sec. 4.2.1).
        np.testing.assert_allclose(kin.signals(x_rec), all_signals, atol=1e-14)


def test_unknown_signal_name_raises_with_choices() -> None:
    with pytest.raises(ValueError, match=r"unknown signal 'a13'.*valid choices: a12, a23"):
        kin.is_independent(("a13", "a23", "x1"))
    with pytest.raises(ParameterError, match="did you mean 'x1'"):
        kin.is_independent(("X1", "a23", "x2"))


@pytest.mark.parametrize("names", [("a12", "a12", "x1"), ("a12", "x1"), "a12", ("x1",) * 4])
def test_malformed_selection_raises(names: object) -> None:
    with pytest.raises(ParameterError, match="three"):
        kin.is_independent(names)  # type: ignore[arg-type]
