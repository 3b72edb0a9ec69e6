"""Procedural suites: versioned generators of benchmark cases (``train-proc-v0``).

A :class:`ProceduralSuite` draws a new :class:`~pneuma_gym.protocol.cases.Case` from a
draw index ``k`` (an integer in ``0 .. 2**63 - 1``): a family (uniformly, every family of
:data:`~pneuma_gym.protocol.tables.FAMILIES`), a scenario of that family with its
generator parameters drawn uniformly from the suite's documented ranges
(:data:`RANGES_V0`), a plant seed and a sensor seed from the split's ranges of
:data:`~pneuma_gym.protocol.tables.SEED_RANGES`. Draw ``k`` depends on ``k`` alone, so
the first N draws (:meth:`ProceduralSuite.sample`, named ``"train-proc-v0@N"`` by
:func:`~pneuma_gym.protocol.registry.resolve_suite`) are an ordinary frozen
:class:`~pneuma_gym.protocol.suite.Suite`, and an environment made with
``suite="train-proc-v0"`` plays draw ``k`` for a ``k`` its reset generator draws.

Drawn values are rounded: lengths to 0.1 mm, angles to 0.1 deg, frequencies to 0.001
Hz, times to 0.1 s. A duration is at least one period of the slowest component of the
draw (capped at the range's upper end). A draw whose legs would leave the family's limit
(+-30 mm, ``random-smooth`` +-45 mm, on the ``paper-rig`` radius) is drawn again from
the same generator; only ``multisine`` draws can, since the other ranges keep the legs
inside by construction. Physics level: nothing here imports gymnasium.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.errors import ParameterError, ScenarioError
from pneuma_gym.params import preset
from pneuma_gym.protocol.cases import Case, RealizedCase, realize
from pneuma_gym.protocol.suite import Suite
from pneuma_gym.protocol.tables import FAMILIES, RANDOMIZATION_V0, SEED_RANGES, SPLITS
from pneuma_gym.randomization import DomainRandomization

DRAW_INDEX_END = 2**63
"""Draw indices lie in ``0 .. DRAW_INDEX_END - 1``."""

MAX_SAMPLE_CASES = 10_000
"""The largest fixed sample ``<name>@N`` (N cases)."""

SAMPLE_SEPARATOR = "@"
"""``"train-proc-v0@64"``: the first 64 draws of ``train-proc-v0``."""

MAX_ATTEMPTS = 100
"""Redraws of one scenario whose legs leave the limit before the draw gives up."""

_DEG = math.pi / 180.0

Range = tuple[float, float]

# Units by the suffix of a range's key: (decimals of the drawn value, conversion to SI).
_UNITS: dict[str, tuple[int, Callable[[float], float]]] = {
    "_mm": (1, lambda mm: round(mm / 1000.0, 4)), "_deg": (1, lambda deg: deg * _DEG),
    "_hz": (3, float), "_s": (1, float),
}


def _unit(key: str) -> tuple[int, Callable[[float], float]] | None:
    """``(decimals, conversion to SI)`` of a real-valued key, None for an integer key."""
    for suffix, unit in _UNITS.items():
        if key.endswith(suffix):
            return unit
    return None


class _Draw:
    """The random numbers of one scenario draw: uniform values of the kind's ranges."""

    def __init__(self, rng: np.random.Generator, ranges: Mapping[str, Range]) -> None:
        self.rng = rng
        self.ranges = ranges

    def value(self, key: str) -> float:
        """A value of ``ranges[key]`` in the key's unit, rounded (integers inclusive)."""
        lo, hi = self.ranges[key]
        unit = _unit(key)
        if unit is None:
            return int(self.rng.integers(int(lo), int(hi) + 1))
        decimals = unit[0]
        return round(float(self.rng.uniform(lo, hi)), decimals)

    def si(self, key: str) -> float:
        """:meth:`value` converted to SI (m, rad, Hz, s)."""
        unit = _unit(key)
        assert unit is not None
        return unit[1](self.value(key))

    def duration(self, lowest_hz: float | None) -> float:
        """``duration_s`` of at least one period of ``lowest_hz`` (capped at the upper end
        of the range), s."""
        lo, hi = self.ranges["duration_s"]
        if lowest_hz is not None:
            lo = min(hi, max(lo, math.ceil(10.0 / lowest_hz - 1e-9) / 10.0))
        return round(float(self.rng.uniform(lo, hi)), 1)


def _square_or_sine(scenario: str, angle: bool) -> Callable[[_Draw], tuple[str, dict]]:
    key = "amplitude_deg" if angle else "amplitude_mm"

    def draw(d: _Draw) -> tuple[str, dict[str, Any]]:
        amplitude = d.si(key)
        frequency = d.value("frequency_hz")
        return scenario, {"amplitude": amplitude, "frequency_hz": frequency,
                          "duration_s": d.duration(frequency)}
    return draw


def _steps(d: _Draw) -> tuple[str, dict[str, Any]]:
    n = d.value("n_levels")
    inner = [d.si("level_mm") for _ in range(n - 2)]
    step_s = d.value("step_s")
    return "steps", {"levels": (0.0, *inner, 0.0), "step_s": step_s,
                     "duration_s": round(n * step_s, 1)}


_SINGLE = {0.1: "paper-single-0.1", 0.3: "paper-single-0.3", 0.5: "paper-single-0.5"}


def _paper_single(d: _Draw) -> tuple[str, dict[str, Any]]:
    amplitude = d.si("amplitude_mm")
    frequency = d.value("frequency_hz")
    nearest = min(_SINGLE, key=lambda f: abs(f - frequency))
    return _SINGLE[nearest], {"amplitude": amplitude, "frequency_hz": frequency,
                              "duration_s": d.duration(frequency)}


def _roll_heave(d: _Draw) -> tuple[str, dict[str, Any]]:
    tilt, tilt_f = d.si("tilt_amplitude_deg"), d.value("tilt_frequency_hz")
    h, h_f = d.si("h_amplitude_mm"), d.value("h_frequency_hz")
    return "roll-heave", {"tilt_amplitude_rad": tilt, "tilt_frequency_hz": tilt_f,
                          "h_amplitude_m": h, "h_frequency_hz": h_f,
                          "duration_s": d.duration(min(tilt_f, h_f))}


def _multisine(d: _Draw) -> tuple[str, dict[str, Any]]:
    components = []
    for channel, key in (("h", "h_total_mm"), ("alpha", "alpha_total_deg"),
                         ("beta", "beta_total_deg")):
        n = d.value(f"{channel}_components")
        tenths = round(d.value(key) * 10)  # the channel's total, in 0.1 mm or 0.1 deg
        weights = d.rng.uniform(0.2, 1.0, n)
        parts = [round(tenths * w / weights.sum()) for w in weights[:-1]]
        parts.append(tenths - sum(parts))  # the parts add up to the total exactly
        for part in parts:
            amplitude = _unit(key)[1](part / 10)  # type: ignore[index]
            components.append((channel, amplitude, d.value("frequency_hz")))
    lowest = min(f for _, _, f in components)
    return "multisine", {"components": tuple(components), "duration_s": d.duration(lowest)}


def _roll_pitch(d: _Draw) -> tuple[str, dict[str, Any]]:
    amplitude = d.si("amplitude_deg")
    fa, fb = d.value("frequency_alpha_hz"), d.value("frequency_beta_hz")
    return "roll-pitch", {"amplitude_rad": amplitude, "frequency_alpha_hz": fa,
                          "frequency_beta_hz": fb, "duration_s": d.duration(min(fa, fb))}


def _random_smooth(d: _Draw) -> tuple[str, dict[str, Any]]:
    return "random-smooth", {"seed": d.value("seed"), "duration_s": d.duration(None)}


_KINDS: Mapping[str, tuple[Callable[[_Draw], tuple[str, dict]], tuple[str, ...]]] = {
    "paper-heave": (_square_or_sine("paper-heave", False),
                    ("amplitude_mm", "frequency_hz", "duration_s")),
    "heave-sine": (_square_or_sine("heave-sine", False),
                   ("amplitude_mm", "frequency_hz", "duration_s")),
    "steps": (_steps, ("n_levels", "level_mm", "step_s")),
    "paper-single": (_paper_single, ("amplitude_mm", "frequency_hz", "duration_s")),
    "roll": (_square_or_sine("roll", True), ("amplitude_deg", "frequency_hz", "duration_s")),
    "pitch": (_square_or_sine("pitch", True), ("amplitude_deg", "frequency_hz", "duration_s")),
    "pitch-square": (_square_or_sine("pitch-square", True),
                     ("amplitude_deg", "frequency_hz", "duration_s")),
    "roll-heave": (_roll_heave, ("tilt_amplitude_deg", "tilt_frequency_hz", "h_amplitude_mm",
                                 "h_frequency_hz", "duration_s")),
    "multisine": (_multisine, ("h_components", "h_total_mm", "alpha_components",
                               "alpha_total_deg", "beta_components", "beta_total_deg",
                               "frequency_hz", "duration_s")),
    "roll-pitch": (_roll_pitch, ("amplitude_deg", "frequency_alpha_hz", "frequency_beta_hz",
                                 "duration_s")),
    "random-smooth": (_random_smooth, ("seed", "duration_s")),
}
"""Draw kind -> (its draw function, the keys of its ranges). A kind draws one registered
scenario (``paper-single``: the one of ``paper-single-0.1/0.3/0.5`` nearest the drawn
frequency) with overrides."""


def _frozen(mapping: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping))


FAMILY_KINDS_V0: Mapping[str, tuple[str, ...]] = _frozen({
    "heave": ("paper-heave", "heave-sine", "steps"),
    "single-cylinder": ("paper-single",),
    "roll": ("roll",),
    "pitch": ("pitch",),
    "roll-heave": ("roll-heave",),
    "pitch-square": ("pitch-square",),
    "multisine": ("multisine", "roll-pitch"),
    "random-smooth": ("random-smooth",),
})
"""Family -> the draw kinds of ``train-proc-v0``, one drawn uniformly."""

RANGES_V0: Mapping[str, Mapping[str, Range]] = _frozen({
    "paper-heave": _frozen({"amplitude_mm": (10.0, 30.0), "frequency_hz": (0.06, 0.25),
                            "duration_s": (5.0, 20.0)}),
    "heave-sine": _frozen({"amplitude_mm": (10.0, 30.0), "frequency_hz": (0.1, 0.4),
                           "duration_s": (5.0, 20.0)}),
    "steps": _frozen({"n_levels": (4, 6), "level_mm": (-30.0, 30.0), "step_s": (1.5, 3.0)}),
    "paper-single": _frozen({"amplitude_mm": (10.0, 30.0), "frequency_hz": (0.1, 0.5),
                             "duration_s": (5.0, 20.0)}),
    "roll": _frozen({"amplitude_deg": (4.0, 12.0), "frequency_hz": (0.15, 0.35),
                     "duration_s": (5.0, 20.0)}),
    "pitch": _frozen({"amplitude_deg": (4.0, 12.0), "frequency_hz": (0.15, 0.35),
                      "duration_s": (5.0, 20.0)}),
    "pitch-square": _frozen({"amplitude_deg": (4.0, 10.0), "frequency_hz": (0.1, 0.3),
                             "duration_s": (5.0, 20.0)}),
    "roll-heave": _frozen({"tilt_amplitude_deg": (4.0, 10.0), "tilt_frequency_hz": (0.15, 0.35),
                           "h_amplitude_mm": (5.0, 15.0), "h_frequency_hz": (0.05, 0.25),
                           "duration_s": (5.0, 20.0)}),
    "multisine": _frozen({"h_components": (2, 3), "h_total_mm": (8.0, 17.5),
                          "alpha_components": (1, 2), "alpha_total_deg": (5.0, 9.0),
                          "beta_components": (1, 2), "beta_total_deg": (5.0, 9.0),
                          "frequency_hz": (0.1, 0.85), "duration_s": (5.0, 20.0)}),
    "roll-pitch": _frozen({"amplitude_deg": (6.0, 12.0), "frequency_alpha_hz": (0.15, 0.3),
                           "frequency_beta_hz": (0.15, 0.3), "duration_s": (5.0, 20.0)}),
    "random-smooth": _frozen({"seed": (0, 999), "duration_s": (5.0, 20.0)}),
})
"""The per-kind ranges of ``train-proc-v0`` (closed, uniform; units by the key's suffix:
``_mm``, ``_deg``, ``_hz``, ``_s``; integers otherwise). They cover every case of
``val-v0`` and ``test-v0`` (tested); ``docs/benchmark-protocol.md`` has them as a table."""

LEG_LIMITS_MM_V0: Mapping[str, float] = _frozen(
    {family: (45.0 if family == "random-smooth" else 30.0) for family in FAMILIES})
"""Family -> the limit of every leg demand from mid-stroke, mm, of ``train-proc-v0``."""

TRAIN_PROC_ENTROPY_V0 = 0x7472_6169_6E2D_7072_6F63  # "train-proc"
"""Entropy of the draws: draw ``k`` uses ``default_rng(SeedSequence(entropy,
spawn_key=(k,)))``, so its numbers share no stream with a plant or scenario seed."""


def _check_int(name: str, value: Any, lo: int, hi: int) -> int:
    if (isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer))
            or not lo <= value <= hi):
        raise ParameterError(f"{name} must be an integer in {lo}..{hi}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class ProceduralSuite:
    """A versioned generator of cases of one split: draw ``k`` is a function of ``k``.

    Attributes
    ----------
    name : str
        ``"<split>-proc-<version>"``, e.g. ``"train-proc-v0"``.
    version : str
        e.g. ``"v0"``; changing the generator means a new version.
    split : str
        One of :data:`SPLITS`; every seed drawn lies in the split's ranges.
    description : str
        One line on what the suite is for.
    family_kinds : mapping of str to tuple of str
        Family -> draw kinds (keys of ``ranges``); the family is drawn uniformly among
        all of :data:`FAMILIES`, then one of its kinds uniformly.
    ranges : mapping of str to mapping of str to (lo, hi)
        Draw kind -> parameter -> closed range, in the unit the key's suffix names.
    leg_limits_mm : mapping of str to float
        Family -> bound of every leg demand, mm (a draw beyond it is drawn again).
    entropy : int
        Entropy of the draws' ``numpy.random.SeedSequence``.
    randomization : DomainRandomization
        Ranges of the plant draws.
    plant : str
        Base plant preset of every case.

    Raises
    ------
    ParameterError
        An inconsistent name, a family or kind missing or unknown, a range key missing
        or unknown, a range with lo > hi or off its rounding grid, or a scenario seed
        range outside the split's.
    """

    name: str
    version: str
    split: str
    description: str
    family_kinds: Mapping[str, tuple[str, ...]] = field(
        default_factory=lambda: FAMILY_KINDS_V0, repr=False)
    ranges: Mapping[str, Mapping[str, Range]] = field(
        default_factory=lambda: RANGES_V0, repr=False)
    leg_limits_mm: Mapping[str, float] = field(
        default_factory=lambda: LEG_LIMITS_MM_V0, repr=False)
    entropy: int = TRAIN_PROC_ENTROPY_V0
    randomization: DomainRandomization = field(default=RANDOMIZATION_V0, repr=False)
    plant: str = "paper-rig"

    def __post_init__(self) -> None:
        # read-only copies (a caller's dict cannot change the generator afterwards)
        object.__setattr__(self, "family_kinds", _frozen(
            {f: tuple(k) for f, k in self.family_kinds.items()}))
        object.__setattr__(self, "ranges", _frozen(
            {k: _frozen({key: tuple(r) for key, r in v.items()})
             for k, v in self.ranges.items()}))
        object.__setattr__(self, "leg_limits_mm", _frozen(dict(self.leg_limits_mm)))
        if self.split not in SPLITS:
            raise ParameterError(f"procedural suite {self.name!r}: split {self.split!r} "
                                 f"must be one of {', '.join(SPLITS)}")
        expected = f"{self.split}-proc-{self.version}"
        if self.name != expected:
            raise ParameterError(f"procedural suite name {self.name!r} must be {expected!r}")
        where = f"procedural suite {self.name!r}"
        if list(self.family_kinds) != list(FAMILIES):
            raise ParameterError(f"{where}: families must be {', '.join(FAMILIES)} in that "
                                 f"order, got {', '.join(self.family_kinds)}")
        kinds = [k for ks in self.family_kinds.values() for k in ks]
        if not all(ks for ks in self.family_kinds.values()) or set(kinds) != set(self.ranges):
            raise ParameterError(f"{where}: every family needs a kind and every kind ranges; "
                                 f"kinds {sorted(kinds)}, ranges {sorted(self.ranges)}")
        for kind in kinds:
            if kind not in _KINDS:
                raise ParameterError(f"{where}: unknown draw kind {kind!r}; valid choices: "
                                     f"{', '.join(_KINDS)}")
            self._check_ranges(kind, where)
        if set(self.leg_limits_mm) != set(FAMILIES):
            raise ParameterError(f"{where}: leg_limits_mm needs every family")

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickle through plain dicts (a mapping proxy cannot be pickled)."""
        return (type(self), (
            self.name, self.version, self.split, self.description, dict(self.family_kinds),
            {k: dict(v) for k, v in self.ranges.items()}, dict(self.leg_limits_mm),
            self.entropy, self.randomization, self.plant))

    def _check_ranges(self, kind: str, where: str) -> None:
        keys = _KINDS[kind][1]
        given = self.ranges[kind]
        if set(given) != set(keys):
            raise ParameterError(f"{where}: kind {kind!r} needs ranges of exactly "
                                 f"{', '.join(keys)}, got {', '.join(given)}")
        for key, (lo, hi) in given.items():
            unit = _unit(key)
            grid = unit[0] if unit else 0
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi
                    and round(lo, grid) == lo and round(hi, grid) == hi):
                raise ParameterError(f"{where}: range {kind}.{key} = ({lo}, {hi}) must be "
                                     f"finite with lo <= hi, on a grid of {grid} decimals")
        if kind == "random-smooth":
            allowed = SEED_RANGES[self.split]["scenario"]
            lo, hi = given["seed"]
            if not (allowed.start <= lo and hi < allowed.stop):
                raise ParameterError(f"{where}: random-smooth seeds ({lo}, {hi}) must lie in "
                                     f"the {self.split} range {allowed.start}.."
                                     f"{allowed.stop - 1}")

    # --- draws --------------------------------------------------------------------
    def _rng(self, index: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(self.entropy, spawn_key=(index,)))

    def _scenario(self, family: str, kind: str, rng: np.random.Generator
                  ) -> tuple[str, dict[str, Any]]:
        """A scenario draw of ``kind`` whose legs stay within the family's limit."""
        base = preset(self.plant)
        limit = self.leg_limits_mm[family] * 1e-3
        draw = _Draw(rng, self.ranges[kind])
        for _ in range(MAX_ATTEMPTS):
            name, overrides = _KINDS[kind][0](draw)
            try:
                scenarios.get_scenario(name, **overrides).sample(
                    1e-3, base.geometry.radius, stroke_limit_m=limit)
            except ScenarioError:
                continue  # the legs would leave the limit: draw again
            return name, overrides
        raise ParameterError(f"procedural suite {self.name!r}: {MAX_ATTEMPTS} draws of kind "
                             f"{kind!r} all left the +-{limit * 1e3:g} mm leg limit; narrow "
                             "its ranges")

    def case(self, index: int) -> Case:
        """Draw ``index``: family, scenario and overrides, plant and sensor seeds.

        Parameters
        ----------
        index
            Draw index, an integer in ``0 .. DRAW_INDEX_END - 1``.

        Returns
        -------
        Case
            ``case_id`` ``"proc-<index>"`` (4 digits at least), the plant and sensor
            seeds uniform in the split's ranges of :data:`SEED_RANGES`.

        Raises
        ------
        ParameterError
            ``index`` not an integer in range.
        """
        index = _check_int("draw index", index, 0, DRAW_INDEX_END - 1)
        rng = self._rng(index)
        families = list(self.family_kinds)
        family = families[int(rng.integers(len(families)))]
        kinds = self.family_kinds[family]
        kind = kinds[int(rng.integers(len(kinds)))] if len(kinds) > 1 else kinds[0]
        scenario, overrides = self._scenario(family, kind, rng)
        seeds = SEED_RANGES[self.split]
        plant_seed = int(rng.integers(seeds["plant"].start, seeds["plant"].stop))
        sensor_seed = int(rng.integers(seeds["sensor"].start, seeds["sensor"].stop))
        return Case(case_id=f"proc-{index:04d}", family=family, scenario=scenario,
                    overrides=overrides, plant_seed=plant_seed, sensor_seed=sensor_seed,
                    plant=self.plant)

    def realize(self, index: int) -> RealizedCase:
        """Draw ``index`` realised (:func:`~pneuma_gym.protocol.cases.realize`)."""
        return realize(self.case(index), self.randomization)

    def sample_name(self, n: int) -> str:
        """``"<name>@<n>"``, the name of :meth:`sample` ``(n)``."""
        return f"{self.name}{SAMPLE_SEPARATOR}{n}"

    def sample(self, n: int) -> Suite:
        """The first ``n`` draws as a frozen suite.

        Parameters
        ----------
        n
            Number of cases, ``1 .. MAX_SAMPLE_CASES``.

        Returns
        -------
        Suite
            Named :meth:`sample_name`, ``generator`` = this suite's name, cases
            ``proc-0000 .. proc-<n-1>`` = draws ``0 .. n - 1``.

        Raises
        ------
        ParameterError
            ``n`` not an integer in range.
        """
        n = _check_int(f"the number of cases of a sample of {self.name!r}", n, 1,
                       MAX_SAMPLE_CASES)
        return Suite(name=self.sample_name(n), version=self.version, split=self.split,
                     cases=tuple(self.case(k) for k in range(n)),
                     description=f"the first {n} draws of {self.name}: {self.description}",
                     randomization=self.randomization, generator=self.name)


def train_proc_v0() -> ProceduralSuite:
    """The ``train-proc-v0`` generator: every family, the ranges of :data:`RANGES_V0`."""
    return ProceduralSuite(
        name="train-proc-v0", version="v0", split="train",
        description=("training contexts: every family, randomised amplitudes, periods, "
                     "steps and durations, randomised plants"))
