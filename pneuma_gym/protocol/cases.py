"""Benchmark cases: the :class:`Case` record and its realisation.

A :class:`Case` names a registered scenario with overrides, a base plant preset, a plant
seed (``None`` for the nominal preset) and a sensor-noise seed. :func:`realize` turns a
case into what a rollout needs (:class:`RealizedCase`: the
:class:`~pneuma_gym.scenarios.Scenario`, the :class:`~pneuma_gym.params.PlantParams` and
the sensor seed). Physics level: nothing here imports gymnasium.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.params import PRESETS, PlantParams, preset
from pneuma_gym.plant.openloop import platform_seeds
from pneuma_gym.protocol.tables import FAMILIES, RANDOMIZATION_V0
from pneuma_gym.randomization import DomainRandomization, randomized_plants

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

    def base_plant(self) -> PlantParams:
        """The plant the case's plant seed draws around: the preset ``plant``, s.t.
        ``plant_seed = None`` realises it as it is."""
        return preset(self.plant)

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
        preset itself when ``plant_seed`` is None (for a case of a suite file,
        :class:`~pneuma_gym.protocol.user_suites.UserCase`, the plant file's parameters
        take the preset's place: :meth:`Case.base_plant`).
    """
    base = case.base_plant()
    plant = (base if case.plant_seed is None
             else randomized_plants(base, 1, case.plant_seed, randomization)[0])
    return RealizedCase(case=case, scenario=case.build_scenario(), plant=plant,
                        sensor_seed=case.sensor_seed)
