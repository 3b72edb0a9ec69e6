"""The frozen benchmark protocol: named, versioned train / validation / test suites.

A suite (:class:`Suite`) is a list of cases (:class:`Case`: a registered scenario with
overrides, a plant seed or the nominal preset, a sensor seed). Registered suites
(:func:`list_suites`, :func:`get_suite`): ``train-v0`` (tuning, RL training), ``val-v0``
(model selection), ``test-v0`` (reporting), and their quick variants ``train-v0-quick``,
``val-v0-quick``, ``test-v0-quick`` (a few shortened cases of the parent, same seeds).
The procedural suite ``train-proc-v0`` (:class:`ProceduralSuite`, :func:`resolve_suite`)
draws a new training case per draw index; ``"train-proc-v0@64"`` names the fixed suite of
its first 64 draws. A suite file (``"my-suite.toml"``, :func:`load_suite`,
:class:`UserSuite`) lists cases of the user's own trajectory files and plant files and is
accepted wherever a suite name is.
The splits draw scenario, plant and sensor seeds from the disjoint ranges of
:data:`SEED_RANGES`, so training and evaluation seeds never meet. Every suite has a
committed fingerprint (:mod:`pneuma_gym.protocol.fingerprints`); changing a suite means
a new version name.

>>> from pneuma_gym import protocol
>>> case = protocol.get_suite("train-v0").realize(0)   # scenario, plant, sensor seed
>>> case.scenario.name, case.sensor_seed
('paper-heave', 5000)
>>> ev = protocol.evaluate_suite("cooperative", [40, 20, 40, 10], "train-v0-quick")
>>> ev.case_ids, ev.per_case.shape                      # one gain vector, three cases
(('heave-square', 'roll-heave', 'random-smooth'), (1, 3))

Modules
    :mod:`~pneuma_gym.protocol.tables` (splits, seed ranges, families, randomisation),
    :mod:`~pneuma_gym.protocol.cases` (the case record and its realisation),
    :mod:`~pneuma_gym.protocol.suite` (the suite record, quick variants),
    :mod:`~pneuma_gym.protocol.procedural` (procedural suites and their v0 ranges),
    :mod:`~pneuma_gym.protocol.user_suites` (suite files of the user's trajectories and
    plants),
    :mod:`~pneuma_gym.protocol.registry` (the v0 definitions, :func:`resolve_suite`,
    :func:`get_suite`),
    :mod:`~pneuma_gym.protocol.fingerprints` (hashing and the committed values),
    :mod:`~pneuma_gym.protocol.suite_evaluation` (:func:`evaluate_suite`).
    See ``docs/benchmark-protocol.md``.
"""

from pneuma_gym.protocol.cases import Case, RealizedCase, realize
from pneuma_gym.protocol.fingerprints import (
    FROZEN_FINGERPRINTS,
    FrozenSuiteError,
    check_frozen,
    check_unchanged,
    fingerprint,
    procedural_record,
    suite_provenance,
    suite_record,
)
from pneuma_gym.protocol.procedural import MAX_SAMPLE_CASES, ProceduralSuite
from pneuma_gym.protocol.registry import (
    PROCEDURAL_SUITES,
    SUITES,
    VERSION,
    get_suite,
    list_procedural_suites,
    list_suites,
    resolve_suite,
)
from pneuma_gym.protocol.suite import Suite, quick_variant, suite_name
from pneuma_gym.protocol.suite_evaluation import SuiteEvaluation, evaluate_suite
from pneuma_gym.protocol.tables import (
    FAMILIES,
    FAMILY_GROUPS,
    RANDOMIZATION_V0,
    SEED_KINDS,
    SEED_RANGES,
    SPLITS,
)
from pneuma_gym.protocol.user_suites import (
    USER_FAMILY,
    UserCase,
    UserSuite,
    changed_files,
    is_suite_file,
    load_suite,
    suite_text,
)

__all__ = [
    "FAMILIES",
    "FAMILY_GROUPS",
    "FROZEN_FINGERPRINTS",
    "MAX_SAMPLE_CASES",
    "PROCEDURAL_SUITES",
    "RANDOMIZATION_V0",
    "SEED_KINDS",
    "SEED_RANGES",
    "SPLITS",
    "SUITES",
    "USER_FAMILY",
    "VERSION",
    "Case",
    "FrozenSuiteError",
    "ProceduralSuite",
    "RealizedCase",
    "Suite",
    "SuiteEvaluation",
    "UserCase",
    "UserSuite",
    "changed_files",
    "check_frozen",
    "check_unchanged",
    "evaluate_suite",
    "fingerprint",
    "get_suite",
    "is_suite_file",
    "list_procedural_suites",
    "list_suites",
    "load_suite",
    "procedural_record",
    "quick_variant",
    "realize",
    "resolve_suite",
    "suite_name",
    "suite_provenance",
    "suite_record",
    "suite_text",
]
