"""The aggregate statistics of the benchmark tables (pneuma_gym.stats)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from pneuma_gym.stats import (
    iqm,
    performance_profile,
    probability_of_improvement,
    stratified_bootstrap_ci,
)


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    scores = np.array([[8.0, 1.0], [3.0, 6.0], [5.0, 2.0], [7.0, 4.0]])  # 1..8
    assert iqm(scores) == pytest.approx((3 + 4 + 5 + 6) / 4)
    outlier = scores.copy()
    outlier[0, 0] = 1e6  # the largest score, trimmed away
    assert iqm(outlier) == iqm(scores)
    assert iqm(np.array([2.0, 2.0, 2.0, 2.0])) == 2.0


def test_bootstrap_interval_is_reproducible_and_contains_the_estimate() -> None:
    rng = np.random.default_rng(3)
    scores = rng.normal(1.0, 0.2, (5, 8))
    a = stratified_bootstrap_ci(scores, iqm, reps=1000, seed=7)
    assert a == stratified_bootstrap_ci(scores, iqm, reps=1000, seed=7)
    assert a != stratified_bootstrap_ci(scores, iqm, reps=1000, seed=8)
    assert a[0] < iqm(scores) < a[1]


def test_bootstrap_resamples_runs_within_each_task() -> None:
    """Stratified: a task's runs are resampled among themselves. With every task constant
    over its runs, every replicate is the original matrix, so the interval is a point; a
    bootstrap that pooled the tasks would spread."""
    scores = np.tile(np.array([1.0, 5.0, 9.0]), (4, 1))  # 4 runs x 3 tasks
    lo, hi = stratified_bootstrap_ci(scores, np.mean, reps=500, seed=0)
    assert lo == hi == pytest.approx(5.0)


def test_bootstrap_interval_covers_the_true_mean_at_about_its_level() -> None:
    """Coverage of the 95 % interval of the mean over 300 synthetic benchmarks of
    10 runs x 3 tasks (percentile intervals undercover slightly at small samples)."""
    rng = np.random.default_rng(0)
    hits = 0
    n = 300
    for i in range(n):
        scores = rng.normal([1.0, 2.0, 3.0], 0.5, (10, 3))
        lo, hi = stratified_bootstrap_ci(scores, np.mean, reps=400, seed=i)
        hits += lo <= 2.0 <= hi
    assert 0.88 <= hits / n <= 0.99


def test_probability_of_improvement_is_the_mann_whitney_statistic() -> None:
    rng = np.random.default_rng(1)
    x = np.round(rng.normal(1.0, 0.3, (5, 4)), 1)  # rounded: ties occur
    y = np.round(rng.normal(1.3, 0.3, (6, 4)), 1)
    per_task = [mannwhitneyu(y[:, t], x[:, t]).statistic / (5 * 6) for t in range(4)]
    assert probability_of_improvement(x, y) == pytest.approx(np.mean(per_task), abs=1e-12)
    assert probability_of_improvement(x, x) == 0.5
    assert probability_of_improvement(x - 10, x) == 1.0
    assert probability_of_improvement(x, y) + probability_of_improvement(y, x) == \
        pytest.approx(1.0)


def test_performance_profile_counts_scores_at_or_below_each_threshold() -> None:
    scores = np.array([[0.5, 1.0], [1.5, 2.0]])
    prof = performance_profile(scores, [0.5, 1.2, 3.0], reps=300, seed=0)
    assert prof.fraction.tolist() == [0.25, 0.5, 1.0]
    assert np.all(prof.lower <= prof.fraction) and np.all(prof.fraction <= prof.upper)
    assert prof.lower[-1] == prof.upper[-1] == 1.0


@pytest.mark.parametrize(("bad", "match"), [
    (np.array([[1.0, np.nan]]), r"scores\[0, 1\] = nan is not finite"),
    (np.zeros((0, 3)), "at least one run"),
    (np.zeros((2, 2, 2)), "matrix"),
])
def test_bad_scores_raise_naming_the_problem(bad: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        iqm(bad)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="reps = 10 must be"):
        stratified_bootstrap_ci(np.ones((3, 2)), reps=10)
    with pytest.raises(ValueError, match=r"confidence = 1\.5"):
        stratified_bootstrap_ci(np.ones((3, 2)), confidence=1.5)
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.ones((3, 2)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="thresholds"):
        performance_profile(np.ones((3, 2)), [])


def test_iqm_ci_is_the_iqm_with_its_stratified_bootstrap_interval() -> None:
    from pneuma_gym.stats import iqm_ci

    scores = np.random.default_rng(3).gamma(2.0, 1.0, (5, 16))
    mid, lo, hi = iqm_ci(scores, reps=500, seed=4)
    assert mid == iqm(scores)
    assert (lo, hi) == stratified_bootstrap_ci(scores, iqm, reps=500, seed=4)
    assert lo < mid < hi


def test_batched_statistics_give_the_values_of_one_call_per_replicate() -> None:
    """iqm, np.mean and np.median are evaluated on all replicates at once; wrapped in a
    lambda they go through the loop of one call per resampled matrix. Both give the same
    intervals, and a performance profile's band is that of a bootstrap of the fraction
    at or below each threshold on its own."""
    from pneuma_gym.stats import difference_ci

    rng = np.random.default_rng(5)
    a, b = rng.lognormal(size=(5, 7)), rng.lognormal(size=(4, 7))
    for stat in (iqm, np.mean, np.median):
        looped = stratified_bootstrap_ci(a, lambda m, s=stat: float(s(m)), reps=300, seed=2)
        assert stratified_bootstrap_ci(a, stat, reps=300, seed=2) == \
            pytest.approx(looped, rel=1e-12)
        d = difference_ci(a, b, stat, reps=300, seed=4)
        d_looped = difference_ci(a, b, lambda m, s=stat: float(s(m)), reps=300, seed=4)
        assert (d.lower, d.upper) == pytest.approx((d_looped.lower, d_looped.upper),
                                                   rel=1e-12)
    taus = np.array([0.5, 1.0, 2.5])
    prof = performance_profile(a, taus, reps=200, seed=1)
    for i, t in enumerate(taus):
        band = stratified_bootstrap_ci(a, lambda m, t=t: float((m <= t).mean()), reps=200,
                                       seed=1)
        assert (prof.lower[i], prof.upper[i]) == pytest.approx(band, abs=1e-12)


def test_the_case_bootstrap_gives_a_deterministic_method_an_interval() -> None:
    from pneuma_gym.stats import case_bootstrap_ci

    one = np.array([[0.8, 0.9, 1.0, 1.1, 0.95, 0.85, 1.05, 0.9]])
    assert stratified_bootstrap_ci(one, iqm, reps=500)[0] == pytest.approx(iqm(one))
    lo, hi = case_bootstrap_ci(one, iqm, reps=500, seed=1)
    assert lo < iqm(one) < hi and hi - lo > 0.02
    assert (lo, hi) == case_bootstrap_ci(one, iqm, reps=500, seed=1)
    assert case_bootstrap_ci(one, np.mean, reps=500) == pytest.approx(
        case_bootstrap_ci(one, lambda m: float(np.mean(m)), reps=500))  # rowwise == loop
    with pytest.raises(ValueError, match="at least 2 tasks"):
        case_bootstrap_ci(one[:, :1])


def test_the_paired_case_difference_sees_a_constant_shift_exactly() -> None:
    from pneuma_gym.stats import case_difference_ci

    rng = np.random.default_rng(5)
    x = rng.uniform(0.5, 1.5, (1, 12))
    d = case_difference_ci(x, x + 0.1, np.mean, reps=500)
    assert d.clear and d.value == pytest.approx(-0.1)
    assert d.lower == pytest.approx(-0.1) and d.upper == pytest.approx(-0.1)
    noisy = case_difference_ci(x, x + rng.normal(0, 0.3, (1, 12)), iqm, reps=500)
    assert noisy.lower < noisy.value < noisy.upper
    with pytest.raises(ValueError, match="same tasks"):
        case_difference_ci(x, x[:, :5])
