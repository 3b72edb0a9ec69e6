"""``TuneConfig``: one dataclass = the command-line flags = the TOML keys; user errors exit 2."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import tomli_w

import tuning.run
from pneuma_gym.plant import Solver
from tuning.cli import main
from tuning.config import ConfigError, TuneConfig, add_arguments, load_toml, resolve_config

FIELDS = [f.name for f in dataclasses.fields(TuneConfig)]
PNEUMA_TUNE = Path(sys.executable).with_name("pneuma-tune")

# A value different from the default for every field (all valid).
NON_DEFAULT: dict[str, Any] = {
    "controller": "pid",
    "layout": "per-loop",
    "scenarios": ["paper-single-0.5", "steps"],
    "plant": "my-rig.toml",
    "n_plants": 3,
    "optimizer": "tpe",
    "budget": 7,
    "batch": 3,
    "restarts": 2,
    "seed": 5,
    "worker": 2,
    "workers": 1,
    "warm_start": "none",
    "w_tracking": 2.5,
    "w_sync": 0.5,
    "w_effort": 0.25,
    "w_chatter": 0.0,
    "w_end_stop": 3.0,
    "fast": True,
    "storage": "sqlite:///study.db",
    "study_name": "my-study",
    "dask_scheduler": "127.0.0.1:8786",
    "dask_timeout": 60.0,
    "out": "runs/elsewhere",
    "progress": False,
    "figures": False,
}
#: ``suite`` replaces scenarios, plant and n_plants, so it has its own whole-config sample
SUITE_NON_DEFAULT: dict[str, Any] = {
    **{k: v for k, v in NON_DEFAULT.items() if k not in ("scenarios", "plant", "n_plants")},
    "suite": "train-v0-quick",
}
#: a non-default value of every field, each valid on its own
SAMPLE = {**NON_DEFAULT, **SUITE_NON_DEFAULT}
WHOLE_CONFIGS = pytest.mark.parametrize("values", [NON_DEFAULT, SUITE_NON_DEFAULT],
                                        ids=["scenarios", "suite"])


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _argv(values: dict[str, Any]) -> list[str]:
    argv: list[str] = []
    for k, v in values.items():
        if isinstance(v, bool):
            argv.append(_flag(k) if v else "--no-" + k.replace("_", "-"))
        elif isinstance(v, list):
            argv += [_flag(k), *map(str, v)]
        else:
            argv += [_flag(k), str(v)]
    return argv


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p


def _resolve(argv: list[str]) -> TuneConfig:
    return resolve_config(_parser().parse_args(argv))


def _write_toml(path: Path, values: dict[str, Any]) -> Path:
    path.write_text(tomli_w.dumps(values))
    return path


class _Captured(Exception):  # noqa: N818
    pass


def _cli_config(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> TuneConfig:
    """The config the real ``pneuma-tune run`` parser resolves (tune() is intercepted)."""
    seen: list[TuneConfig] = []

    def fake_tune(cfg: TuneConfig, **kwargs: object) -> None:
        seen.append(cfg)
        raise _Captured

    monkeypatch.setattr(tuning.run, "tune", fake_tune)
    with pytest.raises(_Captured):
        main(["run", *argv])
    return seen[0]


# ----------------------------------------------------------------------- fields, flags, keys


def test_the_sample_values_cover_every_field_and_differ_from_the_defaults() -> None:
    assert set(SAMPLE) == set(FIELDS)
    default = TuneConfig()
    for k, v in SAMPLE.items():
        assert getattr(default, k) != v, k


def test_every_field_has_a_flag_and_a_toml_key(tmp_path: Path) -> None:
    parser = _parser()
    dests = {o: a.dest for a in parser._actions for o in a.option_strings}
    for name in FIELDS:
        assert dests.get(_flag(name)) == name, f"no flag {_flag(name)}"
        # each key alone is accepted from TOML and lands in that field
        loaded = load_toml(_write_toml(tmp_path / f"{name}.toml", {name: SAMPLE[name]}))
        assert loaded == {name: SAMPLE[name]}
        cfg = resolve_config(parser.parse_args(["--config", str(tmp_path / f"{name}.toml")]))
        assert getattr(cfg, name) == SAMPLE[name]
        # and each flag alone lands in that field
        cfg = _resolve(_argv({name: SAMPLE[name]}))
        assert getattr(cfg, name) == SAMPLE[name], name


@WHOLE_CONFIGS
def test_toml_file_and_equivalent_flags_give_equal_configs(tmp_path: Path,
                                                          values: dict[str, Any]) -> None:
    path = _write_toml(tmp_path / "run.toml", values)
    from_file = _resolve(["--config", str(path)])
    from_flags = _resolve(_argv(values))
    assert from_file == from_flags == TuneConfig(**values)
    assert from_file != TuneConfig()


@WHOLE_CONFIGS
def test_real_cli_parser_resolves_the_same_config(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  values: dict[str, Any]) -> None:
    path = _write_toml(tmp_path / "run.toml", values)
    assert _cli_config(monkeypatch, _argv(values)) == TuneConfig(**values)
    assert _cli_config(monkeypatch, ["--config", str(path)]) == TuneConfig(**values)


def test_flags_override_the_file(tmp_path: Path) -> None:
    path = _write_toml(tmp_path / "run.toml", NON_DEFAULT)
    cfg = _resolve(["--config", str(path), "--budget", "11", "--optimizer", "de",
                    "--progress", "--no-fast", "--scenarios", "paper-heave"])
    expect = TuneConfig(**{**NON_DEFAULT, "budget": 11, "optimizer": "de", "progress": True,
                           "fast": False, "scenarios": ["paper-heave"]})
    assert cfg == expect
    # keys absent from the file keep their defaults; present ones win over the defaults
    part = _resolve(["--config", str(_write_toml(tmp_path / "p.toml", {"seed": 9}))])
    assert part == TuneConfig(seed=9)


def test_written_config_of_a_run_is_a_valid_config_that_reproduces_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scen = tmp_path / "heave2.toml"
    scen.write_text('type = "named"\nscenario = "paper-heave"\nduration_s = 1.0\n')
    cfg = TuneConfig(scenarios=[str(scen)], budget=4, batch=4, fast=True, progress=False,
                     w_effort=0.5, seed=3, out=str(tmp_path / "run"))
    res = tuning.run.tune(cfg, figures=False)
    assert res.n_evaluations == 4
    written = tmp_path / "run" / "config.toml"
    assert load_toml(written).keys() == set(FIELDS)
    assert _resolve(["--config", str(written)]) == cfg
    assert _cli_config(monkeypatch, ["--config", str(written)]) == cfg


# ----------------------------------------------------------------------------- bad values


def test_unknown_toml_key_suggests_the_right_one(tmp_path: Path) -> None:
    path = _write_toml(tmp_path / "bad.toml", {"budgte": 10})
    with pytest.raises(ConfigError, match=r"did you mean 'budget'"):
        load_toml(path)
    with pytest.raises(ConfigError, match=r"'budgte'"):
        _resolve(["--config", str(path)])


@pytest.mark.parametrize(("key", "value"), [
    ("budget", "10"),       # string for int
    ("budget", True),       # bool for int
    ("budget", 10.5),       # float for int
    ("seed", False),        # bool for int
    ("w_tracking", True),   # bool for float (bool is an int subclass)
    ("fast", 1),            # int for bool
    ("scenarios", "paper-heave"),  # string for list
    ("controller", 3),      # int for str
])
def test_wrong_toml_types_are_config_errors_naming_the_key(tmp_path: Path, key: str,
                                                           value: Any) -> None:
    path = _write_toml(tmp_path / "bad.toml", {key: value})
    with pytest.raises(ConfigError, match=key) as info:
        _resolve(["--config", str(path)])
    assert "wrong type" in str(info.value)


@pytest.mark.parametrize("value", ["10", True, 2.5])
def test_python_api_rejects_wrong_types_with_a_config_error(value: Any) -> None:
    try:
        TuneConfig(budget=value)
    except ConfigError as exc:
        assert "--budget" in str(exc)
    except TypeError as exc:
        raise AssertionError(f"TypeError, not ConfigError: {exc}") from None
    else:
        raise AssertionError(f"TuneConfig(budget={value!r}) was accepted")


@pytest.mark.parametrize(("argv", "flag"), [
    (["--budget", "-1"], "--budget"),
    (["--budget", "0"], "--budget"),
    (["--batch", "0"], "--batch"),
    (["--n-plants", "-2"], "--n-plants"),
    (["--w-sync", "-0.1"], "--w-sync"),
    (["--worker", "-1"], "--worker"),
    (["--optimizer", "cmaess"], "--optimizer"),
    (["--controller", "cooperativ"], "--controller"),
    (["--layout", "perloop"], "--layout"),
    (["--dask-timeout", "0"], "--dask-timeout"),
    (["--dask-scheduler", "127.0.0.1"], "--dask-scheduler"),  # no port
    (["--dask-scheduler", "127.0.0.1:87860"], "--dask-scheduler"),  # port > 65535
    (["--dask-scheduler", "http://127.0.0.1:8786"], "--dask-scheduler"),  # not a Dask scheme
])
def test_bad_flag_values_are_config_errors_naming_the_flag(argv: list[str], flag: str) -> None:
    with pytest.raises(ConfigError, match=flag):
        _resolve(argv)


def test_unknown_choices_suggest_the_closest(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"did you mean 'cmaes'"):
        _resolve(["--optimizer", "cmaess"])
    path = _write_toml(tmp_path / "c.toml", {"controller": "coperative"})
    with pytest.raises(ConfigError, match=r"--controller .*did you mean 'cooperative'"):
        _resolve(["--config", str(path)])
    with pytest.raises(ConfigError, match="--budget"):
        _resolve(["--config", str(_write_toml(tmp_path / "b.toml", {"budget": -5}))])


def test_missing_or_invalid_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        _resolve(["--config", str(tmp_path / "nope.toml")])
    (tmp_path / "broken.toml").write_text("budget = = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        _resolve(["--config", str(tmp_path / "broken.toml")])


# ------------------------------------------------------------------------ CLI (subprocess)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(PNEUMA_TUNE), *args], capture_output=True, text=True,
                          cwd=cwd, timeout=60)


def _one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert proc.stdout == ""
    return lines[0]


def test_cli_budget_zero_exits_2_with_one_line(tmp_path: Path) -> None:
    line = _one_error_line(_cli("run", "--budget", "0", "--out", str(tmp_path / "r"),
                                cwd=tmp_path))
    assert line.startswith("pneuma-tune: error:") and "--budget" in line
    assert not (tmp_path / "r").exists()  # nothing ran


def test_cli_unknown_flag_exits_2(tmp_path: Path) -> None:
    line = _one_error_line(_cli("run", "--budgett", "3", cwd=tmp_path))
    assert "--budgett" in line and "did you mean '--budget'" in line


def test_cli_missing_warm_start_file_exits_2(tmp_path: Path) -> None:
    line = _one_error_line(_cli("run", "--warm-start", str(tmp_path / "missing.json"),
                                "--budget", "2", "--fast", "--no-progress",
                                "--out", str(tmp_path / "r"), cwd=tmp_path))
    assert "--warm-start" in line and "missing.json" in line
    assert not (tmp_path / "r" / "study.journal").exists()


@pytest.mark.parametrize(("flag", "value", "named"), [
    ("--scenarios", "nonexistent", "nonexistent"),
    ("--plant", "paper-rgi", "paper-rgi"),
])
def test_cli_bad_scenario_or_plant_exits_2_before_writing_anything(
        tmp_path: Path, flag: str, value: str, named: str) -> None:
    line = _one_error_line(_cli("run", flag, value, "--budget", "2", "--no-progress",
                                "--out", str(tmp_path / "typo"), cwd=tmp_path))
    assert named in line
    assert not (tmp_path / "typo").exists()  # no folder, no config.toml, no study


def test_cli_bad_toml_config_exits_2(tmp_path: Path) -> None:
    _write_toml(tmp_path / "bad.toml", {"optimiser": "cmaes"})
    line = _one_error_line(_cli("run", "--config", str(tmp_path / "bad.toml"), cwd=tmp_path))
    assert "did you mean 'optimizer'" in line


def test_cli_help_lists_the_commands_and_every_flag(tmp_path: Path) -> None:
    top = _cli("--help", cwd=tmp_path)
    assert top.returncode == 0, top.stderr
    assert "run" in top.stdout and "compare" in top.stdout
    run = _cli("run", "--help", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    for name in FIELDS:
        assert _flag(name) in run.stdout, name
    assert "--config" in run.stdout and "--no-progress" in run.stdout


def test_fast_flag_selects_the_unsplit_solver() -> None:
    """``--fast`` means :meth:`Solver.fast` (one 1 ms step per tick, never split), and only
    that: everything else of the default solver stays."""
    assert TuneConfig().solver == Solver()
    fast = TuneConfig(fast=True).solver
    assert fast == Solver.fast() == Solver(max_rate_dt=1e3)
    assert Solver.fast(0.002) == Solver(control_period=0.002, physics_dt=0.002,
                                        max_rate_dt=1e3)


def test_suite_is_checked_and_excludes_other_case_sources() -> None:
    with pytest.raises(ConfigError, match=r"--suite: .*train-v0"):
        TuneConfig(suite="train-v9")
    with pytest.raises(ConfigError, match="drop --scenarios, --n-plants"):
        TuneConfig(suite="train-v0", scenarios=["steps"], n_plants=2)
    cfg = TuneConfig(suite="train-v0", controller="pid", optimizer="de", seed=3)
    assert cfg.name == "pid-shared-train-v0-de-s3"
