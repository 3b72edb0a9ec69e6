"""Tests of pneuma_gym.protocol: the frozen benchmark suites."""

from __future__ import annotations

import ast
import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

import pneuma_gym
from pneuma_gym import protocol, scenarios
from pneuma_gym.errors import ParameterError, ScenarioError
from pneuma_gym.params import preset, to_dict
from pneuma_gym.plant.openloop import platform_seeds
from pneuma_gym.protocol import fingerprints as fingerprint_module
from pneuma_gym.randomization import DomainRandomization, randomized_plants

FULL = ("train-v0", "val-v0", "test-v0")
QUICK = ("train-v0-quick", "val-v0-quick", "test-v0-quick")


def _by_split() -> dict[str, list[protocol.Suite]]:
    out: dict[str, list[protocol.Suite]] = {split: [] for split in protocol.SPLITS}
    for name in protocol.list_suites():
        suite = protocol.get_suite(name)
        out[suite.split].append(suite)
    return out


def _case(**changes: object) -> protocol.Case:
    fields = {"case_id": "c", "family": "roll", "scenario": "roll",
              "overrides": {"duration_s": 2.0}, "plant_seed": 1000, "sensor_seed": 5000}
    fields.update(changes)
    return protocol.Case(**fields)  # type: ignore[arg-type]


# ----------------------------------------------------------------- registry


def test_registered_suites() -> None:
    assert protocol.list_suites() == [*FULL, *QUICK]
    for name in protocol.list_suites():
        suite = protocol.get_suite(name)
        assert suite.name == name and suite.version == "v0" and suite.description
        assert suite.quick == name.endswith("-quick")
        assert protocol.get_suite(suite) is suite
        assert name.startswith(suite.split + "-")


def test_unknown_suite_suggests() -> None:
    with pytest.raises(ParameterError, match=r"did you mean 'train-v0'\?.*valid choices:"):
        protocol.get_suite("train-v1")
    with pytest.raises(ParameterError, match="unknown benchmark suite"):
        protocol.get_suite(3)  # type: ignore[arg-type]


def test_registry_is_read_only() -> None:
    with pytest.raises(TypeError):
        protocol.SUITES["x"] = protocol.get_suite("train-v0")  # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        protocol.get_suite("train-v0").cases = ()  # type: ignore[misc]


def test_suite_sizes_and_families() -> None:
    train, val, test = (protocol.get_suite(n) for n in FULL)
    # the tuner evaluates train thousands of times: small and short
    assert 6 <= len(train) <= 8 and train.duration_s <= 60.0
    assert all(c.build_scenario().duration_s <= 10.0 for c in train)
    # validation and test are larger and cover every family
    for suite in (val, test):
        assert 12 <= len(suite) <= 20
        assert suite.families == tuple(protocol.FAMILIES)
    assert train.families == tuple(protocol.FAMILIES)  # one case per family
    assert set(protocol.FAMILY_GROUPS.values()) == {"heave", "single-cylinder", "differential"}
    for name in QUICK:
        quick = protocol.get_suite(name)
        assert 2 <= len(quick) <= 3 and quick.duration_s <= 15.0


def test_test_suite_holds_the_papers_cases_on_the_nominal_rig() -> None:
    test = protocol.get_suite("test-v0")
    for name in ("paper-heave", "paper-single-0.1", "paper-single-0.3", "paper-single-0.5"):
        (case,) = [c for c in test if c.case_id == name]
        assert case.scenario == name and case.overrides == () and case.plant_seed is None
        assert case.build_scenario() is scenarios.get_scenario(name)
        assert test.realize(test.case_ids.index(name)).plant == preset("paper-rig")


def test_quick_variants_are_shortened_cases_of_their_parent() -> None:
    for full_name, quick_name in zip(FULL, QUICK, strict=True):
        full, quick = protocol.get_suite(full_name), protocol.get_suite(quick_name)
        assert quick.split == full.split and quick.version == full.version
        for realized in quick.realize_all():
            case = realized.case
            parent_index = full.case_ids.index(case.case_id)
            parent = full.realize(parent_index)
            assert parent.case.seeds() == case.seeds() and parent.case.family == case.family
            assert parent.plant == realized.plant
            short, long = realized.demand(), parent.demand()
            assert len(short) < len(long)
            np.testing.assert_array_equal(short.legs, long.legs[: len(short)])


# ----------------------------------------------------------------- seeds and disjointness


def test_seed_ranges_are_disjoint_and_match_seed_split() -> None:
    ranges = [(split, kind, r) for split, kinds in protocol.SEED_RANGES.items()
              for kind, r in kinds.items()]
    assert len(ranges) == len(protocol.SPLITS) * len(protocol.SEED_KINDS)
    for (_, _, a), (_, _, b) in itertools.combinations(ranges, 2):
        assert a.stop <= b.start or b.stop <= a.start
    train_scenarios = protocol.SEED_RANGES["train"]["scenario"]
    assert train_scenarios.stop <= scenarios.EVAL_SEED_START
    for split in ("val", "test"):
        assert protocol.SEED_RANGES[split]["scenario"].start >= scenarios.EVAL_SEED_START


def test_every_seed_lies_in_its_split_range() -> None:
    for name in protocol.list_suites():
        suite = protocol.get_suite(name)
        for case in suite:
            for kind, seed in case.seeds().items():
                if seed is not None:
                    assert seed in protocol.SEED_RANGES[suite.split][kind]
            if case.scenario == "random-smooth":
                expected = "train" if suite.split == "train" else "eval"
                assert scenarios.seed_split(case.scenario_seed) == expected


def test_no_seed_is_shared_between_splits() -> None:
    seeds = {split: set() for split in protocol.SPLITS}
    for split, suites in _by_split().items():
        for suite in suites:
            for case in suite:
                seeds[split] |= {s for s in case.seeds().values() if s is not None}
            # within a full suite every case has its own plant and its own noise
            if not suite.quick:
                plant_seeds = [c.plant_seed for c in suite if c.plant_seed is not None]
                assert len(set(plant_seeds)) == len(plant_seeds)
                assert len({c.sensor_seed for c in suite}) == len(suite)
    for a, b in itertools.combinations(protocol.SPLITS, 2):
        assert not seeds[a] & seeds[b], (a, b)
    assert all(seeds.values())


def test_no_demand_is_shared_between_splits() -> None:
    """No case's demand equals another split's, nor a prefix or an extension of it."""
    demands = {split: [(r.case.case_id, r.demand()) for s in suites for r in s.realize_all()]
               for split, suites in _by_split().items()}
    for a, b in itertools.combinations(protocol.SPLITS, 2):
        for (id_a, dem_a), (id_b, dem_b) in itertools.product(demands[a], demands[b]):
            n = min(len(dem_a), len(dem_b))
            assert not np.array_equal(dem_a.legs[:n], dem_b.legs[:n]), (a, id_a, b, id_b)


def test_no_plant_is_shared_between_splits() -> None:
    plants = {split: [to_dict(r.plant) for s in suites for r in s.realize_all()]
              for split, suites in _by_split().items()}
    for a, b in itertools.combinations(protocol.SPLITS, 2):
        for plant_a, plant_b in itertools.product(plants[a], plants[b]):
            assert plant_a != plant_b, (a, b)


def test_demands_stay_within_the_stroke() -> None:
    for name in FULL:
        for realized in protocol.get_suite(name).realize_all():
            limit = 0.045 if realized.case.family == "random-smooth" else 0.03
            legs = realized.demand().legs
            assert np.abs(legs).max() <= limit + 1e-12, realized.case.case_id


# ----------------------------------------------------------------- records and realisation


def test_case_record_is_frozen_and_normalised() -> None:
    case = _case(overrides={"frequency_hz": 0.3, "duration_s": 2.0})
    assert case.overrides == (("duration_s", 2.0), ("frequency_hz", 0.3))
    assert case == _case(overrides=[("frequency_hz", 0.3), ("duration_s", 2.0)])
    assert hash(case) == hash(_case(overrides={"duration_s": 2.0, "frequency_hz": 0.3}))
    listed = _case(family="multisine", scenario="multisine",
                   overrides={"components": [["h", 0.01, 0.1]], "duration_s": 1.0})
    assert listed.override_dict["components"] == (("h", 0.01, 0.1),)
    assert case.scenario_seed is None
    assert case.seeds() == {"scenario": None, "plant": 1000, "sensor": 5000}
    with pytest.raises(dataclasses.FrozenInstanceError):
        case.sensor_seed = 3  # type: ignore[misc]
    shorter = case.with_duration(1.0)
    assert shorter.override_dict == {"duration_s": 1.0, "frequency_hz": 0.3}
    assert shorter.seeds() == case.seeds() and shorter.case_id == case.case_id


@pytest.mark.parametrize(
    ("changes", "error", "match"),
    [
        ({"family": "rol"}, ParameterError, r"unknown family 'rol' \(did you mean 'roll'\?\)"),
        ({"scenario": "pitch"}, ParameterError,
         "scenario 'pitch' is not in family 'roll'; valid choices: roll"),
        ({"plant": "paper-rug"}, ParameterError, r"did you mean 'paper-rig'\?"),
        ({"plant_seed": -1}, ParameterError, "plant_seed must be an integer >= 0 or None"),
        ({"sensor_seed": 1.5}, ParameterError, "sensor_seed must be an integer >= 0"),
        ({"sensor_seed": True}, ParameterError, "sensor_seed must be an integer >= 0"),
        ({"case_id": ""}, ParameterError, "case_id must be a non-empty string"),
        ({"overrides": {"amplitud": 0.1}}, ScenarioError, r"did you mean 'amplitude'\?"),
        ({"overrides": {"frequency_hz": -1.0}}, ScenarioError, "frequency_hz must be > 0"),
        ({"overrides": {"amplitude": None}}, ParameterError, "override values must be"),
        ({"family": "random-smooth", "scenario": "random-smooth", "overrides": {}},
         ParameterError, "is seeded; give its seed as an override"),
        ({"family": "random-smooth", "scenario": "random-smooth",
          "overrides": {"seed": -3}}, ParameterError, "scenario seed must be an integer"),
    ],
)
def test_bad_cases_are_rejected(changes: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        _case(**changes)


def test_bad_suites_are_rejected() -> None:
    good = {"name": "train-v9", "version": "v9", "split": "train", "cases": (_case(),)}
    protocol.Suite(**good)  # type: ignore[arg-type]
    for changes, match in [
        ({"name": "train-v8"}, "suite name 'train-v8' must be 'train-v9'"),
        ({"split": "tset", "name": "tset-v9"}, r"unknown split 'tset' \(did you mean 'test'\?"),
        ({"cases": ()}, "needs a non-empty sequence of Case"),
        ({"cases": (_case(), _case())}, r"repeated case ids \['c'\]"),
        ({"cases": (_case(plant_seed=11_000),)},
         "case 'c': plant seed 11000 is outside the train range 1000..4999"),
        ({"cases": (_case(sensor_seed=1000),)},
         "sensor seed 1000 is outside the train range 5000..9999"),
        ({"cases": (_case(family="random-smooth", scenario="random-smooth",
                          overrides={"seed": 20_000}),)},
         "scenario seed 20000 is outside the train range 0..999"),
    ]:
        with pytest.raises(ParameterError, match=match):
            protocol.Suite(**{**good, **changes})  # type: ignore[arg-type]


def test_quick_variant_rejects_unknown_case() -> None:
    with pytest.raises(ParameterError, match=r"did you mean 'roll'\?"):
        protocol.quick_variant(protocol.get_suite("train-v0"), [("rol", 1.0)])


def test_realize_builds_scenario_plant_and_seed() -> None:
    suite = protocol.get_suite("train-v0")
    realized = suite.realize(2)
    case = suite.cases[2]
    assert realized.case is case and realized.sensor_seed == case.sensor_seed
    assert realized.scenario.duration_s == case.override_dict["duration_s"]
    expected = randomized_plants(preset("paper-rig"), 1, case.plant_seed,
                                 protocol.RANDOMIZATION_V0)[0]
    assert realized.plant == expected != preset("paper-rig")
    assert realized.noise_seed == platform_seeds(case.sensor_seed, 1)[0]
    assert isinstance(realized.noise_seed, np.uint64)
    # the pinned v0 ranges, not the module defaults, decide the draw
    other = protocol.realize(case, DomainRandomization(friction_scale=(2.0, 2.0)))
    assert other.plant.branches[0].friction_scale == 2.0
    for bad in (-1, len(suite), 1.0, True):
        with pytest.raises(ParameterError, match=r"out of range for suite 'train-v0' \(0..7\)"):
            suite.realize(bad)  # type: ignore[arg-type]


def test_protocol_is_physics_level() -> None:
    """No module of the protocol package imports gymnasium or the environments."""
    for path in Path(protocol.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                assert not name.startswith(("gymnasium", "pneuma_gym.envs")), (path, name)


# ----------------------------------------------------------------- fingerprints


@pytest.mark.parametrize("name", [*FULL, *QUICK])
def test_suite_is_frozen(name: str) -> None:
    assert set(protocol.FROZEN_FINGERPRINTS) == {*protocol.list_suites(),
                                                 *protocol.list_procedural_suites()}
    actual = protocol.fingerprint(name)
    committed = protocol.FROZEN_FINGERPRINTS[name]
    assert actual == committed, (
        f"suite {name!r} fingerprint {actual} differs from the committed {committed}: "
        "changing a suite means a new version name"
    )
    assert protocol.check_frozen(name) == actual


def _edited(name: str, index: int, **changes: object) -> protocol.Suite:
    suite = protocol.get_suite(name)
    cases = list(suite.cases)
    cases[index] = dataclasses.replace(cases[index], **changes)  # type: ignore[arg-type]
    return dataclasses.replace(suite, cases=tuple(cases))


def test_fingerprint_sees_every_kind_of_change() -> None:
    base = protocol.fingerprint("train-v0-quick")
    assert protocol.fingerprint(protocol.get_suite("train-v0-quick")) == base
    roll_heave = protocol.get_suite("train-v0-quick").cases[1]
    changes = [
        {"sensor_seed": roll_heave.sensor_seed + 1},
        {"plant_seed": roll_heave.plant_seed + 1},
        {"case_id": "roll-heave-2"},
        {"overrides": {**roll_heave.override_dict, "h_amplitude_m": 0.012 + 1e-6}},
    ]
    for change in changes:
        edited = _edited("train-v0-quick", 1, **change)
        assert protocol.fingerprint(edited) != base, change
        with pytest.raises(protocol.FrozenSuiteError,
                           match="changing a suite means a new version name"):
            protocol.check_frozen(edited)
    # a plant change alone (same seeds): the realised parameters are hashed
    wider = dataclasses.replace(protocol.get_suite("train-v0-quick"),
                                randomization=DomainRandomization(payload=(0.0, 0.6)))
    assert protocol.fingerprint(wider) != base


def test_fingerprint_ignores_last_ulp_differences() -> None:
    """Demands and reals are rounded before hashing (1e-9 m / rad, 12 digits)."""
    base = protocol.fingerprint("train-v0-quick")
    roll_heave = protocol.get_suite("train-v0-quick").cases[1]
    nudged = np.nextafter(roll_heave.override_dict["h_amplitude_m"], 1.0)
    edited = _edited("train-v0-quick", 1,
                     overrides={**roll_heave.override_dict, "h_amplitude_m": float(nudged)})
    assert edited.realize(1).scenario.params["h_amplitude_m"] != 0.012
    assert protocol.fingerprint(edited) == base
    record = protocol.suite_record("train-v0-quick")
    assert [c["case_id"] for c in record["cases"]] == list(
        protocol.get_suite("train-v0-quick").case_ids)
    assert record["cases"][0]["n_samples"] == 5000
    assert fingerprint_module.DEMAND_QUANTUM == 1e-9


def test_unregistered_suite_has_no_committed_fingerprint() -> None:
    suite = protocol.Suite(name="train-v9", version="v9", split="train", cases=(_case(),))
    with pytest.raises(protocol.FrozenSuiteError, match="has no committed fingerprint"):
        protocol.check_frozen(suite)


# ----------------------------------------------------------------- evaluation


def test_evaluate_suite_equals_simulate_per_case() -> None:
    suite = protocol.get_suite("train-v0-quick")
    gains = np.array([[40.0, 20.0, 40.0, 10.0], [30.0, 10.0, 50.0, 5.0]])
    ev = protocol.evaluate_suite("cooperative", gains, suite)
    assert ev.suite == "train-v0-quick" and ev.case_ids == suite.case_ids
    assert ev.per_case.shape == (2, 3) and ev.failed.shape == (2, 3)
    assert set(ev.parts) == {"tracking_mm", "sync_mm", "effort", "chatter",
                             "end_stop_fraction"}
    np.testing.assert_array_equal(ev.gains, gains)
    for j, realized in enumerate(suite.realize_all()):
        for i in range(2):
            ro = pneuma_gym.simulate("cooperative", gains[i], scenario=realized.scenario,
                                     plant=realized.plant, seed=realized.sensor_seed)
            assert ev.per_case[i, j] == ro.cost.total  # bit for bit
            assert ev.parts["sync_mm"][i, j] == ro.cost.sync_mm
            assert ev.parts["tracking_mm"][i, j] == ro.cost.tracking_mm
            assert ev.failed[i, j] == ro.cost.failed
    np.testing.assert_array_equal(ev.cost, ev.per_case.mean(axis=1))
    assert ev.best == int(np.argmin(ev.cost))
    assert not ev.failed.any()


def test_evaluate_suite_normalized_and_by_name() -> None:
    layout = pneuma_gym.layout_for("pid", "shared")
    physical = np.array([40.0, 20.0, 0.3])
    z = layout.to_normalized(physical)
    by_name = protocol.evaluate_suite("pid", z, "test-v0-quick", normalized=True)
    direct = protocol.evaluate_suite("pid", layout.from_normalized(z),
                                     protocol.get_suite("test-v0-quick"))
    np.testing.assert_array_equal(by_name.per_case, direct.per_case)
    assert by_name.per_case.shape == (1, 3)
    with pytest.raises(ParameterError, match="unknown benchmark suite"):
        protocol.evaluate_suite("pid", physical, "test-v0-quik")
