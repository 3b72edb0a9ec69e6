"""Confidence intervals of a fit, checked on linear least squares where the truth is known."""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym.fitting.parameters import parameter_space
from pneuma_gym.fitting.statistics import (
    Z95,
    cluster_covariance,
    confidence,
    regression_jacobian,
    regression_points,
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
