"""What a fit found: :class:`FitResult` and, per log, :class:`LogFit`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pneuma_gym.fitting.parameters import ParameterSpace
from pneuma_gym.fitting.statistics import Confidence
from pneuma_gym.params import PlantParams
from tuning.fit_config import FitConfig
from tuning.search import Record


@dataclass(frozen=True)
class LogFit:
    """One log replayed on the start and the fitted plant.

    ``t`` (N,) s, ``x`` (N, 3) measured positions m, ``start`` and ``fitted`` (N, 3) the
    replayed positions m; ``rms_start`` and ``rms_fitted`` channel -> RMS residual (um for
    ``x``, kPa for pressures); ``failed_start``: the start plant's replay failed.
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    start: np.ndarray
    fitted: np.ndarray
    rms_start: dict[str, float]
    rms_fitted: dict[str, float]
    failed_start: bool = False


@dataclass(frozen=True)
class Suggestion:
    """A parameter left out of the fit, probed at the fitted plant (``docs/fitting.md``):
    ``value`` (its unit, ``unit``) is the best of its probes around ``start`` (its value
    in the fitted plant), whose replay costs ``cost`` (the fitted plant's cost is
    :attr:`FitResult.cost`)."""

    name: str
    unit: str
    start: float
    value: float
    cost: float


@dataclass(frozen=True)
class FitResult:
    """What a fit found (see :func:`fit`).

    ``cost`` and ``start_cost`` are the mean squared scaled residual of the fitted and the
    start plant (about 1 for a model that leaves only the sensor noise);
    ``position_sigma`` (m) the noise level that scales the position residuals.
    """

    run_dir: Path | None
    config: FitConfig
    space: ParameterSpace
    z: np.ndarray
    plant: PlantParams
    confidence: Confidence
    cost: float
    start_cost: float
    fits: tuple[LogFit, ...]
    validations: tuple[LogFit, ...]
    position_sigma: float
    n_evaluations: int
    wall_s: float
    history: tuple[Record, ...]
    polished: bool
    #: the parameters not fitted whose probes lowered the cost most, best first
    suggestions: tuple[Suggestion, ...] = ()

    @property
    def values(self) -> dict[str, float]:
        """Dotted name -> fitted value."""
        return self.space.as_dict(self.confidence.values)

    def summary(self) -> dict[str, Any]:
        """A JSON-ready record (``fit_summary.json``)."""
        conf = self.confidence
        start = self.space.base_values()
        params = {
            n: {"start": float(start[i]), "value": float(conf.values[i]),
                "low": float(conf.low[i]), "high": float(conf.high[i]),
                "unit": self.space.parameters[i].unit,
                "identifiable": bool(conf.identifiable[i]),
                "verdict": conf.verdict(i),
                "correlated_with": conf.partners(i),
                "profile": bool(conf.profiled is not None and conf.profiled[i]),
                "to_bound": [bool(conf.low_at_bound is not None and conf.low_at_bound[i]),
                             bool(conf.high_at_bound is not None
                                  and conf.high_at_bound[i])],
                "profile_ends_at_bounds_of": list(conf.bounded_by[i]
                                                  if i < len(conf.bounded_by) else ())}
            for i, n in enumerate(conf.names)}
        return {
            "parameters": params,
            "correlation": conf.correlation.round(6).tolist(),
            "cost": self.cost, "start_cost": self.start_cost, "s2": conf.s2,
            "converged": conf.converged, "residual_noise_ratio": conf.noise_ratio,
            "model_mismatch": conf.mismatch, "noise_floor": conf.noise_floor,
            "profile_replays": conf.profile_replays,
            "not_fitted": [{"name": g.name, "unit": g.unit, "start": g.start,
                            "value": g.value, "cost": g.cost} for g in self.suggestions],
            "jitter": conf.jitter, "band_size": conf.band_size,
            "position_sigma_m": self.position_sigma,
            "logs": {f.name: {"rms_start": f.rms_start, "rms_fitted": f.rms_fitted}
                     for f in self.fits},
            "validation": {f.name: {"rms_start": f.rms_start, "rms_fitted": f.rms_fitted}
                           for f in self.validations},
            "evaluations": self.n_evaluations, "wall_s": self.wall_s,
            "polished": self.polished,
        }
