"""Confidence intervals of a fit, checked on linear least squares where the truth is known."""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym.fitting.parameters import parameter_space
from pneuma_gym.fitting.statistics import (
    RESOLUTION_REL,
    Z95,
    cluster_covariance,
    confidence,
    profile,
    regression_jacobian,
    regression_points,
    valley_paths,
)
from pneuma_gym.params import preset

#: two linearly scaled parameters: z maps onto [-0.05, 0.05] + offset
SPACE = parameter_space(preset("ideal"), "branches[0].null_offset,branches[1].null_offset")


def test_regression_jacobian_is_exact_for_a_linear_map() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    z = np.array([0.1, -0.2, 0.3])
    pts = regression_points(z, 1e-3, 12)
    jac = regression_jacobian(z, pts, a @ z, pts @ a.T)
    np.testing.assert_allclose(jac, a, atol=1e-9)


def test_singleton_clusters_give_the_heteroscedasticity_robust_covariance() -> None:
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(40, 2))
    r = rng.normal(size=40)
    bread = np.linalg.inv(jac.T @ jac)
    hc = bread @ (jac.T * r**2) @ jac @ bread * 40 / 39 * 39 / 38
    np.testing.assert_allclose(cluster_covariance(r, jac, np.arange(40)), hc, rtol=1e-12)


def _linear_fit(rng: np.random.Generator, m: int, cluster: int, common: float,
                noise_sd: float = 1.0):
    """A linear model r(z) = A (z - z_true) + noise with a common part per cluster (and
    sensitivities A alike within a cluster, as in neighbouring samples of a log): its
    least-squares estimate, residuals and Jacobian."""
    labels = np.arange(m) // cluster
    a = rng.normal(size=(labels.max() + 1, 2))[labels] + 0.3 * rng.normal(size=(m, 2))
    noise = noise_sd * (rng.normal(size=m) + common * rng.normal(size=labels.max() + 1)[labels])
    z_true = np.array([0.2, -0.3])
    z_hat = z_true - np.linalg.lstsq(a, noise, rcond=None)[0]  # minimises |A dz + noise|
    resid = a @ (z_hat - z_true) + noise
    return z_true, z_hat, resid, a, labels


@pytest.mark.parametrize("common", [0.0, 2.0])
def test_the_95_percent_intervals_cover_the_truth_about_95_percent(common: float) -> None:
    """Correlated noise within clusters (common > 0) is what the sandwich is for: the
    intervals keep their coverage, where intervals assuming independent residuals would
    cover far less."""
    rng = np.random.default_rng(2)
    covered = naive_covered = 0
    n = 400
    for _ in range(n):
        z_true, z_hat, resid, a, labels = _linear_fit(rng, 600, 20, common)
        conf = confidence(SPACE, z_hat, resid, a, labels, z_hat[None],
                          np.array([resid @ resid / 600]), jitter=0.0)
        truth = SPACE.values(z_true)
        covered += bool(np.all((conf.low <= truth) & (truth <= conf.high)))
        sd = np.sqrt(np.diag(np.linalg.inv(a.T @ a)) * conf.s2)
        naive_covered += bool(np.all(np.abs(z_hat - z_true) <= Z95 * sd))
    joint = 0.95**2  # both parameters inside (independent estimates, roughly)
    assert abs(covered / n - joint) < 0.06
    if common:
        assert naive_covered / n < joint - 0.2


def test_the_jitter_band_widens_the_interval_to_the_near_best_candidates() -> None:
    rng = np.random.default_rng(3)
    _, z_hat, resid, a, labels = _linear_fit(rng, 600, 1, 0.0)
    best = resid @ resid / 600
    far = z_hat + np.array([0.5, 0.0])  # as good as the best, as far as the jitter tells
    worse = z_hat + np.array([0.0, 0.5])
    conf = confidence(SPACE, z_hat, resid, a, labels, np.stack([z_hat, far, worse]),
                      np.array([best, best + 0.01, best + 10.0]), jitter=0.01)
    assert conf.band_size == 2
    assert conf.high[0] == pytest.approx(SPACE.values(far)[0])
    assert conf.high[1] < SPACE.values(worse)[1]
    assert conf.linear_high[0] < conf.high[0]


def test_correlated_parameters_are_not_identifiable() -> None:
    rng = np.random.default_rng(4)
    col = rng.normal(size=(300, 1))
    a = np.hstack([col, col + 1e-3 * rng.normal(size=(300, 1))])  # nearly one direction
    z = np.array([0.0, 0.0])
    r = 1e-3 * rng.normal(size=300)
    conf = confidence(SPACE, z, r, a, np.arange(300), z[None], np.array([r @ r / 300]), 0.0)
    assert abs(conf.correlation[0, 1]) > 0.95
    assert conf.partners(0) == [SPACE.names[1]]
    assert not conf.identifiable.any()


def test_a_fit_away_from_its_minimum_is_not_converged() -> None:
    rng = np.random.default_rng(5)
    _, z_hat, resid, a, labels = _linear_fit(rng, 600, 1, 0.0, noise_sd=0.01)
    off = z_hat + np.array([0.01, 0.0])
    r_off = resid + a @ (off - z_hat)
    at_min = confidence(SPACE, z_hat, resid, a, labels, z_hat[None],
                        np.array([resid @ resid / 600]), 0.0)
    away = confidence(SPACE, off, r_off, a, labels, off[None],
                      np.array([r_off @ r_off / 600]), 0.0)
    assert at_min.converged and at_min.identifiable.all()
    assert not away.converged and not away.identifiable.any()


def test_a_parameter_in_a_valley_gets_its_profile_interval() -> None:
    """Two parameters that act only through their sum: the logs fix the sum, not either.
    A regression Jacobian (noisy, as stick-slip jumps make it) sees some curvature along
    the valley, so the linearised interval is narrower than the +-1 % floor; the profile
    finds the cost flat up to the fit's bound on one side ("to the bound") and, on the
    other, up to where the partner reaches its own bound and can no longer compensate
    (z0 + z1 = 0.1 with z1 <= 1: z0 >= -0.9)."""
    rng = np.random.default_rng(6)
    m, k = 300, 2e4
    col, noise = rng.normal(size=m), rng.normal(size=m)

    def resid(z: np.ndarray) -> np.ndarray:
        return k * np.outer(np.atleast_2d(z).sum(axis=1) - 0.1, col) + noise

    def cost(z: np.ndarray) -> np.ndarray:
        return np.mean(resid(z) ** 2, axis=1)

    z_hat = np.array([0.2, -0.1 - float(col @ noise) / (k * float(col @ col))])
    r0 = resid(z_hat)[0]
    g = rng.normal(size=m)
    g -= (g @ col) / (col @ col) * col  # spurious slope along the valley, none across it
    jac = k * np.stack([col + 0.02 * g, col - 0.02 * g], axis=1)
    conf = confidence(SPACE, z_hat, r0, jac, np.arange(m), z_hat[None], cost(z_hat[None]),
                      jitter=0.0)
    assert conf.valley.all() and conf.partners(0) == [SPACE.names[1]]
    floor = RESOLUTION_REL * np.abs(conf.values)
    assert np.all(conf.linear_high - conf.linear_low < floor)  # the narrow Jacobian
    dirs, steps = valley_paths(SPACE, z_hat, jac, [0])
    limit = float(cost(z_hat[None])[0]) + conf.band_rise
    pr = profile(resid, z_hat, 0, float(steps[0]), lambda: limit, direction=dirs[0])
    assert pr.high == 1.0 and pr.high_at_bound and not pr.low_at_bound
    # the wall is a cliff: the edge is the last point inside, within a bisection (1/8 of
    # the last step, about 1 here) of it
    assert -0.9 - 1e-3 <= pr.low <= -0.9 + 0.15
    assert pr.replays > 0 and len(pr.costs) == len(pr.points)
    assert pr.partners_at_bound == (1,)  # the partner's bound ends the valley
    profiled = confidence(SPACE, z_hat, r0, jac, np.arange(m), np.vstack([z_hat, pr.points]),
                          np.append(cost(z_hat[None]), pr.costs), jitter=0.0, profiles=[pr])
    low, high = SPACE.parameters[0].to_value(np.array([pr.low, pr.high]))
    assert profiled.low[0] == pytest.approx(low) and profiled.high[0] == pytest.approx(high)
    assert profiled.profiled[0] and profiled.high_at_bound[0]
    assert profiled.bounded_by[0] == (SPACE.names[1],) and profiled.bounded_by[1] == ()
    assert profiled.profile_replays == pr.replays
    # the partner's interval spans the valley too: the profile points are band candidates
    assert profiled.high[1] - profiled.low[1] > 20 * floor[1]
    assert not profiled.identifiable.any()
    assert profiled.verdict(0).startswith("no: correlated with")


def _banana(z: np.ndarray, s: float = 2.0) -> np.ndarray:
    """Residuals (B, 2) of a curved valley z1 = z0^2 / 2 with steep walls, its floor
    rising gently: the profiled cost of z0 is ((z0 - 0.1) / s)^2 / 2."""
    z = np.atleast_2d(z)
    return np.stack([(z[:, 1] - 0.5 * z[:, 0] ** 2) / 0.01, (z[:, 0] - 0.1) / s], axis=1)


def test_the_profile_follows_a_curved_valley_to_its_closed_form_interval() -> None:
    """Profiled cost ((z0 - 0.1) / 2)^2 / 2 <= 0.02: z0 in [0.1 - 0.4, 0.1 + 0.4] exactly.
    A straight walk along the valley's direction at the optimum leaves the curved valley
    long before; the profile, re-optimising z1 at each z0, stays on its floor."""
    z_hat = np.array([0.1, 0.005])
    limit = 0.02
    pr = profile(_banana, z_hat, 0, 0.01, lambda: limit, direction=np.array([1.0, 0.1]))
    assert pr.low == pytest.approx(-0.3, abs=0.01)
    assert pr.high == pytest.approx(0.5, abs=0.01)
    assert not pr.low_at_bound and not pr.high_at_bound
    assert pr.partners_at_bound == ()  # the cost's rise ends it, not a bound
    inside = pr.points[pr.costs <= limit]
    assert np.all(np.abs(inside[:, 1] - 0.5 * inside[:, 0] ** 2) < 1e-3)  # on the floor
    straight = z_hat + 0.4 * np.array([1.0, 0.1])
    assert np.mean(_banana(straight) ** 2) > 100 * limit


def test_a_flat_valley_profiles_to_both_bounds() -> None:
    """No edge inside the bounds: the interval runs to them, and says so."""
    def ridge(z: np.ndarray) -> np.ndarray:
        z = np.atleast_2d(z)
        return np.stack([(z[:, 1] - 0.5 * z[:, 0]) / 0.01, (z[:, 0] - 0.1) / 1e3], axis=1)

    pr = profile(ridge, np.array([0.1, 0.05]), 0, 0.01, lambda: 0.02)
    assert (pr.low, pr.high) == (-1.0, 1.0)
    assert pr.low_at_bound and pr.high_at_bound


def test_the_closed_loop_noise_floor_moves_the_mismatch_margin() -> None:
    """Residuals 1.5 times the sensor's noise are a mismatch against the open loop's floor
    (1) but not against a closed loop's floor of 1.4 (the loop's own noise)."""
    z = np.zeros(2)
    resid = np.full(100, 1.5)
    jac = np.stack([np.linspace(-1, 1, 100), np.linspace(0, 1, 100) ** 2], axis=1)
    args = (SPACE, z, resid, jac, np.arange(100), z[None], np.array([2.25]), 0.0)
    assert confidence(*args).mismatch
    closed = confidence(*args, noise_floor=1.4)
    assert not closed.mismatch and closed.noise_floor == 1.4
    assert confidence(*args, noise_floor=1.2).mismatch


def test_a_single_parameter_profile_is_its_cost_along_itself() -> None:
    """With nothing to re-optimise, the profile is the cost itself: 4 z^2 <= 1 at
    |z| <= 0.5, reached within the interpolation of its quadratic rise."""
    pr = profile(lambda z: 2.0 * np.atleast_2d(z), np.zeros(1), 0, 0.01, lambda: 1.0)
    assert pr.low == pytest.approx(-0.5, abs=0.02) and pr.high == pytest.approx(0.5, abs=0.02)
    assert len(pr.points) == len(pr.costs) > 0
