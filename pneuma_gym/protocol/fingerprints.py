"""Fingerprints of the benchmark suites, and the committed values they are checked against.

:func:`fingerprint` hashes (SHA-256) everything a suite's results depend on: the suite's
name, version and split; per case the record (id, family, scenario name and overrides,
base preset, plant and sensor seeds), the resolved scenario (space, duration, every
generator parameter), the demand sampled on the 1 ms control grid (legs and pose), and
every field of the realised plant parameters. The fingerprint of a procedural suite
(:func:`procedural_record`) covers its definition (name, version, split, families and
draw kinds, ranges, leg limits, entropy, randomisation, seed ranges) and the records of a
fixed sample of its first :data:`FINGERPRINT_DRAWS` draws, so a change of its ranges or of
what its draws produce is detected.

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

import dataclasses
import hashlib
import json
import numbers
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from pneuma_gym.errors import ParameterError
from pneuma_gym.params import to_dict
from pneuma_gym.protocol.procedural import ProceduralSuite
from pneuma_gym.protocol.registry import PROCEDURAL_SUITES, get_suite, resolve_suite
from pneuma_gym.protocol.suite import Suite
from pneuma_gym.protocol.tables import SEED_RANGES
from pneuma_gym.protocol.user_suites import UserSuite, changed_files

DEMAND_QUANTUM = 1e-9
"""Grid of the sampled demands before hashing, m (legs, h) or rad (alpha, beta)."""

SIGNIFICANT_DIGITS = 12
"""Significant digits of the real numbers of the records and plant parameters."""

FINGERPRINT_DT = 1e-3
"""Control period of the sampled demands that are hashed, s (the default solver's)."""

FINGERPRINT_DRAWS = 32
"""Draws ``0 .. FINGERPRINT_DRAWS - 1`` of a procedural suite are hashed with its
definition."""

FROZEN_FINGERPRINTS: Mapping[str, str] = MappingProxyType({
    "train-v0": "b2a8646aec7bad39abc6aa00a8bbfec016be76f396359f591a94c6d2b8e5bd6d",
    "val-v0": "bd041705c6e7f6fa7478810f46801b2eb543799932228888064faa7bda929431",
    "test-v0": "cb2c78fcb12f2fbb89b09887cfdd9cc52e0383b46435f88816f45cdf1f339d12",
    "train-v0-quick": "c71c814532401951a1c8b679868dabe55a17a46ab92ee0a3ae1f21b97ff5a33a",
    "val-v0-quick": "779358099705401d3a01a5b846ee41adb5238ff39b2721bfd8c51863db3728a4",
    "test-v0-quick": "67db7a67d97bdba0773da1ac4e2ec1ecf1be96cab959dde70f27b6534da9a62b",
    "train-proc-v0": "924e8a85602fecf7a1d09e6e88cab2a6feec6e1227016f1221a4a1e2c3af7d1d",
})
"""The committed SHA-256 of every registered suite and procedural suite; the tests
recompute and compare. A sample ``"<procedural suite>@N"`` is checked through its
generator's value."""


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
        For a suite file (:class:`~pneuma_gym.protocol.user_suites.UserSuite`) ``name``
        is the file's stem and ``files`` maps each file it reads (relative to it, the
        suite file included) to the SHA-256 of its bytes; a case's ``scenario`` and
        ``plant_preset`` are then the names or paths the file gives.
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
    record = {"name": suite.name, "version": suite.version, "split": suite.split,
              "quick": suite.quick, "cases": cases}
    if isinstance(suite, UserSuite):  # its file's stem (not the path) and its files
        record["name"] = suite.title
        record["files"] = suite.file_digests
    return record


def procedural_record(suite: str | ProceduralSuite) -> dict[str, Any]:
    """The canonical content that :func:`fingerprint` hashes for a procedural suite.

    Parameters
    ----------
    suite
        A registered procedural suite's name or a
        :class:`~pneuma_gym.protocol.procedural.ProceduralSuite`.

    Returns
    -------
    dict
        ``name``, ``version``, ``split``, ``plant``, ``entropy``, ``family_kinds``,
        ``ranges``, ``leg_limits_mm``, ``randomization``, ``seed_ranges`` (the split's,
        as ``[start, stop)``) and ``sample``: the :func:`suite_record` of its first
        :data:`FINGERPRINT_DRAWS` draws.

    Raises
    ------
    ParameterError
        A name that is not a registered procedural suite.
    """
    generator = resolve_suite(suite)
    if not isinstance(generator, ProceduralSuite):
        raise ParameterError(f"benchmark suite {generator.name!r} is not a procedural suite")
    seeds = SEED_RANGES[generator.split]
    return {
        "name": generator.name, "version": generator.version, "split": generator.split,
        "plant": generator.plant, "entropy": str(generator.entropy),
        "family_kinds": _canonical(dict(generator.family_kinds)),
        "ranges": _canonical({k: dict(v) for k, v in generator.ranges.items()}),
        "leg_limits_mm": _canonical(dict(generator.leg_limits_mm)),
        "randomization": _canonical(dataclasses.asdict(generator.randomization)),
        "seed_ranges": {kind: [r.start, r.stop] for kind, r in seeds.items()},
        "sample": suite_record(generator.sample(FINGERPRINT_DRAWS)),
    }


def fingerprint(suite: str | Suite | ProceduralSuite) -> str:
    """SHA-256 (hex) of :func:`suite_record` (or, for a procedural suite, of
    :func:`procedural_record`), serialised as sorted, compact JSON.

    Parameters
    ----------
    suite
        A registered name (:func:`~pneuma_gym.protocol.registry.resolve_suite`), a
        :class:`~pneuma_gym.protocol.suite.Suite` or a
        :class:`~pneuma_gym.protocol.procedural.ProceduralSuite`.

    Returns
    -------
    str
        64 hex digits.
    """
    resolved = resolve_suite(suite)
    record = (procedural_record(resolved) if isinstance(resolved, ProceduralSuite)
              else suite_record(resolved))
    text = json.dumps(record, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def check_frozen(suite: str | Suite | ProceduralSuite) -> str:
    """Recompute a suite's fingerprint and compare it with the committed value.

    A sample of a procedural suite (``"train-proc-v0@64"``) is frozen when its generator
    is and its cases are the generator's first draws; both are checked.

    Parameters
    ----------
    suite
        A registered name, a :class:`~pneuma_gym.protocol.suite.Suite` or a
        :class:`~pneuma_gym.protocol.procedural.ProceduralSuite`.

    Returns
    -------
    str
        The fingerprint (equal to the committed one; for a sample, the sample's own
        fingerprint, after its generator's was found equal to the committed one).

    Raises
    ------
    FrozenSuiteError
        No committed value for the suite's name, a different fingerprint, or a sample
        that differs from its generator's draws.
    """
    resolved = resolve_suite(suite)
    if isinstance(resolved, Suite) and resolved.generator is not None:
        generator = PROCEDURAL_SUITES.get(resolved.generator)
        if generator is None:
            raise FrozenSuiteError(
                f"suite {resolved.name!r} is a sample of {resolved.generator!r}, which is "
                "not a registered procedural suite")
        check_frozen(generator)
        if resolved != generator.sample(len(resolved)):
            raise FrozenSuiteError(
                f"suite {resolved.name!r} differs from the first {len(resolved)} draws of "
                f"{generator.name!r}; changing a suite means a new version name")
        return fingerprint(resolved)
    actual = fingerprint(resolved)
    committed = FROZEN_FINGERPRINTS.get(resolved.name)
    if committed is None:
        raise FrozenSuiteError(
            f"suite {resolved.name!r} has no committed fingerprint (its fingerprint is "
            f"{actual}); a new suite gets a new version name and its value in "
            "FROZEN_FINGERPRINTS"
        )
    if actual != committed:
        raise FrozenSuiteError(
            f"suite {resolved.name!r} has drifted: fingerprint {actual} differs from the "
            f"committed {committed}. A case, demand, plant, seed or range changed; changing "
            "a suite means a new version name, not an edit of this one"
        )
    return actual


def suite_provenance(suite: str | Suite | ProceduralSuite) -> dict[str, Any]:
    """What a result records of the suite it ran on.

    Parameters
    ----------
    suite
        As :func:`fingerprint` takes it.

    Returns
    -------
    dict
        ``suite`` (its name), ``fingerprint`` and, for a suite file, ``files``: path
        (relative to the suite file) -> SHA-256 of every file it reads.
    """
    resolved = resolve_suite(suite)
    out: dict[str, Any] = {"suite": resolved.name, "fingerprint": fingerprint(resolved)}
    if isinstance(resolved, UserSuite):
        out["files"] = resolved.file_digests
    return out


def check_unchanged(suite: str | Suite | ProceduralSuite, recorded: Mapping[str, Any],
                    what: str = "the run started") -> None:
    """Refuse a suite whose files have changed since ``recorded``
    (:func:`suite_provenance`) was taken.

    Parameters
    ----------
    suite
        The suite named now.
    recorded : mapping
        A :func:`suite_provenance` record; only its ``files`` and ``fingerprint`` are
        compared.
    what : str
        When it was recorded, for the message.

    Raises
    ------
    ParameterError
        One line naming every file that changed, disappeared or is newly named, or (for
        the same files) the fingerprint that differs.
    """
    now = suite_provenance(suite)
    changes = changed_files(recorded.get("files", {}) or {}, now.get("files", {}))
    if changes:
        raise ParameterError(
            f"suite {now['suite']!r} has changed since {what}: {'; '.join(changes)} "
            "(a result is tied to the files it ran on: restore them, or start a new run)")
    old = recorded.get("fingerprint")
    if old is not None and old != now["fingerprint"]:
        raise ParameterError(
            f"suite {now['suite']!r} has changed since {what}: fingerprint "
            f"{str(old)[:16]}... is now {now['fingerprint'][:16]}... (the files are the "
            "same: a registered scenario, preset or the simulator's defaults changed)")
