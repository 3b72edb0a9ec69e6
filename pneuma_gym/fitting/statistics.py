"""Confidence intervals and correlations of fitted parameters.

Two sources of uncertainty, and the interval a report gives covers both
(``docs/fitting.md``, "Confidence intervals"):

* **the noise**, through the Jacobian. At the optimum z* the scaled residuals r (M,) are
  linearised, r(z) ~ r(z*) + J (z - z*). Residuals of neighbouring samples are not
  independent (model error and the restarted segments give them a common part), so the
  covariance of z* is the cluster-robust *sandwich*

      C = (J^T J)^-1 (sum_g J_g^T r_g r_g^T J_g) (J^T J)^-1 * G/(G-1) * (M-1)/(M-P)

  over G clusters of residuals (the replay's segments) that may be correlated in any
  way within a cluster but not between clusters. J is the least-squares linear fit of
  the residuals at 4P points around z* (:func:`regression_jacobian`), not a difference
  quotient: a replay with stick-slip friction changes in jumps when a leg sticks one
  tick earlier, and a quotient over a tiny step measures a jump, not the trend.
* **the roughness of the cost** itself. Those jumps make the cost jitter at scales below
  any statistical resolution, and an optimiser can settle on a lucky jitter. The
  *jitter band* is every evaluated candidate whose cost lies within
  :data:`JITTER_SIGMAS` standard deviations of the cost under perturbations of
  :data:`JITTER_STEP` in z (:func:`jitter_points`) above the best: such candidates fit the
  logs as well as the best one, as far as the replay can tell.

Convergence: a Gauss-Newton step from z* on that linear model predicts how much the cost
could still drop. A fit whose predicted drop exceeds the jitter band (or 1 % of the cost)
has not reached its minimum -- the search needs a larger budget -- and then no parameter
is called identifiable: its interval describes a point that is not the estimate.

The reported 95 % interval is the union of the linearised interval z* +- 1.96 sd (mapped
to physical units through each parameter's scale), the band's range and the replay's
resolution, +-:data:`RESOLUTION_REL` of the value, within the fit's bounds. A parameter is
*identifiable* when that interval lies within :data:`IDENTIFIABLE_REL` of its value and no
other parameter correlates with it beyond :data:`CORRELATION_LIMIT` in absolute value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pneuma_gym.fitting.parameters import ParameterSpace

#: z for a two-sided 95 % interval of a normal distribution.
Z95 = 1.959963984540054
#: Largest |correlation| with which two parameters can still be told apart.
CORRELATION_LIMIT = 0.95
#: Largest 95 % half-width, relative to the value, of an identifiable parameter.
IDENTIFIABLE_REL = 0.05
#: Distance in z (each coordinate +-) of the points of the Jacobian's regression.
JACOBIAN_STEP = 1e-3
#: Distance in z of the points that measure the cost's jitter.
JITTER_STEP = 1e-4
#: How many jitter standard deviations above the best cost the band reaches.
JITTER_SIGMAS = 2.0
#: Narrowest 95 % half-width, relative to the value: the resolution of a log replay.
#: Fits of known plants to noisy synthetic logs (docs/fitting.md) landed up to 0.86 % off
#: the truth where the intervals above were 0.01-0.1 % wide: the search stops in a narrow
#: valley short of its floor, which no local statistic sees.
RESOLUTION_REL = 0.01


def regression_points(z: np.ndarray, step: float, n: int, seed: int = 0) -> np.ndarray:
    """(n, P) points z + step * (random signs per coordinate), kept inside [-1, 1]."""
    rng = np.random.default_rng(seed)
    signs = rng.choice([-1.0, 1.0], size=(n, len(z)))
    return np.clip(z + step * signs, -1.0, 1.0)


def regression_jacobian(z: np.ndarray, points: np.ndarray, r0: np.ndarray,
                        residuals: np.ndarray) -> np.ndarray:
    """J (M, P): the least-squares linear fit r - r0 ~ J (point - z) of the residuals
    (n, M) at ``points`` (n, P), n >= P, around z (P,) with residuals r0 (M,)."""
    jt, *_ = np.linalg.lstsq(points - z, residuals - r0, rcond=None)
    return jt.T


def jitter_points(z: np.ndarray, n: int = 16, seed: int = 1) -> np.ndarray:
    """(n, P) points within JITTER_STEP of z whose costs measure the cost's jitter."""
    return regression_points(z, JITTER_STEP, n, seed)


def cluster_covariance(residuals: np.ndarray, jac: np.ndarray,
                       clusters: np.ndarray) -> np.ndarray:
    """The cluster-robust covariance (P, P) of z (module docstring) of residuals (M,)
    with Jacobian (M, P) and cluster labels (M,)."""
    m, p = jac.shape
    bread = np.linalg.pinv(jac.T @ jac)
    labels, inverse = np.unique(clusters, return_inverse=True)
    g = len(labels)
    scores = np.zeros((g, p))
    np.add.at(scores, inverse, jac * residuals[:, None])
    factor = g / max(1, g - 1) * (m - 1) / max(1, m - p)
    return bread @ (scores.T @ scores) @ bread * factor


def principal_probes(z: np.ndarray, cov: np.ndarray,
                     multiples: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)) -> np.ndarray:
    """(2 P len(multiples), P) points z +- k sd along each principal axis of the covariance
    ``cov`` (P, P) of z, inside [-1, 1]: where the cost valley runs, so that the band's
    range tests the linearised interval against the cost itself."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    sd = np.sqrt(np.maximum(vals, 0.0))
    steps = [k * sgn * sd[j] * vecs[:, j] for j in range(len(z)) for k in multiples
             for sgn in (-1.0, 1.0)]
    return np.clip(z + np.array(steps), -1.0, 1.0)


def band_height(jitter: float, s2: float, jac: np.ndarray, cov: np.ndarray, m: int
                ) -> float:
    """How far above the best cost the band reaches: JITTER_SIGMAS jitters, or the rise of
    the cost at which a likelihood-ratio test rejects one parameter at 95 % (1.96^2 s^2 / M
    times the sandwich's inflation of the variance over the independent-residual one,
    its median over the parameters), whichever is larger."""
    naive = np.diag(np.linalg.pinv(jac.T @ jac)) * s2
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.diag(cov) / naive
    ratio = ratio[np.isfinite(ratio)]
    inflation = float(np.median(ratio)) if ratio.size else 1.0
    return max(JITTER_SIGMAS * jitter, Z95**2 * s2 * max(1.0, inflation) / m)


@dataclass(frozen=True)
class Confidence:
    """Uncertainty of a fit at its optimum (module docstring).

    Attributes
    ----------
    names : tuple of str
        The P parameters.
    values : numpy.ndarray
        (P,) fitted values, physical units.
    low, high : numpy.ndarray
        (P,) 95 % interval: the linearised one joined with the jitter band's range.
    linear_low, linear_high : numpy.ndarray
        (P,) the linearised 95 % interval alone (within the fit's bounds).
    correlation : numpy.ndarray
        (P, P) correlation matrix of the estimates.
    s2 : float
        Residual variance r.r / (M - P) (about 1 for a model that leaves only the noise).
    jitter : float
        Standard deviation of the cost under perturbations of JITTER_STEP.
    band_size : int
        Evaluated candidates in the jitter band (the best one included).
    covariance_z : numpy.ndarray
        (P, P) the sandwich covariance of the estimate in z.
    predicted_drop : float
        How much a Gauss-Newton step on the linearised residuals would lower the cost.
    singular : bool
        J^T J was singular: some combination of parameters does not change the replay.
    """

    names: tuple[str, ...]
    values: np.ndarray
    low: np.ndarray
    high: np.ndarray
    linear_low: np.ndarray
    linear_high: np.ndarray
    correlation: np.ndarray
    s2: float
    jitter: float
    band_size: int
    covariance_z: np.ndarray
    predicted_drop: float
    singular: bool

    @property
    def converged(self) -> bool:
        """Whether the fit sits at its minimum: the predicted drop lies within the jitter
        band (JITTER_SIGMAS jitter) or below 1 % of the residual variance."""
        return self.predicted_drop <= max(JITTER_SIGMAS * self.jitter, 0.01 * self.s2)

    @property
    def half_width_rel(self) -> np.ndarray:
        """(P,) the larger side of the 95 % interval over |value| (inf for a value of 0)."""
        side = np.maximum(self.high - self.values, self.values - self.low)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = side / np.abs(self.values)
        return np.where(np.isfinite(rel), rel, np.inf)

    def partners(self, i: int) -> list[str]:
        """Parameters correlated with parameter i beyond CORRELATION_LIMIT."""
        c = self.correlation[i]
        return [n for j, n in enumerate(self.names)
                if j != i and abs(c[j]) > CORRELATION_LIMIT]

    @property
    def identifiable(self) -> np.ndarray:
        """(P,) bool: interval within IDENTIFIABLE_REL and no correlation beyond the limit."""
        rel = self.half_width_rel
        ok = self.converged and not self.singular
        return np.array([ok and bool(rel[i] <= IDENTIFIABLE_REL) and not self.partners(i)
                         for i in range(len(self.names))])


def confidence(space: ParameterSpace, z: np.ndarray, residuals: np.ndarray,
               jac: np.ndarray, clusters: np.ndarray, evaluated: np.ndarray,
               costs: np.ndarray, jitter: float) -> Confidence:
    """The :class:`Confidence` of the optimum ``z`` (P,).

    Parameters
    ----------
    space
        The parameter space of the fit.
    z
        (P,) optimum in [-1, 1].
    residuals
        (M,) scaled residuals at the optimum.
    jac
        (M, P) their Jacobian in z (:func:`regression_jacobian`).
    clusters
        (M,) cluster label of each residual.
    evaluated, costs
        (K, P) every candidate evaluated in the fit and (K,) its cost (mean squared
        scaled residual), for the jitter band.
    jitter
        Standard deviation of the cost under perturbations of JITTER_STEP.
    """
    m, p = jac.shape
    s2 = float(residuals @ residuals) / max(1, m - p)
    jtj = jac.T @ jac
    singular = bool(np.linalg.matrix_rank(jtj) < p)
    cov = cluster_covariance(residuals, jac, clusters)
    step, *_ = np.linalg.lstsq(jac, -residuals, rcond=None)
    after = residuals + jac @ step
    drop = float(residuals @ residuals - after @ after) / m
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    values = space.values(z)
    lin_lo = space.values(np.clip(z - Z95 * sd, -1.0, 1.0))
    lin_hi = space.values(np.clip(z + Z95 * sd, -1.0, 1.0))
    best = float(np.min(costs)) if len(costs) else float(residuals @ residuals) / m
    band = np.asarray(evaluated)[np.asarray(costs) <= best + band_height(
        jitter, s2, jac, cov, m)]
    band_values = space.values(band) if len(band) else values[None]
    floor = RESOLUTION_REL * np.abs(values)
    lows = np.array([p.low for p in space.parameters])
    highs = np.array([p.high for p in space.parameters])
    low = np.maximum(lows, np.minimum.reduce([lin_lo, band_values.min(axis=0), values - floor]))
    high = np.minimum(highs, np.maximum.reduce([lin_hi, band_values.max(axis=0),
                                                values + floor]))
    return Confidence(names=space.names, values=values, low=low, high=high,
                      linear_low=lin_lo, linear_high=lin_hi, correlation=corr, s2=s2,
                      jitter=float(jitter), band_size=len(band), covariance_z=cov,
                      predicted_drop=drop,
                      singular=singular)
