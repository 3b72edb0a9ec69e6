"""The procedural training suite ``train-proc-v0`` and its fixed samples ``train-proc-v0@N``."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
import dataclasses
import math
import pickle
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType

import gymnasium as gym
import numpy as np
import pytest

import pneuma_gym
from pneuma_gym import protocol, scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.errors import ParameterError
from pneuma_gym.protocol import procedural

NAME = "train-proc-v0"
GEN = protocol.resolve_suite(NAME)
N_DRAWS = 200
DRAWS = protocol.get_suite(f"{NAME}@{N_DRAWS}")
HAND = np.array(hand_tuned("cooperative").values)
_DEG = math.pi / 180.0


# ----------------------------------------------------------------- what a case covers


def _kind_and_values(case: protocol.Case) -> tuple[str, dict[str, float]]:
    """The draw kind a case belongs to and its parameters in the ranges' units, from the
    resolved scenario (defaults included), independently of the draw code."""
    scen = case.build_scenario()
    p, d = scen.params, scen.duration_s
    name = case.scenario
    if name in ("paper-heave", "heave-sine"):
        return name, {"amplitude_mm": p["amplitude"] * 1e3, "frequency_hz": p["frequency_hz"],
                      "duration_s": d}
    if name.startswith("paper-single-"):
        return "paper-single", {"amplitude_mm": p["amplitude"] * 1e3,
                                "frequency_hz": p["frequency_hz"], "duration_s": d}
    if name in ("roll", "pitch", "pitch-square"):
        return name, {"amplitude_deg": p["amplitude"] / _DEG,
                      "frequency_hz": p["frequency_hz"], "duration_s": d}
    if name == "steps":
        levels = p["levels"]
        assert levels[0] == 0.0 and levels[-1] == 0.0, case
        assert d == pytest.approx(len(levels) * p["step_s"]), case
        values = {"n_levels": len(levels), "step_s": p["step_s"]}
        values.update({f"level_mm[{i}]": v * 1e3 for i, v in enumerate(levels[1:-1])})
        return name, values
    if name == "roll-heave":
        assert p["tilt_channel"] == "alpha", case
        return name, {"tilt_amplitude_deg": p["tilt_amplitude_rad"] / _DEG,
                      "tilt_frequency_hz": p["tilt_frequency_hz"],
                      "h_amplitude_mm": p["h_amplitude_m"] * 1e3,
                      "h_frequency_hz": p["h_frequency_hz"], "duration_s": d}
    if name == "multisine":
        values: dict[str, float] = {"duration_s": d}
        for channel, scale, unit in (("h", 1e3, "mm"), ("alpha", 1 / _DEG, "deg"),
                                     ("beta", 1 / _DEG, "deg")):
            comps = [c for c in p["components"] if c[0] == channel]
            values[f"{channel}_components"] = len(comps)
            values[f"{channel}_total_{unit}"] = sum(c[1] for c in comps) * scale
        for i, comp in enumerate(p["components"]):
            assert len(comp) == 3 or comp[3] == 0.0, case  # zero phase
            values[f"frequency_hz[{i}]"] = comp[2]
        return name, values
    if name == "roll-pitch":
        assert p["h_m"] == 0.0, case
        return name, {"amplitude_deg": p["amplitude_rad"] / _DEG,
                      "frequency_alpha_hz": p["frequency_alpha_hz"],
                      "frequency_beta_hz": p["frequency_beta_hz"], "duration_s": d}
    if name == "random-smooth":
        defaults = scenarios.get_scenario("random-smooth").params
        assert {k: v for k, v in p.items() if k != "seed"} == {
            k: v for k, v in defaults.items() if k != "seed"}, case
        return name, {"seed": p["seed"], "duration_s": d}
    raise AssertionError(f"no draw kind for {case}")


def _outside(case: protocol.Case, gen: protocol.ProceduralSuite = GEN,
             seeds: bool = True) -> list[str]:
    """The parameters of ``case`` outside ``gen``'s ranges (empty: drawable)."""
    kind, values = _kind_and_values(case)
    assert kind in gen.family_kinds[case.family], (case, kind)
    ranges = gen.ranges[kind]
    bad = []
    for key, value in values.items():
        base = key.split("[")[0]
        if base == "seed" and not seeds:
            continue
        lo, hi = ranges[base]
        if not lo - 1e-9 <= value <= hi + 1e-9:
            bad.append(f"{key} = {value} outside [{lo}, {hi}]")
    freqs = [v for k, v in values.items() if "frequency" in k]
    if freqs and "duration_s" in ranges:  # at least one period of the slowest component
        lo, hi = ranges["duration_s"]
        if values["duration_s"] < min(hi, max(lo, 1.0 / min(freqs))) - 0.05:
            bad.append(f"duration_s = {values['duration_s']} shorter than one period")
    if kind == "paper-single":  # the registered test nearest the frequency
        nearest = min((0.1, 0.3, 0.5), key=lambda f: abs(f - values["frequency_hz"]))
        if case.scenario != f"paper-single-{nearest:g}":
            bad.append(f"{case.scenario} is not the paper test nearest the frequency")
    return bad


# ----------------------------------------------------------------- names


def test_names_resolve_in_one_place() -> None:
    assert protocol.list_procedural_suites() == [NAME]
    assert isinstance(GEN, protocol.ProceduralSuite) and GEN.split == "train"
    sample = protocol.resolve_suite(f"{NAME}@5")
    assert isinstance(sample, protocol.Suite) and sample is protocol.get_suite(f"{NAME}@5")
    assert sample.name == f"{NAME}@5" and sample.generator == NAME and not sample.quick
    assert sample.case_ids == ("proc-0000", "proc-0001", "proc-0002", "proc-0003",
                               "proc-0004")
    assert protocol.resolve_suite(GEN) is GEN and protocol.resolve_suite("val-v0").split == "val"
    assert NAME not in protocol.list_suites()


@pytest.mark.parametrize(("name", "match"), [
    (NAME, r"is procedural .* 'train-proc-v0@64' \(N in 1\.\.10000\)"),
    (f"{NAME}@0", r"whole number in 1\.\.10000 .* got '0'"),
    (f"{NAME}@10001", "whole number in 1..10000"),
    (f"{NAME}@064", "leading zeros"),
    (f"{NAME}@+5", "without sign"),
    (f"{NAME}@", "got ''"),
    (f"{NAME}@x", "got 'x'"),
    ("train-v0@3", r"unknown procedural suite 'train-v0' \(did you mean 'train-proc-v0'"),
    ("train-proc-v1", r"did you mean 'train-proc-v0'\?.*valid choices: .*train-proc-v0@N"),
])
def test_bad_names_are_refused_with_the_valid_form(name: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        protocol.get_suite(name)


def test_bad_generators_are_refused() -> None:
    ranges = {**GEN.ranges, "roll": MappingProxyType({**GEN.ranges["roll"],
                                                      "amplitude_deg": (12.0, 4.0)})}
    with pytest.raises(ParameterError, match=r"roll.amplitude_deg = \(12.0, 4.0\)"):
        dataclasses.replace(GEN, ranges=ranges)
    ranges = {**GEN.ranges, "roll": MappingProxyType({"amplitude_deg": (4.0, 12.0)})}
    with pytest.raises(ParameterError, match="needs ranges of exactly"):
        dataclasses.replace(GEN, ranges=ranges)
    ranges = {**GEN.ranges, "random-smooth": MappingProxyType(
        {"seed": (0, 1000), "duration_s": (5.0, 20.0)})}
    with pytest.raises(ParameterError, match=r"must lie in the train range 0\.\.999"):
        dataclasses.replace(GEN, ranges=ranges)
    with pytest.raises(ParameterError, match="must be 'val-proc-v0'"):
        dataclasses.replace(GEN, split="val")
    with pytest.raises(ParameterError, match=r"draw index must be an integer in 0\.\.9"):
        GEN.case(2**63)
    with pytest.raises(ParameterError, match="draw index"):
        GEN.case(-1)


# ----------------------------------------------------------------- draws


def test_seeds_lie_in_the_train_ranges_only() -> None:
    train = protocol.SEED_RANGES["train"]
    others = [r for split in ("val", "test") for r in protocol.SEED_RANGES[split].values()]
    for case in DRAWS:
        for kind, seed in case.seeds().items():
            if seed is None:
                continue
            assert seed in train[kind], (case, kind)
            assert not any(seed in r for r in others), (case, kind)
    held_out = {s for name in ("val-v0", "test-v0") for c in protocol.get_suite(name)
                for s in c.seeds().values() if s is not None}
    drawn = {s for c in DRAWS for s in c.seeds().values() if s is not None}
    assert drawn and not drawn & held_out
    assert len({c.plant_seed for c in DRAWS}) > 150  # the plants vary, too


def test_draws_are_deterministic_and_a_sample_is_a_prefix() -> None:
    fresh = procedural.train_proc_v0()
    assert fresh.case(17) == GEN.case(17) == DRAWS.cases[17]
    assert fresh.sample(12) == protocol.get_suite(f"{NAME}@12")
    assert protocol.get_suite(f"{NAME}@12").cases == DRAWS.cases[:12]
    assert GEN.case(12345678901) == fresh.case(12345678901)
    assert GEN.case(3) != GEN.case(4)
    assert protocol.fingerprint(fresh) == protocol.fingerprint(NAME)
    copied = pickle.loads(pickle.dumps(GEN))  # e.g. to a subprocess env
    assert copied == GEN and copied.case(99) == GEN.case(99)
    with pytest.raises(TypeError):
        copied.ranges["roll"] = {}  # type: ignore[index]


def test_every_family_and_kind_is_drawn() -> None:
    assert {c.family for c in DRAWS} == set(protocol.FAMILIES)
    kinds = {_kind_and_values(c)[0] for c in DRAWS}
    assert kinds == {k for ks in GEN.family_kinds.values() for k in ks}
    assert {c.scenario for c in DRAWS} >= {"paper-single-0.1", "paper-single-0.3",
                                           "paper-single-0.5"}


def test_draws_lie_within_the_ranges() -> None:
    for case in DRAWS:
        assert _outside(case) == [], case
    # the draws spread over the ranges (not stuck at one value)
    roll = [_kind_and_values(c)[1]["amplitude_deg"] for c in DRAWS if c.scenario == "roll"]
    assert max(roll) - min(roll) > 4.0


@pytest.mark.parametrize("case", [c for name in ("val-v0", "test-v0")
                                  for c in protocol.get_suite(name)],
                         ids=lambda c: c.case_id)
def test_ranges_cover_every_val_and_test_case(case: protocol.Case) -> None:
    """Every evaluation case could have been drawn (its seeds apart: they lie in its own
    split's range by design)."""
    assert _outside(case, seeds=False) == []


def test_the_coverage_check_can_fail() -> None:
    narrow = {**GEN.ranges, "paper-heave": MappingProxyType(
        {**GEN.ranges["paper-heave"], "amplitude_mm": (10.0, 25.0)})}
    gen = dataclasses.replace(GEN, ranges=narrow)
    paper_heave = protocol.get_suite("test-v0").cases[0]
    assert _outside(paper_heave, gen, seeds=False) == [
        "amplitude_mm = 30.0 outside [10.0, 25.0]"]


def test_legs_stay_within_the_limits() -> None:
    for realized in DRAWS.realize_all():
        case = realized.case
        limit = 0.045 if case.family == "random-smooth" else 0.030
        legs = realized.demand().legs
        assert np.abs(legs).max() <= limit + 1e-12, case


def test_a_draw_beyond_the_leg_limit_is_drawn_again() -> None:
    """With a 10 mm limit on heave squares of 5-15 mm, only those up to 10 mm survive;
    without a draw that fits, the generator says so."""
    kinds = {**GEN.family_kinds, "heave": ("paper-heave",)}
    ranges = {k: v for k, v in GEN.ranges.items() if k not in ("heave-sine", "steps")}
    ranges["paper-heave"] = MappingProxyType({**GEN.ranges["paper-heave"],
                                              "amplitude_mm": (5.0, 15.0)})
    gen = dataclasses.replace(GEN, family_kinds=kinds, ranges=ranges,
                              leg_limits_mm={**GEN.leg_limits_mm, "heave": 10.0})
    heave = [c for c in (gen.case(k) for k in range(60)) if c.family == "heave"]
    assert len(heave) > 3
    amplitudes = [c.override_dict["amplitude"] for c in heave]
    assert max(amplitudes) <= 0.010 and min(amplitudes) >= 0.005
    stuck = dataclasses.replace(gen, leg_limits_mm={**GEN.leg_limits_mm, "heave": 1.0})
    k = int(heave[0].case_id.split("-")[1])
    with pytest.raises(ParameterError, match=r"100 draws of kind 'paper-heave' all left the "
                                             r"\+-1 mm leg limit"):
        stuck.case(k)


# ----------------------------------------------------------------- fingerprint


def test_the_generator_is_frozen() -> None:
    assert protocol.check_frozen(NAME) == protocol.FROZEN_FINGERPRINTS[NAME]
    record = protocol.procedural_record(NAME)
    assert len(record["sample"]["cases"]) == protocol.fingerprints.FINGERPRINT_DRAWS
    assert record["ranges"]["roll"]["amplitude_deg"] == ["4.000000000000e+00",
                                                         "1.200000000000e+01"]
    sample = protocol.get_suite(f"{NAME}@8")
    assert protocol.check_frozen(f"{NAME}@8") == protocol.fingerprint(sample)


def _changed_range(kind: str, key: str, bounds: tuple[float, float]
                   ) -> protocol.ProceduralSuite:
    ranges: Mapping = {**GEN.ranges, kind: MappingProxyType({**GEN.ranges[kind], key: bounds})}
    return dataclasses.replace(GEN, ranges=ranges)


@pytest.mark.parametrize("changed", [
    lambda: _changed_range("roll", "amplitude_deg", (4.0, 12.1)),
    # a kind none of the first 32 draws uses: the ranges themselves are hashed
    lambda: _changed_range("heave-sine", "frequency_hz", (0.1, 0.41)),
    lambda: dataclasses.replace(GEN, entropy=GEN.entropy + 1),
    lambda: dataclasses.replace(GEN, leg_limits_mm={**GEN.leg_limits_mm, "roll": 29.0}),
    lambda: dataclasses.replace(GEN, randomization=dataclasses.replace(
        GEN.randomization, payload=(0.0, 0.6))),
], ids=["range", "unused-range", "entropy", "leg-limit", "randomization"])
def test_a_changed_generator_fails_check_frozen(
        changed: Callable[[], protocol.ProceduralSuite]) -> None:
    with pytest.raises(protocol.FrozenSuiteError,
                       match=r"has drifted.*changing a suite means a new version name"):
        protocol.check_frozen(changed())


def test_a_sample_that_is_not_the_generators_draws_fails_check_frozen() -> None:
    sample = protocol.get_suite(f"{NAME}@4")
    cases = list(sample.cases)
    cases[2] = dataclasses.replace(cases[2], sensor_seed=cases[2].sensor_seed + 1)
    edited = dataclasses.replace(sample, cases=tuple(cases))
    with pytest.raises(protocol.FrozenSuiteError, match="differs from the first 4 draws"):
        protocol.check_frozen(edited)


def test_the_v0_suites_stay_frozen() -> None:
    for name in protocol.list_suites():
        assert protocol.check_frozen(name) == protocol.FROZEN_FINGERPRINTS[name]


# ----------------------------------------------------------------- environments


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_draws_a_new_context_per_reset_seed(env_id: str) -> None:
    env = gym.make(env_id, suite=NAME)
    source = env.unwrapped.task.source

    def context(seed: int) -> tuple:
        env.reset(seed=seed)
        ep = env.unwrapped.episode
        return ep.scenario, ep.demand.tobytes(), ep.params, int(ep.noise_seed)

    first = context(0)
    assert context(0) == first  # same seed, same context
    others = [context(s) for s in range(1, 6)]
    assert all(c != first for c in others)
    assert len({c[1] for c in others}) == 5  # five different demands
    assert source.procedural is GEN and not source.suite_cases
    env.reset(seed=1)
    again = [context(s) for s in range(1, 3)]
    assert again == others[:2]

    def unseeded_run() -> list[bytes]:  # one seeded reset, then resets without a seed
        env.reset(seed=7)
        demands = [env.unwrapped.episode.demand.tobytes()]
        for _ in range(3):
            env.reset()
            demands.append(env.unwrapped.episode.demand.tobytes())
        return demands

    run = unseeded_run()
    assert len(set(run)) == 4 and unseeded_run() == run  # fresh per reset, reproducible


def test_env_draw_i_is_case_i_of_every_sample() -> None:
    """``suite_case = i`` plays draw i, the case ``proc-000i`` that evaluate_suite runs."""
    n = 3
    expected = protocol.evaluate_suite("cooperative", HAND, f"{NAME}@{n}")
    assert expected.case_ids == ("proc-0000", "proc-0001", "proc-0002")
    action = layout_for("cooperative", "shared").to_normalized(HAND)
    for suite in (NAME, f"{NAME}@{n}"):
        env = gym.make("PneumaGym/GainTuning-v0", suite=suite)
        for i in range(n):
            env.reset(options={"suite_case": i})
            _, reward, *_ = env.step(action)
            assert reward == pytest.approx(-expected.per_case[0, i], rel=1e-12, abs=0.0)
    env = gym.make("PneumaGym/GainTuning-v0", suite=NAME)
    with pytest.raises(ValueError, match=r"suite_case = -1 must be a draw index in 0\.\.2\*\*63-1"):
        env.reset(options={"suite_case": -1})


def test_evaluate_suite_on_a_sample_is_per_case_simulate() -> None:
    suite = protocol.get_suite(f"{NAME}@2")
    ev = protocol.evaluate_suite("cooperative", HAND, f"{NAME}@2")
    for i, realized in enumerate(suite.realize_all()):
        j = pneuma_gym.simulate(hand_tuned("cooperative"), scenario=realized.scenario,
                                plant=realized.plant, seed=realized.sensor_seed)
        assert ev.per_case[0, i] == j.cost.total
    with pytest.raises(ParameterError, match="is procedural"):
        protocol.evaluate_suite("cooperative", HAND, NAME)


def test_vector_env_draws_per_sub_env_and_per_seed() -> None:
    def contexts(seed: int) -> list[bytes]:
        venv = gym.make_vec("PneumaGym/GainTuning-v0", num_envs=3, suite=NAME,
                            vectorization_mode="vector_entry_point")
        venv.reset(seed=seed)
        return [ep.demand.tobytes() for ep in venv.unwrapped._rows.episodes]

    first = contexts(0)
    assert contexts(0) == first
    assert len(set(first)) == 3
    assert contexts(1) != first


# ----------------------------------------------------------------- tuners


def test_pneuma_tune_runs_on_a_sample(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    from tuning.cli import main

    out = tmp_path / "run"
    assert main(["run", "--suite", f"{NAME}@2", "--budget", "2", "--batch", "2",
                 "--out", str(out), "--no-progress", "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert f"suite {NAME}@2" in text and "proc-0000" in text
    assert (out / "best_gains.json").is_file()
    assert main(["run", "--suite", NAME, "--budget", "2", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines() == [
        f"pneuma-tune: error: --suite: benchmark suite {NAME!r} is procedural (a new case "
        f"at every draw) and has no fixed list of cases here; name the sample of its first "
        f"N draws as '{NAME}@64' (N in 1..10000)"]


# ----------------------------------------------------------------- agents


def test_agents_train_on_the_generator_and_evaluate_on_a_sample(tmp_path: Path) -> None:
    """``--env-kwargs suite:train-proc-v0`` trains on fresh draws; a sample is a suite for
    ``agents.evaluate``; the bare generator is refused as an evaluation suite."""
    import yaml

    from agents import evaluate
    from agents.train import main

    env_id = "PneumaGym/GainScheduling-v0"
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({env_id: {
        "n_timesteps": 128, "policy": "MlpPolicy", "n_envs": 2, "normalize": True,
        "n_steps": 64, "batch_size": 64, "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[8])"}}))
    out = tmp_path / "run"
    assert main(["--env", env_id, "--conf-file", str(conf), "--env-kwargs",
                 f"suite:{NAME}", "--eval-suite", "val-v0-quick", "--eval-freq", "128",
                 "--out", str(out), "--no-progress"]) == 0
    config = (out / "config.json").read_text()
    assert f'"suite": "{NAME}"' in config
    j = evaluate.evaluate_run(out, f"{NAME}@2", which="final")
    assert j.shape == (2,) and np.all(np.isfinite(j))
    assert main(["--env", env_id, "--conf-file", str(conf), "--eval-suite", NAME,
                 "--out", str(tmp_path / "x"), "--no-progress"]) == 2
