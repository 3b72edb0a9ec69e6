"""Aggregate statistics over seeds and cases, as Agarwal et al. (2021) recommend.

"Deep Reinforcement Learning at the Edge of the Statistical Precipice" (NeurIPS 2021)
argues that a handful of seeds per method calls for interval estimates, not point
estimates, and for aggregates that are robust to outlier runs. This module implements its
four tools for score matrices ``scores[run, task]`` — here a run is a seed of a method
and a task is a benchmark case:

* :func:`iqm`, the interquartile mean (the mean of the middle 50 % of all run x task
  scores);
* :func:`stratified_bootstrap_ci`, a percentile confidence interval from the stratified
  bootstrap (runs resampled with replacement within each task);
* :func:`probability_of_improvement`, P(X < Y) per task, averaged over tasks (lower
  scores are better here: scores are costs);
* :func:`performance_profile`, the fraction of scores at or below each threshold, with
  bootstrap bands;
* :func:`difference_ci`, the difference of a statistic between two methods with its
  stratified-bootstrap interval (:class:`Difference`): a report states a difference only
  where that interval excludes zero (:attr:`Difference.clear`), else "no clear
  difference".

The reference implementation is ``rliable``. It is not used because its dependencies get
in the way: rliable 1.2.0 requires ``arch < 8``, and arch 7.2 fails to import beside
pandas 3 (``TypeError: deprecate_kwarg() missing 1 required positional argument``);
pinning pandas below 3 for a 90-line computation is not worth it. The formulas here follow
rliable's definitions (IQM = ``scipy.stats.trim_mean(scores, 0.25)`` over the flattened
matrix; percentile intervals; Mann-Whitney U statistic with ties counted half), and
``tests/test_stats.py`` checks them against independent computations.

Costs are "lower is better" throughout: a probability of improvement of X over Y is
P(X < Y), and a performance profile counts scores <= tau.

>>> import numpy as np
>>> from pneuma_gym.stats import iqm, stratified_bootstrap_ci
>>> scores = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 100.0]])   # 3 seeds x 2 cases
>>> float(iqm(scores))          # the middle half of the six scores: 2, 3, 4, 5
3.5
>>> lo, hi = stratified_bootstrap_ci(scores, iqm, reps=2000, seed=0)
>>> bool(lo <= 3.5 <= hi)
True
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.stats import trim_mean

Statistic = Callable[[np.ndarray], float]


def _matrix(scores: np.ndarray, name: str = "scores") -> np.ndarray:
    """``scores`` as a finite float64 matrix (runs, tasks); a 1-D array is one task."""
    a = np.asarray(scores, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name} must be a (runs, tasks) matrix with at least one run and "
                         f"one task, got shape {np.shape(scores)}")
    if not np.isfinite(a).all():
        r, t = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name}[{r}, {t}] = {a[r, t]} is not finite; a failed run needs "
                         "a finite score (e.g. its failure cost)")
    return a


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all scores.

    Parameters
    ----------
    scores
        (runs, tasks) or (runs,) scores.

    Returns
    -------
    float
        The mean of the scores between the 25th and 75th percentile of the flattened
        matrix (``scipy.stats.trim_mean(scores, 0.25)``): robust to a few outlier runs
        (unlike the mean) and less noisy than the median.
    """
    return float(trim_mean(_matrix(scores).ravel(), proportiontocut=0.25))


def _iqm_rows(stack: np.ndarray) -> np.ndarray:
    """:func:`iqm` of each matrix of a (reps, runs, tasks) stack; (reps,)."""
    return trim_mean(stack.reshape(len(stack), -1), proportiontocut=0.25, axis=1)


def _mean_rows(stack: np.ndarray) -> np.ndarray:
    """``np.mean`` of each matrix of a (reps, runs, tasks) stack; (reps,)."""
    return stack.reshape(len(stack), -1).mean(axis=1)


def _median_rows(stack: np.ndarray) -> np.ndarray:
    """``np.median`` of each matrix of a (reps, runs, tasks) stack; (reps,)."""
    return np.median(stack.reshape(len(stack), -1), axis=1)


#: statistics whose bootstrap replicates are computed all at once: the same values as one
#: call per replicate (up to the order of a sum), two orders of magnitude faster; any
#: other callable is called once per replicate
_ROWWISE: dict[Callable[..., object], Callable[[np.ndarray], np.ndarray]] = {
    iqm: _iqm_rows, np.mean: _mean_rows, np.median: _median_rows}


def _replicates(stack: np.ndarray, statistic: Statistic) -> np.ndarray:
    """``statistic`` of each resampled matrix of a (reps, runs, tasks) stack; (reps,)."""
    rowwise = _ROWWISE.get(statistic)
    if rowwise is not None:
        return np.asarray(rowwise(stack), dtype=float)
    return np.array([float(statistic(m)) for m in stack])


def _draw_rows(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """One replicate's resampled run index per (run, task) cell: (runs, tasks) ints."""
    return rng.integers(0, shape[0], size=shape)


def _resampled(a: np.ndarray, reps: int, seed: int) -> np.ndarray:
    """``reps`` stratified resamples of the (runs, tasks) matrix ``a``: (reps, runs, tasks).

    The replicates are drawn one after another from ``default_rng(seed)``, so a seed gives
    the intervals it gave when each replicate was evaluated in a loop.
    """
    rng = np.random.default_rng(seed)
    rows = np.stack([_draw_rows(rng, a.shape) for _ in range(reps)])
    return a[rows, np.arange(a.shape[1])]


def stratified_bootstrap_ci(scores: np.ndarray, statistic: Statistic = iqm, *,
                            reps: int = 5000, confidence: float = 0.95,
                            seed: int = 0) -> tuple[float, float]:
    """Percentile confidence interval of ``statistic`` by the stratified bootstrap.

    Each replicate resamples, for every task independently, as many runs as there are,
    with replacement (the runs of a task are the stratum), and evaluates ``statistic`` on
    the resampled (runs, tasks) matrix.

    Parameters
    ----------
    scores
        (runs, tasks) or (runs,) scores.
    statistic
        Function of a (runs, tasks) matrix, e.g. :func:`iqm` or ``np.mean``.
    reps
        Bootstrap replicates (>= 100).
    confidence
        Interval size, in (0, 1).
    seed
        Seed of the resampling (the same seed gives the same interval).

    Returns
    -------
    tuple of float
        (lower, upper) bounds.
    """
    a = _matrix(scores)
    if not isinstance(reps, int) or reps < 100:
        raise ValueError(f"reps = {reps!r} must be a whole number >= 100")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence} must be in (0, 1)")
    values = _replicates(_resampled(a, reps, seed), statistic)
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(values, [tail, 100.0 - tail])
    return float(lo), float(hi)


def case_bootstrap_ci(scores: np.ndarray, statistic: Statistic = iqm, *, reps: int = 2000,
                      confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile confidence interval of ``statistic`` by resampling the *tasks*.

    Each replicate draws as many tasks (columns) as there are, with replacement, keeping
    every run of a drawn task. Where :func:`stratified_bootstrap_ci` asks how much the
    figure depends on the seeds (and is a single point for a deterministic method, one run
    per task), this asks how much it depends on which cases were drawn: the interval of a
    figure meant to hold for new cases of the same distribution.

    Parameters
    ----------
    scores
        (runs, tasks) scores, at least 2 tasks.
    statistic, reps, confidence, seed
        As :func:`stratified_bootstrap_ci`.

    Returns
    -------
    tuple of float
        (lower, upper) bounds.

    Examples
    --------
    >>> import numpy as np
    >>> lo, hi = case_bootstrap_ci(np.array([[1.0, 2.0, 3.0, 4.0]]), np.mean)
    >>> 1.0 <= lo < 2.5 < hi <= 4.0
    True
    """
    a = _matrix(scores)
    cols = _task_draws(a.shape[1], reps, confidence, seed)
    values = _replicates(np.moveaxis(a[:, cols], 1, 0), statistic)
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(values, [tail, 100.0 - tail])
    return float(lo), float(hi)


def _task_draws(tasks: int, reps: int, confidence: float, seed: int) -> np.ndarray:
    """(reps, tasks) task indices drawn with replacement, after checking the arguments."""
    if tasks < 2:
        raise ValueError(f"a bootstrap over tasks needs at least 2 tasks, got {tasks}")
    if not isinstance(reps, int) or reps < 100:
        raise ValueError(f"reps = {reps!r} must be a whole number >= 100")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence} must be in (0, 1)")
    return np.random.default_rng(seed).integers(0, tasks, size=(reps, tasks))


def iqm_ci(scores: np.ndarray, *, reps: int = 2000, confidence: float = 0.95,
           seed: int = 0) -> tuple[float, float, float]:
    """The IQM of a (runs, tasks) score matrix with its stratified-bootstrap interval.

    Returns
    -------
    tuple of float
        (IQM, lower, upper): :func:`iqm` and :func:`stratified_bootstrap_ci` with
        ``reps``, ``confidence`` and ``seed``; the table entry of both benchmark reports.
    """
    lo, hi = stratified_bootstrap_ci(scores, iqm, reps=reps, confidence=confidence,
                                     seed=seed)
    return iqm(scores), lo, hi


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X < Y): how likely a run of X scores lower (better) than a run of Y.

    Parameters
    ----------
    x, y
        (runs_x, tasks) and (runs_y, tasks) scores of two methods on the same tasks.

    Returns
    -------
    float
        Per task, the Mann-Whitney U statistic of "x below y" divided by
        runs_x * runs_y (ties count one half), averaged over the tasks. 0.5 means no
        difference; 1.0 means every run of X beats every run of Y on every task.
    """
    a, b = _matrix(x, "x"), _matrix(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must cover the same tasks: x has {a.shape[1]}, "
                         f"y has {b.shape[1]}")
    less = (a[:, None, :] < b[None, :, :]).mean(axis=(0, 1))
    ties = (a[:, None, :] == b[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(less + 0.5 * ties))


@dataclass(frozen=True)
class Profile:
    """A performance profile: ``fraction[i]`` of the scores are <= ``thresholds[i]``,
    with a bootstrap band ``lower[i]``..``upper[i]``; arrays (T,)."""

    thresholds: np.ndarray
    fraction: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def performance_profile(scores: np.ndarray, thresholds: np.ndarray, *, reps: int = 2000,
                        confidence: float = 0.95, seed: int = 0) -> Profile:
    """Fraction of run x task scores at or below each threshold, with a stratified
    bootstrap band.

    Parameters
    ----------
    scores
        (runs, tasks) or (runs,) scores (e.g. J normalised by the hand-tuned J per task).
    thresholds
        (T,) thresholds tau.
    reps, confidence, seed
        As :func:`stratified_bootstrap_ci`.

    Returns
    -------
    Profile
    """
    a = _matrix(scores)
    taus = np.asarray(thresholds, dtype=float).ravel()
    if taus.size == 0 or not np.isfinite(taus).all():
        raise ValueError("thresholds must be a non-empty array of finite numbers")
    if not isinstance(reps, int) or reps < 100:
        raise ValueError(f"reps = {reps!r} must be a whole number >= 100")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence} must be in (0, 1)")
    frac = (a.ravel()[:, None] <= taus[None, :]).mean(axis=0)
    # every threshold's band from the same resamples (one seed), as separate bootstraps
    # with that seed would draw them; sorted once, each replicate's fraction at or below
    # tau is a search, not a pass over the matrix per threshold
    flat = np.sort(_resampled(a, reps, seed).reshape(reps, -1), axis=1)
    below = np.stack([np.searchsorted(row, taus, side="right") for row in flat])
    fractions = below / flat.shape[1]  # (reps, T)
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(fractions, [tail, 100.0 - tail], axis=0)
    return Profile(thresholds=taus, fraction=frac, lower=lo, upper=hi)


@dataclass(frozen=True)
class Difference:
    """``statistic(x) - statistic(y)`` with its confidence interval, in the scores' units.

    Attributes
    ----------
    value, lower, upper : float
        The difference and the bounds of its interval.
    confidence : float
        The interval's size, e.g. 0.95.
    """

    value: float
    lower: float
    upper: float
    confidence: float = 0.95

    @property
    def clear(self) -> bool:
        """True when the interval excludes zero (x and y clearly differ)."""
        return self.lower > 0.0 or self.upper < 0.0

    def interval(self, digits: int = 2, unit: str = "") -> str:
        """``"-0.69 [-0.98, -0.40] mm, 95 % CI"``: the difference and its interval."""
        u = f" {unit}" if unit else ""
        return (f"{self.value:+.{digits}f} [{self.lower:+.{digits}f}, "
                f"{self.upper:+.{digits}f}]{u}, {100 * self.confidence:.0f} % CI")


def difference_ci(x: np.ndarray, y: np.ndarray, statistic: Statistic = iqm, *,
                  reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> Difference:
    """``statistic(x) - statistic(y)`` of two methods on the same tasks, with a
    percentile interval by the stratified bootstrap.

    Each replicate resamples the runs of x and, independently, the runs of y within every
    task (as :func:`stratified_bootstrap_ci` does for one method) and takes the
    difference of the statistic. Lower is better, so a difference whose interval lies
    below zero means x is clearly lower than y.

    Parameters
    ----------
    x, y
        (runs_x, tasks) and (runs_y, tasks) scores, or (runs,) for one task.
    statistic
        Function of a (runs, tasks) matrix, e.g. :func:`iqm` or ``np.mean``.
    reps, confidence, seed
        As :func:`stratified_bootstrap_ci`.

    Returns
    -------
    Difference

    Examples
    --------
    >>> import numpy as np
    >>> from pneuma_gym.stats import difference_ci
    >>> d = difference_ci(np.array([1.0, 1.1, 0.9]), np.array([2.0, 2.1, 1.9]), np.mean)
    >>> round(d.value, 3), d.clear
    (-1.0, True)
    """
    a, b = _matrix(x, "x"), _matrix(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must cover the same tasks: x has {a.shape[1]}, "
                         f"y has {b.shape[1]}")
    if not isinstance(reps, int) or reps < 100:
        raise ValueError(f"reps = {reps!r} must be a whole number >= 100")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence} must be in (0, 1)")
    rng = np.random.default_rng(seed)
    cols = np.arange(a.shape[1])
    draws = [(_draw_rows(rng, a.shape), _draw_rows(rng, b.shape)) for _ in range(reps)]
    ra, rb = (np.stack(d) for d in zip(*draws, strict=True))
    values = _replicates(a[ra, cols], statistic) - _replicates(b[rb, cols], statistic)
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(values, [tail, 100.0 - tail])
    return Difference(float(statistic(a)) - float(statistic(b)), float(lo), float(hi),
                      confidence)


def case_difference_ci(x: np.ndarray, y: np.ndarray, statistic: Statistic = iqm, *,
                       reps: int = 2000, confidence: float = 0.95, seed: int = 0
                       ) -> Difference:
    """``statistic(x) - statistic(y)`` with a percentile interval by resampling the tasks,
    paired: each replicate draws one set of tasks for both methods (every run of a drawn
    task kept). The interval of a difference meant to hold for new tasks; unlike
    :func:`difference_ci` it is not a single point when both methods are deterministic.

    Parameters
    ----------
    x, y
        (runs_x, tasks) and (runs_y, tasks) scores of the same tasks, at least 2.
    statistic, reps, confidence, seed
        As :func:`stratified_bootstrap_ci`.

    Returns
    -------
    Difference

    Examples
    --------
    >>> import numpy as np
    >>> d = case_difference_ci(np.array([[1.0, 2.0, 3.0]]), np.array([[1.5, 2.5, 3.5]]),
    ...                        np.mean)
    >>> round(d.value, 3), round(d.lower, 3), round(d.upper, 3), d.clear
    (-0.5, -0.5, -0.5, True)
    """
    a, b = _matrix(x, "x"), _matrix(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must cover the same tasks: x has {a.shape[1]}, "
                         f"y has {b.shape[1]}")
    cols = _task_draws(a.shape[1], reps, confidence, seed)
    values = (_replicates(np.moveaxis(a[:, cols], 1, 0), statistic)
              - _replicates(np.moveaxis(b[:, cols], 1, 0), statistic))
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(values, [tail, 100.0 - tail])
    return Difference(float(statistic(a)) - float(statistic(b)), float(lo), float(hi),
                      confidence)


__all__ = ["Difference", "Profile", "case_bootstrap_ci", "case_difference_ci",
           "difference_ci", "iqm", "performance_profile", "probability_of_improvement",
           "stratified_bootstrap_ci"]
