"""A supervised amortised gain tuner: ridge regression from a case's features to the best
correction of fixed gains, in plain numpy.

The tuner maps the GainTuning-v0 observation of a case (plant and scenario features,
:data:`pneuma_gym.envs.features.PLANT_FEATURE_NAMES` and ``SCENARIO_FEATURE_NAMES``) to
a scale-mode action ``a`` in [-1, 1]^4, the gains ``fixed * 4 ** a`` (clipped to the
layout's bounds). It is fitted on per-context labels: the action CMA-ES found best for
each of N training contexts (:mod:`agents.amortized_search`). Features are standardised,
expanded to all monomials up to ``degree`` (degree 2: the features, their squares and
pairwise products), and each action component is an independent ridge regression;
predictions are clipped to [-1, 1].

Why ridge on polynomial features rather than a network: a few hundred labels, 20
features, and labels that carry the search's noise (J of this plant is not smooth in the
gains at the 1e-8 level). A closed-form, regularised fit is deterministic, trains in
milliseconds, is selected on the validation suite by its regularisation and degree, and
answers in microseconds without torch, which is what ``python -m agents.suggest`` needs.

A tuner is saved as one JSON file (a few kB): its arrays, the fixed gains, the
observation names it expects, and a free-form ``meta`` record of how it was made.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: file format of :meth:`GainTuner.save`
FORMAT = "pneuma-gym gain tuner v1"
#: gains = fixed * MAX_SCALE ** action (GainTuning-v0's scale mode)
MAX_SCALE = 4.0


def monomials(n: int, degree: int) -> list[tuple[int, ...]]:
    """Index tuples of every monomial of degree 1..``degree`` in ``n`` variables."""
    return [c for d in range(1, degree + 1)
            for c in itertools.combinations_with_replacement(range(n), d)]


def expand(z: np.ndarray, degree: int) -> np.ndarray:
    """(n, F) standardised features -> (n, T) monomials of degree 1..``degree``."""
    terms = monomials(z.shape[1], degree)
    return np.stack([np.prod(z[:, list(t)], axis=1) for t in terms], axis=1)


@dataclass(frozen=True)
class GainTuner:
    """A fitted tuner.

    Attributes
    ----------
    fixed : ndarray, shape (4,)
        Physical gains of action 0 (Kp_a, Ki_a, Kp_d, Ki_d).
    lower, upper : ndarray, shape (4,)
        The layout's gain bounds the gains are clipped to.
    mean, std : ndarray, shape (F,)
        Feature standardisation.
    degree : int
        Largest monomial degree.
    ridge : float
        The L2 penalty it was fitted with (on standardised monomials).
    weights : ndarray, shape (T, 4)
    intercept : ndarray, shape (4,)
    feature_names : tuple of str
        The F features, in order.
    gain_names : tuple of str
    meta : dict
        How it was made (command, suites, scores).
    """

    fixed: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    degree: int
    ridge: float
    weights: np.ndarray
    intercept: np.ndarray
    feature_names: tuple[str, ...]
    gain_names: tuple[str, ...] = ("Kp_a", "Ki_a", "Kp_d", "Ki_d")
    meta: Mapping[str, Any] = field(default_factory=dict)

    def actions(self, features: np.ndarray) -> np.ndarray:
        """Scale-mode actions (n, 4) in [-1, 1] of features (n, F) (or (F,) -> (4,))."""
        x = np.asarray(features, dtype=float)
        one = x.ndim == 1
        x = np.atleast_2d(x)
        if x.shape[1] != len(self.mean):
            raise ValueError(f"the tuner takes {len(self.mean)} features per case, got "
                             f"{x.shape[1]}")
        if not np.isfinite(x).all():
            raise ValueError("features must be finite numbers (got NaN or inf)")
        a = np.clip(expand((x - self.mean) / self.std, self.degree) @ self.weights
                    + self.intercept, -1.0, 1.0)
        return a[0] if one else a

    def gains(self, features: np.ndarray) -> np.ndarray:
        """Physical gains (n, 4) (or (4,)) the tuner suggests for features (n, F)."""
        return np.clip(self.fixed * MAX_SCALE ** self.actions(features), self.lower,
                       self.upper)

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "fixed": self.fixed.tolist(), "lower": self.lower.tolist(),
                "upper": self.upper.tolist(), "mean": self.mean.tolist(),
                "std": self.std.tolist(), "degree": self.degree, "ridge": self.ridge,
                "weights": self.weights.tolist(), "intercept": self.intercept.tolist(),
                "feature_names": list(self.feature_names),
                "gain_names": list(self.gain_names), "meta": dict(self.meta)}

    def save(self, path: str | Path) -> Path:
        """Write the tuner as JSON; return the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> GainTuner:
        """Read a tuner saved by :meth:`save`.

        Raises
        ------
        ValueError
            A file that is not a gain tuner of this format (naming the file).
        """
        path = Path(path)
        try:
            data = json.loads(path.read_text())
            if data.get("format") != FORMAT:
                raise ValueError(f"format {data.get('format')!r}, expected {FORMAT!r}")
            tuner = cls(
                np.array(data["fixed"], dtype=float), np.array(data["lower"], dtype=float),
                np.array(data["upper"], dtype=float), np.array(data["mean"], dtype=float),
                np.array(data["std"], dtype=float), int(data["degree"]),
                float(data["ridge"]), np.array(data["weights"], dtype=float),
                np.array(data["intercept"], dtype=float), tuple(data["feature_names"]),
                tuple(data["gain_names"]), data.get("meta", {}))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{path} is not a gain tuner file: {exc}") from None
        terms = len(monomials(len(tuner.mean), tuner.degree))
        if tuner.weights.shape != (terms, 4) or tuner.fixed.shape != (4,):
            raise ValueError(f"{path} is not a gain tuner file: arrays of the wrong shape")
        return tuner


def fit(features: np.ndarray, actions: np.ndarray, *, degree: int, ridge: float,
        fixed: Sequence[float], lower: Sequence[float], upper: Sequence[float],
        feature_names: Sequence[str], meta: Mapping[str, Any] | None = None) -> GainTuner:
    """Fit a tuner on labelled contexts.

    Parameters
    ----------
    features : ndarray, shape (N, F)
    actions : ndarray, shape (N, 4)
        The best scale-mode action of each context, in [-1, 1].
    degree : int
        1 (linear) or more.
    ridge : float
        >= 0, the L2 penalty on the standardised monomials' weights (the intercept is
        not penalised).
    fixed, lower, upper : sequence of float (4,)
    feature_names : sequence of str (F,)
    meta : mapping, optional

    Returns
    -------
    GainTuner
    """
    x = np.asarray(features, dtype=float)
    y = np.asarray(actions, dtype=float)
    if x.ndim != 2 or y.shape != (len(x), 4):
        raise ValueError(f"features (N, F) and actions (N, 4) expected, got {x.shape} and "
                         f"{y.shape}")
    if degree < 1 or ridge < 0:
        raise ValueError(f"degree must be >= 1 and ridge >= 0, got {degree} and {ridge}")
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    std = np.where(std > 1e-9, std, 1.0)  # a constant feature contributes nothing
    phi = expand((x - mean) / std, degree)
    mu = phi.mean(axis=0)
    pc = phi - mu
    ybar = y.mean(axis=0)
    w = np.linalg.solve(pc.T @ pc + ridge * len(x) * np.eye(pc.shape[1]), pc.T @ (y - ybar))
    record = {**dict(meta or {}), "contexts": len(x),
              "feature_min": x.min(axis=0).tolist(), "feature_max": x.max(axis=0).tolist()}
    return GainTuner(np.asarray(fixed, dtype=float), np.asarray(lower, dtype=float),
                     np.asarray(upper, dtype=float), mean, std, int(degree), float(ridge),
                     w, ybar - mu @ w, tuple(feature_names), meta=record)


def outside_training(tuner: GainTuner, features: np.ndarray) -> list[str]:
    """``"name = v (trained on lo .. hi)"`` for each feature (F,) outside the range of
    the tuner's training contexts: there the suggestion extrapolates."""
    lo, hi = tuner.meta.get("feature_min"), tuner.meta.get("feature_max")
    if lo is None or hi is None:
        return []
    return [f"{n} = {v:.3g} (trained on {a:.3g} .. {b:.3g})"
            for n, v, a, b in zip(tuner.feature_names, features, lo, hi, strict=True)
            if v < a - 1e-6 or v > b + 1e-6]
