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

A parameter correlated beyond that limit lies in a *valley*: the logs fix a combination
of it and its partners, not the parameter. Its interval gets no resolution floor (which
would make it look determined to +-1 %); instead :func:`profile` gives its *profile
interval* (Venzon & Moolgavkar 1988; Raue et al. 2009): the parameter is fixed at values
stepping outwards from the optimum, the others are re-optimised at each, and the interval
ends where that profiled cost leaves the band (or at the fit's bound, "to the bound").
The near-null eigenvector of the Hessian J^T J (:func:`valley_paths`) is only the first
guess of how the others follow; a straight walk along it left a real valley within a few
steps.

Model mismatch: when the residuals exceed what a right model leaves (the noise level in
open loop; in closed loop the fitted plant's own noise floor,
:meth:`~pneuma_gym.fitting.replay.FitProblem.noise_floor`) by more than
:data:`MISMATCH_RATIO` (RMS), the residuals hold a
systematic part the intervals do not describe -- they hold only *if the model is right*
(:attr:`Confidence.mismatch`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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
#: RMS residual, in units of the noise level, above which the model misses something the
#: logs show. The true plant leaves up to 1.10 times the noise on the synthetic logs of
#: docs/fitting.md (cost 1.2095 on the random-smooth log); a plant with another
#: static/Coulomb friction ratio, fitted without ``friction.static``, left 1.46 times the
#: noise and intervals that excluded the truth.
MISMATCH_RATIO = 1.2
#: Distance in z of the points of the Jacobian whose Hessian gives the valley paths: ten
#: times JACOBIAN_STEP, where the cost's jitter weighs less. Its near-null eigenvector is
#: still rough (on Coulomb friction fitted with the three branch friction scales it came
#: out 1.7-49 % off the valley): only the first guess of a profile (:func:`profile`).
VALLEY_JACOBIAN_STEP = 1e-2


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


def valley_paths(space: ParameterSpace, z: np.ndarray, jac: np.ndarray,
                 indices: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """The valley paths of parameters ``indices``: for each, a direction d (P,) in z with
    d[i] = 1, and the first step of the walk along it.

    The direction is the eigenvector v of the Hessian H = J^T J along which moving the
    parameter raises the linearised cost least (the smallest eigenvalue / v_i^2, among
    the eigenvectors in which the parameter has a share |v_i| >= 0.1), scaled to
    d = v / v_i: the valley's floor, where the other parameters compensate it. An
    eigenvector, not the linearised profile H^-1 e_i: a regression Jacobian's spurious
    curvature along the valley would tilt the profile across it, into the cliffs. The
    first step is the resolution floor's size in z (+-RESOLUTION_REL of the value; at
    least 1e-3).

    Parameters
    ----------
    space
        The parameter space (for the floor in z).
    z
        (P,) the optimum.
    jac
        (M, P) the Jacobian of the scaled residuals in z.
    indices
        The K parameters to walk.

    Returns
    -------
    tuple of numpy.ndarray
        (K, P) directions and (K,) first steps in z.
    """
    p = len(z)
    vals, vecs = np.linalg.eigh(jac.T @ jac)
    vals = np.maximum(vals, 0.0)
    values = space.values(z)
    dirs, steps = [], []
    for i in indices:
        share = np.abs(vecs[i])
        score = np.where(share >= 0.1, vals / np.maximum(share, 1e-12) ** 2, np.inf)
        k = int(np.argmin(score))
        dirs.append(vecs[:, k] / vecs[i, k])
        dv = space.parameters[i].dvalue_dz(float(values[i]))
        steps.append(max(1e-3, RESOLUTION_REL * abs(float(values[i])) / max(abs(dv), 1e-300)))
    return np.array(dirs).reshape(-1, p), np.array(steps)


#: Most residual evaluations of the least_squares re-optimisation of the other parameters
#: at each point of a profile (each of its Jacobians costs 2(P-1) replays more).
PROFILE_EVALUATIONS = 4
#: Distance in z of the Jacobian's regression points in a profile's re-optimisation, and
#: the scale of its first trust region (as the polish: the cliffs are a few 1e-3 apart).
PROFILE_JACOBIAN_STEP = 1e-3
#: Growth of the step of a profile from point to point (from the resolution floor's size).
PROFILE_GROWTH = 2.0
#: Bisections of the crossing of the threshold after the geometric steps.
PROFILE_BISECTIONS = 3
#: Further re-optimisations (each of PROFILE_EVALUATIONS, from the last one's result) of a
#: profile point whose cost exceeds the threshold, before it counts as outside: the
#: valley is narrow, and a guess extrapolated over a long step may land on its wall.
PROFILE_RETRIES = 1


@dataclass(frozen=True)
class Profile:
    """The profile of one parameter: its interval in z where the cost, the other fitted
    parameters re-optimised at each fixed value, stays within a threshold.

    Attributes
    ----------
    index : int
        The profiled parameter.
    low, high : float
        The interval's ends in z of that parameter: where the profiled cost crosses the
        threshold (interpolated between the last point inside and the first outside), or
        the bound -1 / 1 of z.
    low_at_bound, high_at_bound : bool
        The profiled cost stayed within the threshold up to the bound of z (the
        parameter's fit bound): the interval runs *to the range bound*, the logs give no
        edge there.
    points, costs : numpy.ndarray
        (N, P) every profile point (the other parameters re-optimised) and (N,) its cost.
    replays : int
        Residual evaluations (replays) the profile spent.
    partners_at_bound : tuple of int
        The other parameters that sat on their bound of z at the first point outside
        either end: there the valley ends because they can no longer compensate, and
        wider bounds for them would let it run further.
    """

    index: int
    low: float
    high: float
    low_at_bound: bool
    high_at_bound: bool
    points: np.ndarray
    costs: np.ndarray
    replays: int
    partners_at_bound: tuple[int, ...] = ()


def _predict(ts: list[float], opts: list[np.ndarray], t: float) -> np.ndarray:
    """The other parameters at step t, extrapolated linearly from the profile's last two
    optima ``opts`` at steps ``ts`` (the last one alone if there is one). Linear, not
    quadratic: the optima carry the cost's jitter, which a quadratic extrapolation over
    doubling steps amplifies about 8 times more."""
    if len(ts) == 1:
        return opts[0]
    (t1, t2), (y1, y2) = ts[-2:], opts[-2:]
    return y2 + (y2 - y1) * (t - t2) / (t2 - t1)


def profile(residuals: Callable[[np.ndarray], np.ndarray], z: np.ndarray, index: int,
            first_step: float, limit: Callable[[], float],
            direction: np.ndarray | None = None,
            max_evaluations: int = PROFILE_EVALUATIONS,
            jacobian_step: float = PROFILE_JACOBIAN_STEP) -> Profile:
    """The profile interval of parameter ``index`` (Venzon & Moolgavkar 1988; Raue et al.
    2009): fix it at values stepping outwards from the optimum z both ways, re-optimise
    the other parameters at each (scipy ``least_squares``, at most ``max_evaluations``
    residual evaluations and a regression Jacobian over 2(P-1) points
    ``jacobian_step`` apart, warm-started from the profile's earlier optima
    extrapolated linearly), and stop where the profiled cost (mean squared residual) exceeds
    ``limit()`` or the parameter reaches the bound of z.

    The step grows by PROFILE_GROWTH from ``first_step``; the crossing is then bisected
    PROFILE_BISECTIONS times and interpolated linearly between the last point inside and
    the first outside. A point above the threshold is re-optimised PROFILE_RETRIES more
    times from where the last round ended before it counts as outside.

    Parameters
    ----------
    residuals
        Candidates (B, P) in [-1, 1] -> residuals (B, M).
    z
        (P,) the optimum.
    index
        The parameter to profile.
    first_step
        The first step in z of that parameter.
    limit
        The threshold of the profiled cost, asked anew at each decision (the best cost
        seen so far plus the band's height: a profile point that lowers the best cost
        raises the bar with it).
    direction
        (P,) an estimate of the valley's direction with ``direction[index] = 1``
        (:func:`valley_paths`), the first step's guess of how the others follow; None:
        they start where they are.

    Returns
    -------
    Profile
    """
    from scipy.optimize import least_squares

    z = np.asarray(z, dtype=float)
    p = len(z)
    free = np.array([j for j in range(p) if j != index], dtype=int)
    spent = [0]
    points: list[np.ndarray] = []
    costs: list[float] = []

    def batch(zz: np.ndarray) -> np.ndarray:
        spent[0] += len(zz)
        return np.asarray(residuals(zz), dtype=float)

    def optimise(zi: float, guess: np.ndarray) -> tuple[np.ndarray, float]:
        """The other parameters at z[index] = zi, from ``guess``; (z (P,), cost)."""
        x0 = np.clip(guess, -1.0, 1.0)
        cache: dict[bytes, np.ndarray] = {}

        def full(dx: np.ndarray) -> np.ndarray:
            out = np.empty(p)
            out[index] = zi
            out[free] = np.clip(x0 + dx, -1.0, 1.0)
            return out

        def fun(dx: np.ndarray) -> np.ndarray:
            key = np.asarray(dx, dtype=float).tobytes()
            if key not in cache:
                cache[key] = batch(full(dx)[None])[0]
            return cache[key]

        def jac(dx: np.ndarray) -> np.ndarray:
            centre = x0 + dx
            pts = regression_points(centre, jacobian_step, max(2 * len(free), 1),
                                    seed=spent[0])
            full_pts = np.repeat(full(dx)[None], len(pts), axis=0)
            full_pts[:, free] = pts
            return regression_jacobian(centre, pts, fun(dx), batch(full_pts))

        if len(free) == 0:  # nothing to re-optimise: the cost along the parameter
            zz, c = full(np.empty(0)), float(np.mean(fun(np.empty(0)) ** 2))
            points.append(zz)
            costs.append(c)
            return zz, c
        least_squares(fun, np.zeros(len(free)), jac=jac,
                      bounds=(-1.0 - x0 - 1e-12, 1.0 - x0 + 1e-12),
                      x_scale=np.full(len(free), jacobian_step), method="trf",
                      max_nfev=max_evaluations)
        # the best point least_squares evaluated (it may end on a rejected step)
        best_key = min(cache, key=lambda k: float(np.mean(cache[k] ** 2)))
        dx = np.frombuffer(best_key, dtype=float)
        zz = full(dx)
        c = float(np.mean(cache[best_key] ** 2))
        points.append(zz)
        costs.append(c)
        return zz, c

    at_optimum: list[float] = []

    def cost0() -> float:
        if not at_optimum:
            at_optimum.append(float(np.mean(batch(z[None])[0] ** 2)))
        return at_optimum[0]

    def settle(zi: float, guess: np.ndarray) -> tuple[np.ndarray, float]:
        """:func:`optimise`, retried PROFILE_RETRIES times while above the threshold."""
        zz, c = optimise(zi, guess)
        for _ in range(PROFILE_RETRIES):
            if c <= limit():
                break
            zz, c = optimise(zi, zz[free])
        return zz, c

    ends: list[float] = []
    at_bound: list[bool] = []
    stuck: set[int] = set()
    for sgn in (-1.0, 1.0):
        room = (1.0 + z[index]) if sgn < 0 else (1.0 - z[index])
        ts: list[float] = [0.0]
        opts: list[np.ndarray] = [z[free]]
        inside = (0.0, float("nan"))  # (step, cost) of the farthest point within
        outside: tuple[float, float] | None = None
        t = min(first_step, room)
        while room > 0.0:
            guess = (_predict(ts, opts, t) if len(ts) > 1 or direction is None
                     else z[free] + sgn * t * np.asarray(direction, dtype=float)[free])
            zz, c = settle(z[index] + sgn * t, guess)
            if c <= limit():
                inside = (t, c)
                ts.append(t)
                opts.append(zz[free])
                if t >= room:
                    break
                t = min(t * PROFILE_GROWTH, room)
            else:
                outside = (t, c)
                stuck.update(int(j) for j in free if abs(zz[j]) >= 1.0 - 1e-9)
                break
        if outside is None:
            ends.append(z[index] + sgn * inside[0])
            at_bound.append(room > 0.0 and inside[0] >= room)
            continue
        for _ in range(PROFILE_BISECTIONS):
            t = 0.5 * (inside[0] + outside[0])
            zz, c = settle(z[index] + sgn * t, _predict(ts, opts, t))
            if c <= limit():
                inside = (t, c)
                ts.append(t)
                opts.append(zz[free])
            else:
                outside = (t, c)
                stuck.update(int(j) for j in free if abs(zz[j]) >= 1.0 - 1e-9)
        c_in = inside[1] if inside[0] > 0.0 else cost0()
        lim = limit()
        frac = (lim - c_in) / (outside[1] - c_in) if outside[1] > c_in else 0.0
        t_end = inside[0] + float(np.clip(frac, 0.0, 1.0)) * (outside[0] - inside[0])
        ends.append(z[index] + sgn * t_end)
        at_bound.append(False)
    return Profile(index=index, low=float(ends[0]), high=float(ends[1]),
                   low_at_bound=at_bound[0], high_at_bound=at_bound[1],
                   points=np.array(points).reshape(-1, p), costs=np.array(costs),
                   replays=spent[0], partners_at_bound=tuple(sorted(stuck)))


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
    band_rise : float
        How far above the best cost the band reaches (:func:`band_height`).
    valley : numpy.ndarray
        (P,) bool: the parameter lies in a valley (correlated beyond CORRELATION_LIMIT,
        or J^T J singular): its interval has no resolution floor.
    noise_ratio : float
        RMS of the scaled residuals at the optimum: the residuals in units of the noise
        level (about 1 for a model that leaves only the noise).
    profiled : numpy.ndarray or None
        (P,) bool: the interval is a profile interval (:func:`profile`), joined with the
        others.
    low_at_bound, high_at_bound : numpy.ndarray or None
        (P,) bool: a profile interval that runs to the fit's bound on that side (the
        profiled cost never left the band).
    profile_replays : int
        Replays the profiles spent.
    bounded_by : tuple of tuple of str
        Per parameter (empty if not profiled): the partners whose fit bounds end its
        profile (:attr:`Profile.partners_at_bound`).
    noise_floor : float
        The RMS scaled residual a right model leaves (1 in open loop; in closed loop the
        fitted plant's own replays say how much the loop adds, :data:`MISMATCH_RATIO`).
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
    band_rise: float = 0.0
    valley: np.ndarray | None = None
    noise_ratio: float = 1.0
    profiled: np.ndarray | None = None
    low_at_bound: np.ndarray | None = None
    high_at_bound: np.ndarray | None = None
    profile_replays: int = 0
    noise_floor: float = 1.0
    bounded_by: tuple[tuple[str, ...], ...] = ()

    @property
    def mismatch(self) -> bool:
        """Whether the residuals exceed the noise floor a right model leaves
        (:attr:`noise_floor`) by more than MISMATCH_RATIO: the model misses something the
        logs show, and the intervals hold only if it is right."""
        return self.noise_ratio > MISMATCH_RATIO * self.noise_floor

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
    def determined(self) -> np.ndarray:
        """(P,) bool: the fit converged, J^T J is regular, the interval lies within
        IDENTIFIABLE_REL and no correlation exceeds the limit (the model taken as right)."""
        rel = self.half_width_rel
        ok = self.converged and not self.singular
        return np.array([ok and bool(rel[i] <= IDENTIFIABLE_REL) and not self.partners(i)
                         for i in range(len(self.names))])

    @property
    def identifiable(self) -> np.ndarray:
        """(P,) bool: :attr:`determined`, and the residuals are at the noise level (no
        :attr:`mismatch`)."""
        return self.determined & (not self.mismatch)

    @property
    def conditional(self) -> np.ndarray:
        """(P,) bool: :attr:`determined`, but under a :attr:`mismatch`: identifiable only
        if the model is right."""
        return self.determined & self.mismatch

    def verdict(self, i: int) -> str:
        """Whether parameter i is identifiable, in words: ``yes``, ``yes, if the model is
        right`` (a mismatch), or ``no: <why>``."""
        if self.determined[i]:
            return "yes, if the model is right" if self.mismatch else "yes"
        if not self.converged:
            return "no: not converged"
        if self.partners(i):
            return "no: correlated with " + ", ".join(self.partners(i))
        if self.singular:
            return "no: some combination of the parameters does not change the replay"
        return "no: interval too wide"


def confidence(space: ParameterSpace, z: np.ndarray, residuals: np.ndarray,
               jac: np.ndarray, clusters: np.ndarray, evaluated: np.ndarray,
               costs: np.ndarray, jitter: float, profiles: Sequence[Profile] = (),
               noise_floor: float = 1.0) -> Confidence:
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
    profiles
        Profile intervals (:func:`profile`) of parameters in a valley: each widens its
        parameter's interval (its points are candidates of the band too, if in
        ``evaluated``).
    noise_floor
        The RMS scaled residual a right model leaves (:attr:`Confidence.noise_floor`).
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
    rise = band_height(jitter, s2, jac, cov, m)
    band = np.asarray(evaluated)[np.asarray(costs) <= best + rise]
    band_values = space.values(band) if len(band) else values[None]
    valley = (np.abs(corr) - np.eye(p) > CORRELATION_LIMIT).any(axis=1) | singular
    floor = np.where(valley, 0.0, RESOLUTION_REL * np.abs(values))
    lows = np.array([p.low for p in space.parameters])
    highs = np.array([p.high for p in space.parameters])
    prof_lo, prof_hi = values.copy(), values.copy()
    profiled, lo_bound, hi_bound = (np.zeros(p, dtype=bool) for _ in range(3))
    bounded: list[tuple[str, ...]] = [()] * p
    for pr in profiles:
        i = pr.index
        bounded[i] = tuple(space.names[j] for j in pr.partners_at_bound)
        ends = space.parameters[i].to_value(np.array([pr.low, pr.high]))
        prof_lo[i], prof_hi[i] = min(prof_lo[i], ends[0]), max(prof_hi[i], ends[1])
        profiled[i], lo_bound[i], hi_bound[i] = True, pr.low_at_bound, pr.high_at_bound
    low = np.maximum(lows, np.minimum.reduce([lin_lo, band_values.min(axis=0), values - floor,
                                              prof_lo]))
    high = np.minimum(highs, np.maximum.reduce([lin_hi, band_values.max(axis=0),
                                                values + floor, prof_hi]))
    return Confidence(names=space.names, values=values, low=low, high=high,
                      linear_low=lin_lo, linear_high=lin_hi, correlation=corr, s2=s2,
                      jitter=float(jitter), band_size=len(band), covariance_z=cov,
                      predicted_drop=drop, singular=singular, band_rise=rise,
                      valley=valley, noise_ratio=float(np.sqrt(residuals @ residuals / m)),
                      profiled=profiled, low_at_bound=lo_bound, high_at_bound=hi_bound,
                      profile_replays=int(sum(pr.replays for pr in profiles)),
                      noise_floor=float(noise_floor), bounded_by=tuple(bounded))
