"""Suite files of the user's own trajectories and plants (docs/benchmark-protocol.md,
"Your own suites"): the schema, relative paths, the fingerprint over the files, every
entry point that takes a suite name, ``pneuma-tune suite new`` and bad inputs."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
import json
import re
import shutil
from pathlib import Path

import gymnasium as gym
import pytest

import pneuma_gym
from pneuma_gym import params, protocol
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.errors import ParameterError
from pneuma_gym.randomization import randomized_plants

HAND = hand_tuned("cooperative").values

SUITE = """\
description = "two trajectories of mine"
split = "test"

[[case]]
id = "tilt"
scenario = "logs/tilt.csv"
plant = "fitted_plant.toml"
sensor_seed = 25000

[[case]]
id = "legs"
scenario = "legs.csv"
plant = "fitted_plant.toml"
plant_seed = 21000
sensor_seed = 25001

[[case]]
id = "roll"
scenario = "roll"
overrides = { duration_s = 0.3 }
sensor_seed = 25002
"""


def _plant() -> params.PlantParams:
    """A full plant file's parameters (a fitted plant: paper-rig with another supply)."""
    base = params.preset("paper-rig")
    return base.replace(supply={"pressure": 6.8e5})


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """A suite file with a pose CSV, a legs CSV, a plant file and a registered scenario."""
    root = tmp_path / "mine"
    (root / "logs").mkdir(parents=True)
    (root / "logs" / "tilt.csv").write_text(
        "t_s,alpha_rad,beta_rad,h_m\n0,0,0,0\n0.2,0.02,0,0.005\n0.4,0,0,0\n")
    (root / "legs.csv").write_text("t,x1,x2,x3\n0,0,0,0\n0.3,0.01,0.005,0\n")
    params.save(_plant(), root / "fitted_plant.toml")
    (root / "my-suite.toml").write_text(SUITE)
    return root


def test_schema_relative_paths_and_plants(folder: Path, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # paths are relative to the suite file, not the cwd
    name = str(folder / "my-suite.toml")
    suite = protocol.resolve_suite(name)
    assert isinstance(suite, protocol.UserSuite)
    assert protocol.get_suite(name) is suite  # read once while nothing changed
    assert suite.name == name and suite.split == "test" and len(suite) == 3
    assert suite.case_ids == ("tilt", "legs", "roll")
    assert suite.families == ("roll", "user")
    assert [c.family for c in suite] == ["user", "user", "roll"]
    assert list(suite.file_digests) == ["my-suite.toml", "logs/tilt.csv",
                                        "fitted_plant.toml", "legs.csv"]
    tilt, legs, roll = suite.realize_all()
    assert tilt.scenario.space == "pose" and tilt.scenario.duration_s == 0.4
    assert legs.scenario.space == "legs"
    assert tilt.plant == _plant()  # the plant file as it is (no plant seed)
    assert legs.plant == randomized_plants(_plant(), 1, 21000, protocol.RANDOMIZATION_V0)[0]
    assert roll.plant == params.preset("paper-rig") and roll.scenario.duration_s == 0.3
    assert (tilt.sensor_seed, legs.sensor_seed) == (25000, 25001)
    d = tilt.demand()
    assert d.pose[200, 0] == pytest.approx(0.02) and d.pose[200, 2] == pytest.approx(0.005)


def test_fingerprint_covers_every_file_and_not_the_location(folder: Path,
                                                           tmp_path: Path) -> None:
    name = str(folder / "my-suite.toml")
    first = protocol.fingerprint(name)
    moved = tmp_path / "moved"
    shutil.copytree(folder, moved)
    assert protocol.fingerprint(str(moved / "my-suite.toml")) == first
    recorded = protocol.suite_provenance(name)
    assert recorded["fingerprint"] == first and set(recorded["files"]) == {
        "my-suite.toml", "logs/tilt.csv", "fitted_plant.toml", "legs.csv"}
    seen = {first}
    edits = [
        ("logs/tilt.csv", lambda t: t.replace("0.02,0", "0.021,0")),   # the demand
        ("legs.csv", lambda t: "# a comment\n" + t),                   # the bytes only
        ("fitted_plant.toml", lambda t: t.replace("680000.0", "690000.0")),  # the plant
        ("my-suite.toml", lambda t: t.replace("25002", "25003")),       # a seed
    ]
    for rel, edit in edits:
        path = folder / rel
        path.write_text(edit(path.read_text()))
        now = protocol.fingerprint(name)
        assert now not in seen, rel
        seen.add(now)
        with pytest.raises(ParameterError, match=rf"has changed since the run started: "
                                                 rf"{rel} \(changed\)"):
            protocol.check_unchanged(name, recorded)
        recorded = protocol.suite_provenance(name)
    protocol.check_unchanged(name, recorded)  # unchanged: no error


def test_frozen_suites_keep_their_fingerprints() -> None:
    """Suite files extend Case and Suite; the registered suites are unchanged."""
    for name in ("train-v0-quick", "test-v0-quick", "val-v0"):
        assert protocol.check_frozen(name) == protocol.FROZEN_FINGERPRINTS[name]
    with pytest.raises(protocol.FrozenSuiteError, match="no committed fingerprint"):
        protocol.check_frozen(protocol.SUITES["train-v0"].__class__(
            name="train-v9", version="v9", split="train",
            cases=protocol.SUITES["train-v0"].cases))


def test_evaluate_suite_is_per_case_simulate(folder: Path) -> None:
    name = str(folder / "my-suite.toml")
    ev = protocol.evaluate_suite("cooperative", HAND, name)
    assert ev.suite == name and ev.case_ids == ("tilt", "legs", "roll")
    for i, realized in enumerate(protocol.get_suite(name).realize_all()):
        ro = pneuma_gym.simulate(hand_tuned("cooperative"), scenario=realized.scenario,
                                 plant=realized.plant, seed=realized.sensor_seed)
        assert ev.per_case[0, i] == ro.cost.total


def test_gym_make_plays_the_cases(folder: Path) -> None:
    name = str(folder / "my-suite.toml")
    expected = protocol.evaluate_suite("cooperative", HAND, name)
    action = layout_for("cooperative", "shared").to_normalized(HAND)
    env = gym.make("PneumaGym/GainTuning-v0", suite=name)
    for i in range(3):
        env.reset(options={"suite_case": i})
        _, reward, *_ = env.step(action)
        assert reward == pytest.approx(-expected.per_case[0, i], rel=1e-12, abs=0.0)


def test_pneuma_tune_run_records_the_fingerprint_and_refuses_a_changed_file(
        folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tuning.cli import main

    name = str(folder / "my-suite.toml")
    out = tmp_path / "run"
    args = ["run", "--suite", name, "--budget", "2", "--batch", "2", "--out", str(out),
            "--no-progress", "--no-figures"]
    assert main(args) == 0
    assert f"suite {name}" in capsys.readouterr().out
    record = json.loads((out / "suite.json").read_text())
    fp = protocol.fingerprint(name)
    assert record["fingerprint"] == fp and "legs.csv" in record["files"]
    assert json.loads((out / "run_status.json").read_text())["suite_fingerprint"] == fp
    assert main([*args[:4], "4", *args[5:]]) == 0  # resume, same files: extended
    capsys.readouterr()
    (folder / "legs.csv").write_text("t,x1,x2,x3\n0,0,0,0\n0.3,0.012,0.005,0\n")
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert main([*args[:4], "6", *args[5:]]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f"cannot resume {out}: suite {name!r} has changed since the run in {out} " \
           "started: legs.csv (changed)" in err
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_agents_train_and_evaluate_on_a_suite_file(folder: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]
                                                   ) -> None:
    import yaml

    from agents import evaluate
    from agents.train import main

    name = str(folder / "my-suite.toml")
    env_id = "PneumaGym/GainScheduling-v0"
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({env_id: {
        "n_timesteps": 64, "policy": "MlpPolicy", "n_envs": 1, "normalize": True,
        "n_steps": 64, "batch_size": 64, "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[8])"}}))
    out = tmp_path / "agent"
    args = ["--env", env_id, "--conf-file", str(conf), "--env-kwargs", f"suite:{name}",
            "--eval-suite", name, "--eval-freq", "64", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["suites"][name]["fingerprint"] == protocol.fingerprint(name)
    assert evaluate.main([str(out), "--suite", name, "--which", "final"]) == 0
    printed = capsys.readouterr().out
    assert f"suite {name}" in printed and "legs" in printed and "IQM" in printed
    (folder / "logs" / "tilt.csv").write_text(
        "t_s,alpha_rad,beta_rad,h_m\n0,0,0,0\n0.4,0.01,0,0\n")
    assert main([*args, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "logs/tilt.csv (changed)" in err and "Traceback" not in err


def test_suite_new_writes_a_suite_of_the_files(folder: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from tuning.cli import main

    out = folder / "suites" / "new.toml"
    assert main(["suite", "new", "--scenarios", str(folder / "logs" / "tilt.csv"),
                 str(folder / "legs.csv"), "--plant", str(folder / "fitted_plant.toml"),
                 "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    text = out.read_text()
    assert 'scenario = "../logs/tilt.csv"' in text and 'plant = "../fitted_plant.toml"' in text
    suite = protocol.get_suite(str(out))
    assert suite.split == "test" and suite.case_ids == ("tilt", "legs")
    assert [c.sensor_seed for c in suite] == [25000, 25001]
    assert [c.plant_seed for c in suite] == [None, None]
    assert suite.realize(0).plant == _plant()
    assert main(["list", "suites", str(out)]) == 0
    listed = capsys.readouterr().out
    assert "test-v0-quick" in listed
    line = next(li for li in listed.splitlines() if li.startswith(str(out)))
    assert line.split(maxsplit=1)[1] == (
        f"2 test cases from your files (tilt, legs); fingerprint "
        f"{protocol.fingerprint(str(out))[:16]}")
    train = folder / "train.toml"
    assert main(["suite", "new", "--scenarios", str(folder / "legs.csv"), "--split", "train",
                 "--randomize", "--out", str(train)]) == 0
    case = protocol.get_suite(str(train)).cases[0]
    assert (case.plant, case.plant_seed, case.sensor_seed) == ("paper-rig", 1000, 5000)
    assert main(["suite", "new", "--scenarios", str(folder / "legs.csv"),
                 "--out", str(train)]) == 2  # exists: refused without --force
    assert "exists" in capsys.readouterr().err


BAD_CSV_ROW = "t,x1,x2,x3\n0,0,0,0\n0.3,0.01,oops,0\n"


@pytest.mark.parametrize("case, message", [
    ("missing", r"case\[0\] \('nope'\), field 'scenario': demand file '.*nope\.csv' does not "
                r"exist"),
    ("bad-row", r"field 'scenario': .*bad\.csv, line 3, column 'x2': 'oops' is not a number"),
    ("plant-range", r"field 'plant': .*pressure"),
    ("clash", r"--scenarios: '.*legs\.csv' gives the case id 'legs', as '.*legs\.csv' does"),
])
def test_suite_new_bad_input_exits_2_and_writes_nothing(
        case: str, message: str, folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tuning.cli import main

    (folder / "bad.csv").write_text(BAD_CSV_ROW)
    (folder / "sub").mkdir()
    shutil.copy(folder / "legs.csv", folder / "sub" / "legs.csv")
    hot = folder / "hot.toml"
    hot.write_text(_bad_plant_text())
    scenarios = {"missing": [folder / "nope.csv"], "bad-row": [folder / "bad.csv"],
                 "plant-range": [folder / "legs.csv"],
                 "clash": [folder / "legs.csv", folder / "sub" / "legs.csv"]}[case]
    plant = str(hot) if case == "plant-range" else "paper-rig"
    out = folder / "out" / "s.toml"
    assert main(["suite", "new", "--scenarios", *map(str, scenarios), "--plant", plant,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not (folder / "out").exists()


def _bad_plant_text() -> str:
    import tomli_w

    tree = params.to_dict(_plant())
    tree["supply"]["pressure"] = -5.0
    return tomli_w.dumps(tree)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('id = "legs"', 'id = "tilt"'),
     r"my-suite\.toml, case\[1\], field 'id': 'tilt' is also the id of case\[0\]"),
    (lambda t: t.replace("25001", "5001"),
     r"case\[1\] \('legs'\), field 'sensor_seed': 5001 is outside the test sensor seeds "
     r"25000\.\.29999"),
    (lambda t: t.replace('split = "test"', 'split = "tset"'),
     r"field 'split': unknown split 'tset'"),
    (lambda t: t.replace("sensor_seed = 25000\n", "sensor_seed = 25000\ncolour = 1\n"),
     r"case\[0\]: unknown case key 'colour'"),
    (lambda t: t.replace('"legs.csv"', '"gone.csv"'),
     r"case\[1\] \('legs'\), field 'scenario': demand file '.*gone\.csv' does not exist"),
])
def test_a_bad_suite_file_is_one_line_exit_2_nothing_written(
        edit, message: str, folder: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from tuning.cli import main

    path = folder / "my-suite.toml"
    path.write_text(edit(path.read_text()))
    with pytest.raises(ParameterError, match=message):
        protocol.resolve_suite(str(path))
    out = tmp_path / "run"
    assert main(["run", "--suite", str(path), "--budget", "2", "--out", str(out),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not out.exists()
    assert main(["list", "suites", str(path)]) == 2
    with pytest.raises(ValueError, match=message):
        gym.make("PneumaGym/GainTuning-v0", suite=str(path))


def test_a_trajectory_beyond_the_stroke_names_the_case_and_line(folder: Path) -> None:
    (folder / "legs.csv").write_text("t,x1,x2,x3\n0,0,0,0\n0.3,0.08,0,0\n")
    with pytest.raises(ParameterError, match=r"case\[1\] \('legs'\): .*legs\.csv, line 3"):
        protocol.get_suite(str(folder / "my-suite.toml"))


def test_unknown_suite_names_offer_a_suite_file() -> None:
    with pytest.raises(ParameterError, match=r"<file>\.toml"):
        protocol.resolve_suite("my-suite")
