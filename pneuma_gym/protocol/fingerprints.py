"""Fingerprints of the benchmark suites, and the committed values they are checked against.

:func:`fingerprint` hashes (SHA-256) everything a suite's results depend on: the suite's
name, version and split; per case the record (id, family, scenario name and overrides,
base preset, plant and sensor seeds), the resolved scenario (space, duration, every
generator parameter), the demand sampled on the 1 ms control grid (legs and pose), and
every field of the realised plant parameters.

Rounding
    Sampled demands are rounded to :data:`DEMAND_QUANTUM` (1e-9 m or rad) and hashed as
    integers. The demands pass through libm and numpy's vectorised sin/cos/tan, whose last
    bit may differ between machines (numpy's SIMD kernels are accurate to a few ulp); on a
    1e-9 grid such a difference (~1e-17 m) moves a sample across a rounding boundary with
    a probability of ~1e-8, about 1e-3 for a whole suite, whereas a 1e-12 grid would make
    that likely. Any deliberate change of a demand is far larger than 1 nm. Real numbers
    of the records and plants are written with :data:`SIGNIFICANT_DIGITS` (12) significant
    digits (plants are drawn with IEEE arithmetic only, so they are exact anyway).

:data:`FROZEN_FINGERPRINTS` holds the committed values; :func:`check_frozen` compares.
"""

from __future__ import annotations

import hashlib
import json
import numbers
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from pneuma_gym.params import to_dict
from pneuma_gym.protocol.registry import get_suite
from pneuma_gym.protocol.suite import Suite

DEMAND_QUANTUM = 1e-9
"""Grid of the sampled demands before hashing, m (legs, h) or rad (alpha, beta)."""

SIGNIFICANT_DIGITS = 12
"""Significant digits of the real numbers of the records and plant parameters."""

FINGERPRINT_DT = 1e-3
"""Control period of the sampled demands that are hashed, s (the default solver's)."""

FROZEN_FINGERPRINTS: Mapping[str, str] = MappingProxyType({
    "train-v0": "b2a8646aec7bad39abc6aa00a8bbfec016be76f396359f591a94c6d2b8e5bd6d",
    "val-v0": "bd041705c6e7f6fa7478810f46801b2eb543799932228888064faa7bda929431",
    "test-v0": "cb2c78fcb12f2fbb89b09887cfdd9cc52e0383b46435f88816f45cdf1f339d12",
    "train-v0-quick": "c71c814532401951a1c8b679868dabe55a17a46ab92ee0a3ae1f21b97ff5a33a",
    "val-v0-quick": "779358099705401d3a01a5b846ee41adb5238ff39b2721bfd8c51863db3728a4",
    "test-v0-quick": "67db7a67d97bdba0773da1ac4e2ec1ecf1be96cab959dde70f27b6534da9a62b",
})
"""The committed SHA-256 of every registered suite; the tests recompute and compare."""


class FrozenSuiteError(RuntimeError):
    """A suite's fingerprint differs from its committed value: the suite has drifted."""


def _canonical(value: Any) -> Any:
    """JSON-ready value: reals as strings of 12 significant digits, tuples as lists."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return format(float(value), f".{SIGNIFICANT_DIGITS}e")
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_canonical(v) for v in value.tolist()]
    raise TypeError(f"cannot fingerprint a value of type {type(value).__name__}: {value!r}")


def _array_digest(values: np.ndarray) -> str:
    """SHA-256 of an array rounded to :data:`DEMAND_QUANTUM`, as little-endian int64."""
    quantised = np.rint(np.asarray(values, dtype=float) / DEMAND_QUANTUM).astype("<i8")
    return hashlib.sha256(quantised.tobytes()).hexdigest()


def suite_record(suite: str | Suite) -> dict[str, Any]:
    """The canonical content that :func:`fingerprint` hashes.

    Parameters
    ----------
    suite
        A registered name or a :class:`~pneuma_gym.protocol.suite.Suite`.

    Returns
    -------
    dict
        ``name``, ``version``, ``split``, ``quick`` and ``cases``: per case its record,
        resolved scenario, demand digests (legs and pose, with the sample count) and plant.
    """
    suite = get_suite(suite)
    cases = []
    for realized in suite.realize_all():
        case, scenario = realized.case, realized.scenario
        demand = realized.demand(FINGERPRINT_DT)
        cases.append({
            "case_id": case.case_id,
            "family": case.family,
            "scenario": case.scenario,
            "overrides": _canonical(case.override_dict),
            "plant_preset": case.plant,
            "plant_seed": case.plant_seed,
            "sensor_seed": case.sensor_seed,
            "space": scenario.space,
            "duration_s": _canonical(scenario.duration_s),
            "scenario_params": _canonical(dict(scenario.params)),
            "n_samples": len(demand),
            "legs_sha256": _array_digest(demand.legs),
            "pose_sha256": _array_digest(demand.pose),
            "plant": _canonical(to_dict(realized.plant)),
        })
    return {"name": suite.name, "version": suite.version, "split": suite.split,
            "quick": suite.quick, "cases": cases}


def fingerprint(suite: str | Suite) -> str:
    """SHA-256 (hex) of :func:`suite_record`, serialised as sorted, compact JSON.

    Parameters
    ----------
    suite
        A registered name or a :class:`~pneuma_gym.protocol.suite.Suite`.

    Returns
    -------
    str
        64 hex digits.
    """
    text = json.dumps(suite_record(suite), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def check_frozen(suite: str | Suite) -> str:
    """Recompute a suite's fingerprint and compare it with the committed value.

    Parameters
    ----------
    suite
        A registered name or a :class:`~pneuma_gym.protocol.suite.Suite`.

    Returns
    -------
    str
        The fingerprint (equal to the committed one).

    Raises
    ------
    FrozenSuiteError
        No committed value for the suite's name, or a different fingerprint.
    """
    suite = get_suite(suite)
    actual = fingerprint(suite)
    committed = FROZEN_FINGERPRINTS.get(suite.name)
    if committed is None:
        raise FrozenSuiteError(
            f"suite {suite.name!r} has no committed fingerprint (its fingerprint is "
            f"{actual}); a new suite gets a new version name and its value in "
            "FROZEN_FINGERPRINTS"
        )
    if actual != committed:
        raise FrozenSuiteError(
            f"suite {suite.name!r} has drifted: fingerprint {actual} differs from the "
            f"committed {committed}. A case, demand, plant or seed changed; changing a "
            "suite means a new version name, not an edit of this one"
        )
    return actual
