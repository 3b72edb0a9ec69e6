"""The registered benchmark suites: ``train-v0``, ``val-v0``, ``test-v0`` and quick variants.

Every suite is frozen: its fingerprint (:mod:`pneuma_gym.protocol.fingerprints`) is
committed and tested, so a changed case, demand, plant or seed fails the tests. Changing a
suite means a new version name (``train-v1``, ...), never an edit of a v0 definition.

Seeds are assigned by position: case ``k`` of a split gets plant seed
``SEED_RANGES[split]["plant"].start + k`` (none for the nominal plant) and sensor seed
``SEED_RANGES[split]["sensor"].start + k``; ``random-smooth`` cases take scenario seeds
from ``SEED_RANGES[split]["scenario"]``. A quick variant keeps its parent's case ids and
seeds and shortens the cases. All demands keep the legs within +-30 mm (``random-smooth``:
+-45 mm by construction), and no demand of one split equals a demand of another (tested).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.protocol.cases import Case
from pneuma_gym.protocol.procedural import (
    MAX_SAMPLE_CASES,
    SAMPLE_SEPARATOR,
    ProceduralSuite,
    train_proc_v0,
)
from pneuma_gym.protocol.suite import Suite, quick_variant, suite_name
from pneuma_gym.protocol.tables import SEED_RANGES
from pneuma_gym.protocol.user_suites import (
    UserSuite,
    current_digests,
    is_suite_file,
    load_suite,
)

VERSION = "v0"
"""The version of the suites defined here."""

_DEG = math.pi / 180.0

# (case_id, family, scenario, overrides, nominal plant)
_Spec = tuple[str, str, str, dict[str, Any], bool]


def _scenario_seed(split: str, j: int) -> int:
    return SEED_RANGES[split]["scenario"].start + j


def _build(split: str, specs: list[_Spec], description: str) -> Suite:
    cases = tuple(
        Case(case_id=case_id, family=family, scenario=scenario, overrides=overrides,
             plant_seed=None if nominal else SEED_RANGES[split]["plant"].start + k,
             sensor_seed=SEED_RANGES[split]["sensor"].start + k)
        for k, (case_id, family, scenario, overrides, nominal) in enumerate(specs)
    )
    return Suite(name=suite_name(split, VERSION), version=VERSION, split=split, cases=cases,
                 description=description)


def _train() -> Suite:
    return _build("train", [
        ("heave-square", "heave", "paper-heave",
         {"amplitude": 0.025, "frequency_hz": 0.125, "duration_s": 8.0}, False),
        ("single-square", "single-cylinder", "paper-single-0.3",
         {"amplitude": 0.025, "frequency_hz": 0.25, "duration_s": 6.0}, False),
        ("roll", "roll", "roll",
         {"amplitude": 10 * _DEG, "frequency_hz": 0.25, "duration_s": 6.0}, False),
        ("pitch", "pitch", "pitch",
         {"amplitude": 8 * _DEG, "frequency_hz": 0.3, "duration_s": 5.0}, False),
        ("pitch-square", "pitch-square", "pitch-square",
         {"amplitude": 6 * _DEG, "frequency_hz": 0.25, "duration_s": 6.0}, False),
        ("roll-heave", "roll-heave", "roll-heave",
         {"tilt_amplitude_rad": 6 * _DEG, "tilt_frequency_hz": 0.3, "h_amplitude_m": 0.012,
          "h_frequency_hz": 0.15, "duration_s": 6.0}, False),
        ("multisine", "multisine", "multisine",
         {"components": (("h", 0.008, 0.15), ("h", 0.004, 0.45),
                         ("alpha", 5 * _DEG, 0.2), ("alpha", 2 * _DEG, 0.7),
                         ("beta", 5 * _DEG, 0.35), ("beta", 2 * _DEG, 0.8)),
          "duration_s": 8.0}, False),
        ("random-smooth", "random-smooth", "random-smooth",
         {"seed": _scenario_seed("train", 0), "duration_s": 8.0}, False),
    ], "tuning and training: 8 short cases (53 s), one per family, randomised plants")


def _val() -> Suite:
    return _build("val", [
        ("heave-square-20mm", "heave", "paper-heave",
         {"amplitude": 0.02, "frequency_hz": 0.1, "duration_s": 10.0}, False),
        ("heave-square-fast", "heave", "paper-heave",
         {"amplitude": 0.03, "frequency_hz": 0.2, "duration_s": 10.0}, False),
        ("heave-sine", "heave", "heave-sine",
         {"amplitude": 0.025, "frequency_hz": 0.25, "duration_s": 8.0}, False),
        ("heave-steps", "heave", "steps",
         {"levels": (0.0, 0.015, -0.02, 0.01, 0.0), "duration_s": 10.0}, False),
        ("single-slow", "single-cylinder", "paper-single-0.1",
         {"amplitude": 0.02, "duration_s": 10.0}, False),
        ("single-fast", "single-cylinder", "paper-single-0.5",
         {"amplitude": 0.025, "frequency_hz": 0.4, "duration_s": 5.0}, False),
        ("roll", "roll", "roll",
         {"amplitude": 8 * _DEG, "frequency_hz": 0.3, "duration_s": 8.0}, False),
        ("pitch", "pitch", "pitch",
         {"amplitude": 8 * _DEG, "frequency_hz": 0.25, "duration_s": 8.0}, False),
        ("roll-heave", "roll-heave", "roll-heave",
         {"tilt_amplitude_rad": 10 * _DEG, "tilt_frequency_hz": 0.2, "h_amplitude_m": 0.01,
          "h_frequency_hz": 0.25, "duration_s": 10.0}, False),
        ("pitch-square", "pitch-square", "pitch-square",
         {"amplitude": 8 * _DEG, "frequency_hz": 0.15, "duration_s": 10.0}, False),
        ("multisine", "multisine", "multisine",
         {"components": (("h", 0.012, 0.1), ("h", 0.004, 0.55),
                         ("alpha", 4 * _DEG, 0.25), ("alpha", 3 * _DEG, 0.6),
                         ("beta", 4 * _DEG, 0.15), ("beta", 3 * _DEG, 0.75)),
          "duration_s": 20.0}, False),
        ("roll-pitch", "multisine", "roll-pitch",
         {"amplitude_rad": 10 * _DEG, "frequency_alpha_hz": 0.25, "frequency_beta_hz": 0.15,
          "duration_s": 10.0}, False),
        ("random-smooth-a", "random-smooth", "random-smooth",
         {"seed": _scenario_seed("val", 0), "duration_s": 10.0}, False),
        ("random-smooth-b", "random-smooth", "random-smooth",
         {"seed": _scenario_seed("val", 1), "duration_s": 10.0}, False),
    ], "model selection: 14 cases (139 s) covering every family, randomised plants")


def _test() -> Suite:
    return _build("test", [
        ("paper-heave", "heave", "paper-heave", {}, True),
        ("heave-square-slow", "heave", "paper-heave",
         {"amplitude": 0.02, "frequency_hz": 0.0625, "duration_s": 16.0}, False),
        ("heave-sine", "heave", "heave-sine", {}, False),
        ("heave-steps", "heave", "steps", {}, False),
        ("paper-single-0.1", "single-cylinder", "paper-single-0.1", {}, True),
        ("paper-single-0.3", "single-cylinder", "paper-single-0.3", {}, True),
        ("paper-single-0.5", "single-cylinder", "paper-single-0.5", {}, True),
        ("roll", "roll", "roll", {}, False),
        ("pitch", "pitch", "pitch", {}, False),
        ("roll-heave", "roll-heave", "roll-heave", {}, False),
        ("pitch-square", "pitch-square", "pitch-square", {}, False),
        ("multisine", "multisine", "multisine", {}, False),
        ("roll-pitch", "multisine", "roll-pitch", {}, False),
        ("random-smooth-a", "random-smooth", "random-smooth",
         {"seed": _scenario_seed("test", 0), "duration_s": 10.0}, False),
        ("random-smooth-b", "random-smooth", "random-smooth",
         {"seed": _scenario_seed("test", 1), "duration_s": 10.0}, False),
        ("random-smooth-c", "random-smooth", "random-smooth",
         {"seed": _scenario_seed("test", 2), "duration_s": 10.0}, False),
    ], "reporting: 16 cases (196 s): the paper's heave and single-cylinder tests on the "
       "nominal paper-rig, every other family on randomised plants")


def _registry() -> dict[str, Suite]:
    train, val, test = _train(), _val(), _test()
    quick = [
        quick_variant(train, [("heave-square", 5.0), ("roll-heave", 3.0),
                              ("random-smooth", 3.0)],
                      "smoke runs of tuning: 3 train cases shortened to 11 s"),
        quick_variant(val, [("heave-square-20mm", 6.0), ("pitch-square", 4.0),
                            ("random-smooth-a", 3.0)],
                      "smoke runs of model selection: 3 val cases shortened to 13 s"),
        quick_variant(test, [("paper-heave", 6.0), ("paper-single-0.5", 3.0),
                             ("random-smooth-a", 3.0)],
                      "smoke runs of reporting: 3 test cases shortened to 12 s"),
    ]
    return {s.name: s for s in (train, val, test, *quick)}


SUITES: Mapping[str, Suite] = MappingProxyType(_registry())
"""The registered suites (read-only), in the order of :func:`list_suites`."""


PROCEDURAL_SUITES: Mapping[str, ProceduralSuite] = MappingProxyType(
    {g.name: g for g in (train_proc_v0(),)})
"""The registered procedural suites (read-only): generators of cases, ``train-proc-v0``."""


def list_suites() -> list[str]:
    """Names of the registered suites: the full ones, then the quick variants.

    The procedural suites are listed by :func:`list_procedural_suites`.
    """
    return list(SUITES)


def list_procedural_suites() -> list[str]:
    """Names of the registered procedural suites (``train-proc-v0``)."""
    return list(PROCEDURAL_SUITES)


@functools.lru_cache(maxsize=32)
def _sample(name: str, n: int) -> Suite:
    """The first ``n`` draws of a registered procedural suite (built once)."""
    return PROCEDURAL_SUITES[name].sample(n)


def _sample_of(name: str) -> Suite:
    """The suite a name ``"<procedural suite>@<N>"`` names."""
    base, _, count = name.partition(SAMPLE_SEPARATOR)
    if base not in PROCEDURAL_SUITES:
        raise ParameterError(
            f"benchmark suite {name!r}: '@N' names a sample of a procedural suite, and "
            + unknown_choice("procedural suite", base, PROCEDURAL_SUITES))
    if not (count.isascii() and count.isdigit() and str(int(count)) == count
            and 1 <= int(count) <= MAX_SAMPLE_CASES):
        raise ParameterError(
            f"benchmark suite {name!r}: the number of cases after '@' must be a whole "
            f"number in 1..{MAX_SAMPLE_CASES} written without sign or leading zeros, "
            f"got {count!r}")
    return _sample(base, int(count))


#: suite files read in this process: (name, absolute path) -> the suite
_USER_SUITES: dict[tuple[str, str], UserSuite] = {}


def _user_suite(name: str) -> UserSuite:
    """The suite file ``name``, read again when any of its files has changed."""
    key = (name, os.path.abspath(name))
    cached = _USER_SUITES.get(key)
    if cached is not None and current_digests(cached) == cached.file_digests:
        return cached
    suite = load_suite(name, name=name)
    _USER_SUITES[key] = suite
    return suite


def resolve_suite(name: str | Suite | ProceduralSuite) -> Suite | ProceduralSuite:
    """What a suite name names: the one place where suite names are resolved.

    Parameters
    ----------
    name
        A registered suite (:func:`list_suites`), a registered procedural suite
        (:func:`list_procedural_suites`), ``"<procedural suite>@<N>"``: the fixed
        sample of its first N draws, ``1 <= N <= MAX_SAMPLE_CASES`` (e.g.
        ``"train-proc-v0@64"``), or a suite file: a path ending in ``.toml``
        (:func:`~pneuma_gym.protocol.user_suites.load_suite`, relative to the working
        directory). A :class:`Suite` or :class:`ProceduralSuite` is returned as it is.

    Returns
    -------
    Suite or ProceduralSuite
        The suite, the generator, or the sample (built once per name and process); a
        suite file is read again when it or a file it names has changed.

    Raises
    ------
    ParameterError
        Unknown name (with a suggestion and the valid choices), a bad ``@N``, or a suite
        file that cannot be read (one line naming the file, the case and the field).
    """
    if isinstance(name, (Suite, ProceduralSuite)):
        return name
    if isinstance(name, str):
        if name in SUITES:
            return SUITES[name]
        if name in PROCEDURAL_SUITES:
            return PROCEDURAL_SUITES[name]
        if is_suite_file(name):
            return _user_suite(name)
        if SAMPLE_SEPARATOR in name:
            return _sample_of(name)
    choices = [*SUITES, *PROCEDURAL_SUITES,
               *(f"{g}{SAMPLE_SEPARATOR}N" for g in PROCEDURAL_SUITES), "<file>.toml"]
    raise ParameterError(unknown_choice("benchmark suite", str(name), choices))


def get_suite(name: str | Suite) -> Suite:
    """A suite with a fixed list of cases, by name (a :class:`Suite` is returned as it is).

    Parameters
    ----------
    name
        One of :func:`list_suites`, e.g. ``"train-v0"`` or ``"test-v0-quick"``, a
        fixed sample of a procedural suite, ``"train-proc-v0@64"``, or a suite file,
        ``"my-suite.toml"`` (:func:`resolve_suite`).

    Returns
    -------
    Suite

    Raises
    ------
    ParameterError
        Unknown name, with a suggestion and the valid choices; or the name of a
        procedural suite itself, which has no fixed list of cases (the message gives the
        ``@N`` form).
    """
    suite = resolve_suite(name)
    if isinstance(suite, ProceduralSuite):
        raise ParameterError(
            f"benchmark suite {suite.name!r} is procedural (a new case at every draw) and "
            f"has no fixed list of cases here; name the sample of its first N draws as "
            f"'{suite.sample_name(64)}' (N in 1..{MAX_SAMPLE_CASES})")
    return suite
