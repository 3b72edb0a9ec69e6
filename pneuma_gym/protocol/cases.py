"""Benchmark cases and suites: the records, the seed table and the realisation of a case.

A :class:`Case` names a registered scenario with overrides, a base plant preset and a
plant seed (``None`` for the nominal preset) and a sensor-noise seed. A :class:`Suite` is a
named, versioned tuple of cases belonging to one split (``train``, ``val`` or ``test``);
its construction checks that every seed lies in the split's declared range of
:data:`SEED_RANGES`, so suites of different splits cannot share a seed. :func:`realize`
turns a case into what a rollout needs (:class:`RealizedCase`: the
:class:`~pneuma_gym.scenarios.Scenario`, the :class:`~pneuma_gym.params.PlantParams` and
the sensor seed). Physics level: nothing here imports gymnasium.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.params import PRESETS, PlantParams, preset
from pneuma_gym.plant.openloop import platform_seeds
from pneuma_gym.randomization import DomainRandomization, randomized_plants

SPLITS: tuple[str, ...] = ("train", "val", "test")
"""The three splits: tuners and agents learn on ``train``, select on ``val``, report on
``test``."""

SEED_KINDS: tuple[str, ...] = ("scenario", "plant", "sensor")
"""What a seed seeds: a scenario generator (``random-smooth``), a plant draw, sensor noise."""

SEED_RANGES: Mapping[str, Mapping[str, range]] = MappingProxyType({
    "train": MappingProxyType({"scenario": range(0, 1_000), "plant": range(1_000, 5_000),
                               "sensor": range(5_000, 10_000)}),
    "val": MappingProxyType({"scenario": range(10_000, 11_000),
                             "plant": range(11_000, 15_000),
                             "sensor": range(15_000, 20_000)}),
    "test": MappingProxyType({"scenario": range(20_000, 21_000),
                              "plant": range(21_000, 25_000),
                              "sensor": range(25_000, 30_000)}),
})
"""The one table of seed ranges: split -> seed kind -> range; the nine ranges are disjoint.

Each split owns a block of 10 000 seeds, split again by kind, so that no two random
streams of a suite start from the same seed (a ``random-smooth`` scenario and a plant
drawn from the same seed would use the same uniform numbers). The ``train`` scenario seeds
lie below :data:`pneuma_gym.scenarios.EVAL_SEED_START`, so
:func:`pneuma_gym.scenarios.seed_split` agrees that they are training seeds and calls
every ``val`` and ``test`` scenario seed an evaluation seed.
"""

FAMILIES: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "heave": ("paper-heave", "heave-sine", "steps"),
    "single-cylinder": ("paper-single-0.1", "paper-single-0.3", "paper-single-0.5"),
    "roll": ("roll",),
    "pitch": ("pitch",),
    "roll-heave": ("roll-heave",),
    "pitch-square": ("pitch-square",),
    "multisine": ("multisine", "roll-pitch"),
    "random-smooth": ("random-smooth",),
})
"""Scenario families -> the registered scenarios a case of that family may start from."""

FAMILY_GROUPS: Mapping[str, str] = MappingProxyType({
    "heave": "heave", "single-cylinder": "single-cylinder", "roll": "differential",
    "pitch": "differential", "roll-heave": "differential", "pitch-square": "differential",
    "multisine": "differential", "random-smooth": "differential",
})
"""Family -> group: the heave tests, the paper's single-cylinder tests, differential motion."""

RANDOMIZATION_V0 = DomainRandomization(
    friction_scale=(0.7, 1.3), viscous_scale=(0.7, 1.3), null_offset=(-0.02, 0.02),
    dead_volume_scale=(0.8, 1.25), payload=(0.0, 0.5), supply_pressure=(6.5e5, 7.5e5),
    position_noise_scale=(0.5, 2.0),
)
"""The plant randomisation of the v0 suites, pinned here (equal today to the defaults of
:class:`~pneuma_gym.randomization.DomainRandomization`), so that a later change of those
defaults cannot change a v0 suite."""

OverrideValue = float | int | str | tuple[Any, ...]


def _freeze(value: Any, where: str) -> OverrideValue:
    """An override value as an immutable, hashable value (lists become tuples)."""
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(item, where) for item in value)
    if isinstance(value, (bool, str, numbers.Real)):
        return value
    raise ParameterError(
        f"{where}: override values must be numbers, strings or sequences of them, "
        f"got {value!r}"
    )


def _seed(name: str, value: Any, where: str, *, optional: bool = False) -> int | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        kind = "an integer >= 0 or None" if optional else "an integer >= 0"
        raise ParameterError(f"{where}: {name} must be {kind}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Case:
    """One benchmark case: a scenario, a plant and a sensor-noise seed.

    Attributes
    ----------
    case_id : str
        Name of the case, unique within its suite (e.g. ``"roll"``).
    family : str
        One of :data:`FAMILIES`.
    scenario : str
        A registered scenario name allowed for the family
        (:func:`pneuma_gym.scenarios.list_scenarios`).
    overrides : tuple of (str, value) pairs
        Overrides of the scenario's ``duration_s`` and generator parameters, sorted by
        key; a mapping is accepted and converted. A scenario with a ``seed`` parameter
        (``random-smooth``) must be given its seed here.
    plant_seed : int or None
        Seed of the plant drawn around ``plant``; ``None`` takes the preset itself.
    sensor_seed : int
        Seed of the sensor noise, as ``pneuma_gym.simulate(seed=...)`` takes it.
    plant : str
        Base plant preset (:data:`pneuma_gym.params.PRESETS`), default ``"paper-rig"``.

    Raises
    ------
    ParameterError
        Unknown family or preset, a scenario not in the family, a bad seed, a missing
        ``seed`` override, or an unsupported override value.
    ScenarioError
        An unknown scenario name or override key, or an invalid override value.
    """

    case_id: str
    family: str
    scenario: str
    overrides: tuple[tuple[str, OverrideValue], ...] = ()
    plant_seed: int | None = None
    sensor_seed: int = 0
    plant: str = "paper-rig"

    def __post_init__(self) -> None:
        if not isinstance(self.case_id, str) or not self.case_id:
            raise ParameterError(f"case_id must be a non-empty string, got {self.case_id!r}")
        where = f"case {self.case_id!r}"
        if self.family not in FAMILIES:
            raise ParameterError(f"{where}: " + unknown_choice("family", str(self.family),
                                                                FAMILIES))
        allowed = FAMILIES[self.family]
        if self.scenario not in allowed:
            raise ParameterError(
                f"{where}: scenario {self.scenario!r} is not in family {self.family!r}; "
                f"valid choices: {', '.join(allowed)}"
            )
        if self.plant not in PRESETS:
            raise ParameterError(f"{where}: " + unknown_choice("plant preset", str(self.plant),
                                                                PRESETS))
        pairs = (self.overrides.items() if isinstance(self.overrides, Mapping)
                 else self.overrides)
        frozen = tuple(sorted((str(key), _freeze(value, where)) for key, value in pairs))
        object.__setattr__(self, "overrides", frozen)
        object.__setattr__(self, "plant_seed",
                           _seed("plant_seed", self.plant_seed, where, optional=True))
        object.__setattr__(self, "sensor_seed", _seed("sensor_seed", self.sensor_seed, where))
        base = scenarios.get_scenario(self.scenario)  # unknown names raise here
        if "seed" in base.params and "seed" not in self.override_dict:
            raise ParameterError(
                f"{where}: scenario {self.scenario!r} is seeded; give its seed as an override"
            )
        if "seed" in self.override_dict:
            _seed("scenario seed", self.override_dict["seed"], where)
        self.build_scenario()  # validates the override keys and values now

    @property
    def override_dict(self) -> dict[str, OverrideValue]:
        """The overrides as a new dict."""
        return dict(self.overrides)

    @property
    def scenario_seed(self) -> int | None:
        """The scenario's ``seed`` override, or ``None`` for a deterministic scenario."""
        seed = self.override_dict.get("seed")
        return None if seed is None else int(seed)

    def seeds(self) -> dict[str, int | None]:
        """The case's seeds by kind (:data:`SEED_KINDS`); ``None`` where there is none."""
        return {"scenario": self.scenario_seed, "plant": self.plant_seed,
                "sensor": self.sensor_seed}

    def build_scenario(self) -> scenarios.Scenario:
        """The case's :class:`~pneuma_gym.scenarios.Scenario` (registry entry + overrides).

        Returns
        -------
        Scenario
            ``pneuma_gym.scenarios.get_scenario(scenario, **overrides)``.
        """
        return scenarios.get_scenario(self.scenario, **self.override_dict)

    def with_duration(self, duration_s: float) -> Case:
        """The same case (id, seeds, plant) with its duration overridden, s."""
        return dataclasses.replace(
            self, overrides=(*[(k, v) for k, v in self.overrides if k != "duration_s"],
                             ("duration_s", float(duration_s))))


@dataclass(frozen=True, eq=False)
class RealizedCase:
    """What a rollout of a case needs.

    Attributes
    ----------
    case : Case
        The case realised.
    scenario : Scenario
        Its demand trajectory.
    plant : PlantParams
        The nominal preset or the plant drawn from ``case.plant_seed``.
    sensor_seed : int
        The sensor-noise seed, as ``pneuma_gym.simulate(seed=...)`` and
        ``pneuma_gym.evaluate(seed=...)`` take it.
    """

    case: Case
    scenario: scenarios.Scenario
    plant: PlantParams
    sensor_seed: int

    @property
    def noise_seed(self) -> np.uint64:
        """The kernel's per-platform noise seed derived from ``sensor_seed``.

        The value ``simulate(seed=sensor_seed)`` and a one-plant ``evaluate`` give the
        compiled loop; an environment episode that uses it sees the same noise.
        """
        return np.uint64(platform_seeds(self.sensor_seed, 1)[0])

    def demand(self, dt: float = 1e-3) -> scenarios.Demand:
        """The sampled demand on the control grid, as :func:`pneuma_gym.simulate` samples it.

        Parameters
        ----------
        dt
            Control period, s (default 1 ms, the default ``Solver().control_period``).

        Returns
        -------
        Demand
            Sampled with the plant's radius and half-stroke as the stroke limit.
        """
        return self.scenario.sample(dt, radius=self.plant.geometry.radius,
                                    stroke_limit_m=self.plant.cylinder.half_stroke)


def realize(case: Case, randomization: DomainRandomization = RANDOMIZATION_V0) -> RealizedCase:
    """Build a case's scenario and plant.

    Parameters
    ----------
    case
        The case.
    randomization
        Ranges of the plant draw (default :data:`RANDOMIZATION_V0`).

    Returns
    -------
    RealizedCase
        The plant is ``randomized_plants(preset(case.plant), 1, case.plant_seed,
        randomization)[0]`` (one draw from ``numpy.random.default_rng(plant_seed)``), or the
        preset itself when ``plant_seed`` is None.
    """
    base = preset(case.plant)
    plant = (base if case.plant_seed is None
             else randomized_plants(base, 1, case.plant_seed, randomization)[0])
    return RealizedCase(case=case, scenario=case.build_scenario(), plant=plant,
                        sensor_seed=case.sensor_seed)


def suite_name(split: str, version: str, quick: bool = False) -> str:
    """``"<split>-<version>"``, with ``"-quick"`` appended for a quick variant."""
    return f"{split}-{version}" + ("-quick" if quick else "")


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of cases of one split.

    Attributes
    ----------
    name : str
        :func:`suite_name` of split, version and quick, e.g. ``"train-v0-quick"``.
    version : str
        e.g. ``"v0"``; changing a suite means a new version.
    split : str
        One of :data:`SPLITS`.
    cases : tuple of Case
        At least one; ids unique.
    quick : bool
        A quick variant: a few of the full suite's cases, shortened.
    description : str
        One line on what the suite is for.
    randomization : DomainRandomization
        Ranges of the plant draws.

    Raises
    ------
    ParameterError
        Inconsistent name, unknown split, no cases, repeated case ids, or a seed outside
        the split's range in :data:`SEED_RANGES` (the message names the case, the seed and
        the range).
    """

    name: str
    version: str
    split: str
    cases: tuple[Case, ...]
    quick: bool = False
    description: str = ""
    randomization: DomainRandomization = field(default=RANDOMIZATION_V0, repr=False)

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ParameterError(unknown_choice("split", str(self.split), SPLITS))
        expected = suite_name(self.split, self.version, self.quick)
        if self.name != expected:
            raise ParameterError(
                f"suite name {self.name!r} must be {expected!r} (split-version[-quick])"
            )
        cases = tuple(self.cases)
        if not cases or not all(isinstance(c, Case) for c in cases):
            raise ParameterError(f"suite {self.name!r} needs a non-empty sequence of Case")
        ids = [c.case_id for c in cases]
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            raise ParameterError(f"suite {self.name!r}: repeated case ids {repeated}")
        for case in cases:
            for kind, seed in case.seeds().items():
                allowed = SEED_RANGES[self.split][kind]
                if seed is not None and seed not in allowed:
                    raise ParameterError(
                        f"suite {self.name!r}, case {case.case_id!r}: {kind} seed {seed} is "
                        f"outside the {self.split} range {allowed.start}..{allowed.stop - 1}"
                    )
        object.__setattr__(self, "cases", cases)

    def __len__(self) -> int:
        return len(self.cases)

    def __iter__(self) -> Iterator[Case]:
        return iter(self.cases)

    @property
    def case_ids(self) -> tuple[str, ...]:
        """The case ids, in suite order."""
        return tuple(c.case_id for c in self.cases)

    @property
    def families(self) -> tuple[str, ...]:
        """The families present, in :data:`FAMILIES` order."""
        present = {c.family for c in self.cases}
        return tuple(f for f in FAMILIES if f in present)

    @property
    def duration_s(self) -> float:
        """Total simulated time of one pass over the suite, s."""
        return float(sum(c.build_scenario().duration_s for c in self.cases))

    def realize(self, index: int) -> RealizedCase:
        """Case ``index`` realised (:func:`realize` with the suite's randomisation).

        Parameters
        ----------
        index
            ``0 <= index < len(suite)``.

        Returns
        -------
        RealizedCase

        Raises
        ------
        ParameterError
            ``index`` out of range.
        """
        if (isinstance(index, bool) or not isinstance(index, numbers.Integral)
                or not 0 <= index < len(self.cases)):
            raise ParameterError(
                f"case index {index!r} out of range for suite {self.name!r} "
                f"(0..{len(self.cases) - 1})"
            )
        return realize(self.cases[int(index)], self.randomization)

    def realize_all(self) -> list[RealizedCase]:
        """Every case realised, in suite order."""
        return [realize(c, self.randomization) for c in self.cases]


def quick_variant(parent: Suite, picks: Sequence[tuple[str, float]],
                  description: str = "") -> Suite:
    """A quick suite: some of ``parent``'s cases, same ids and seeds, shorter.

    Parameters
    ----------
    parent
        A full suite.
    picks
        ``(case_id, duration_s)`` pairs, durations in s.
    description
        One line on the variant.

    Returns
    -------
    Suite
        Named ``suite_name(parent.split, parent.version, quick=True)``.

    Raises
    ------
    ParameterError
        A case id that ``parent`` lacks (with the valid ones).
    """
    by_id = {c.case_id: c for c in parent.cases}
    cases = []
    for case_id, duration_s in picks:
        if case_id not in by_id:
            raise ParameterError(unknown_choice(f"case of suite {parent.name!r}", case_id,
                                                by_id))
        cases.append(by_id[case_id].with_duration(duration_s))
    return Suite(name=suite_name(parent.split, parent.version, quick=True),
                 version=parent.version, split=parent.split, cases=tuple(cases), quick=True,
                 description=description, randomization=parent.randomization)
