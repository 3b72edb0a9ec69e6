"""The fixed tables of the benchmark protocol: splits, seed ranges, families, randomisation.

One place for the numbers that decide which seeds, scenarios and plant draws a split may
use; :mod:`pneuma_gym.protocol.cases` and :mod:`pneuma_gym.protocol.suite` check against
them.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from pneuma_gym.randomization import DomainRandomization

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
