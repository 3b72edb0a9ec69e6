"""How a candidate z in [-1, 1]^size is stored as the parameters of an optuna trial.

:class:`GainStudySpace` (gain searches) and ``tuning.fit.FitStudySpace`` (fits) store the
physical values by name with their distributions, so optuna's own tools (optuna-dashboard,
``optuna.visualization``, ``study.trials_dataframe()``) show gains and parameters as
they are; :class:`ZSpace` stores z itself (what studies held before).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import optuna

from pneuma_gym.controllers.gains import GainLayout


def _distributions(size: int) -> dict[str, optuna.distributions.FloatDistribution]:
    return {f"z{i}": optuna.distributions.FloatDistribution(-1.0, 1.0) for i in range(size)}


class StudySpace(Protocol):
    """How a candidate z in [-1, 1]^size is stored as the parameters of an optuna trial."""

    def distributions(self) -> dict[str, optuna.distributions.BaseDistribution]:
        """Parameter name -> distribution, in the order of z."""

    def to_params(self, z: np.ndarray) -> dict[str, float]:
        """The trial parameters of z (size,)."""

    def from_params(self, params: dict[str, float]) -> np.ndarray:
        """z (size,) of a trial's parameters."""


@dataclass(frozen=True)
class ZSpace:
    """Trials hold z itself: parameters ``z0 .. z<size-1>`` in [-1, 1]."""

    size: int

    def distributions(self) -> dict[str, optuna.distributions.BaseDistribution]:
        """``z<i>`` -> FloatDistribution(-1, 1)."""
        return dict(_distributions(self.size))

    def to_params(self, z: np.ndarray) -> dict[str, float]:
        """``z<i>`` -> z[i]."""
        return {f"z{j}": float(z[j]) for j in range(self.size)}

    def from_params(self, params: dict[str, float]) -> np.ndarray:
        """z from ``z<i>``."""
        return np.array([params[f"z{i}"] for i in range(self.size)])


@dataclass(frozen=True)
class GainStudySpace:
    """Trials of a gain search hold the physical gains by their names (``Kp_a``, ...),
    each log-uniform over its bounds, as optuna-dashboard and ``optuna.visualization``
    show them; z is their logarithmic map onto [-1, 1] (:class:`GainLayout`). Trials of a
    study made before, which hold ``z0 ..``, are read as they are."""

    layout: GainLayout

    def distributions(self) -> dict[str, optuna.distributions.BaseDistribution]:
        """Gain name -> FloatDistribution(lower, upper, log=True)."""
        return {n: optuna.distributions.FloatDistribution(float(lo), float(hi), log=True)
                for n, lo, hi in zip(self.layout.names, self.layout.lower,
                                     self.layout.upper, strict=True)}

    def to_params(self, z: np.ndarray) -> dict[str, float]:
        """Gain name -> physical gain of z (G,), inside its bounds."""
        v = np.clip(self.layout.from_normalized(np.asarray(z, dtype=float)),
                    self.layout.lower, self.layout.upper)
        return {n: float(g) for n, g in zip(self.layout.names, v, strict=True)}

    def from_params(self, params: dict[str, float]) -> np.ndarray:
        """z (G,) of a trial's gains (or of its ``z<i>``, in a study made before)."""
        if "z0" in params:
            return ZSpace(self.layout.size).from_params(params)
        return self.layout.to_normalized([params[n] for n in self.layout.names])
