"""What a user of ``python -m agents.train`` / ``agents.evaluate`` reads: a progress bar
that counts to the steps that really run, every validation J beside the base gains' (named),
a finished run that says where its results are, and ``<program>: error: ...`` lines with
exit status 2 from every agents command. Trainings as tiny as tests/test_agents.py's."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
import json
import re
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import stable_baselines3 as sb3  # the rl extra, installed by `make test`
import yaml

from agents import baseline, evaluate
from agents.sb3_vec import make_sb3_vec_env
from agents.train import main as train_main
from agents.train import planned_timesteps

GS = "PneumaGym/GainScheduling-v0"
EVAL = "val-v0-quick"   # 3 cases
#: 2 envs x 64 steps per rollout: 200 requested steps run as 2 rollouts, 256 steps
TINY_PPO = {"n_timesteps": 200, "policy": "MlpPolicy", "n_envs": 2, "normalize": True,
            "env_kwargs": {"suite": "train-v0-quick"}, "n_steps": 64, "batch_size": 64,
            "n_epochs": 1, "gamma": 0.98,
            "policy_kwargs": "dict(net_arch=[16], activation_fn=nn.Tanh)"}


class FakeBar:
    """Stands in for SB3's tqdm: records the total it was given and the steps counted."""

    made: ClassVar[list[FakeBar]] = []

    def __init__(self, total: int) -> None:
        self.total, self.n = total, 0
        FakeBar.made.append(self)

    def update(self, n: int) -> None:
        self.n += n

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One tiny PPO training through the CLI, with the progress bar on: its argv, run
    folder, stdout and the bars it made."""
    from stable_baselines3.common import callbacks

    tmp = tmp_path_factory.mktemp("ux")
    conf = tmp / "tiny.yml"
    conf.write_text(yaml.safe_dump({GS: TINY_PPO}))
    out = tmp / "run"
    argv = ["--conf-file", str(conf), "--out", str(out), "--eval-suite", EVAL,
            "--eval-freq", "128", "--checkpoint-freq", "1000"]
    FakeBar.made.clear()
    with pytest.MonkeyPatch.context() as m:
        m.setattr(callbacks, "tqdm", FakeBar)
        capture = _Capture()
        m.setattr(sys, "stdout", capture)
        code = train_main(argv)
    assert code == 0, capture.text
    return {"argv": argv, "out": out, "stdout": capture.text, "bars": list(FakeBar.made),
            "conf": conf}


class _Capture:
    def __init__(self) -> None:
        self.parts: list[str] = []

    def write(self, text: str) -> int:
        self.parts.append(text)
        return len(text)

    def flush(self) -> None:
        pass

    @property
    def text(self) -> str:
        return "".join(self.parts)


def test_the_progress_bar_counts_to_the_steps_that_run(finished: dict) -> None:
    (bar,) = finished["bars"]
    result = json.loads((finished["out"] / "result.json").read_text())
    assert result["timesteps"] == 256
    assert bar.total == bar.n == 256  # not 256/200
    lines = [ln for ln in finished["stdout"].splitlines() if "rounds up" in ln]
    assert lines == ["training to 256 steps: SB3 ends on whole rollouts of 128 steps "
                     "(2 sub-envs x 64), so the requested 200 rounds up by 56"]


def test_planned_timesteps_follows_sb3s_rollouts() -> None:
    venv = make_sb3_vec_env(GS, n_envs=2, seed=0, suite="train-v0-quick")
    try:
        ppo = sb3.PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu")
        assert planned_timesteps(ppo, 200) == (256, 128)
        assert planned_timesteps(ppo, 256) == (256, 128)
        ppo.num_timesteps = 200  # resumed from a checkpoint taken within a rollout
        assert planned_timesteps(ppo, 512) == (584, 128)
        assert planned_timesteps(ppo, 100) == (200, 128)  # nothing left
        sac = sb3.SAC("MlpPolicy", venv, train_freq=3, buffer_size=100, device="cpu")
        assert planned_timesteps(sac, 100) == (102, 6)
        episodes = sb3.SAC("MlpPolicy", venv, train_freq=(1, "episode"), buffer_size=100,
                           device="cpu")
        assert planned_timesteps(episodes, 100) == (100, None)
    finally:
        venv.close()


def test_every_val_j_is_printed_beside_the_base_gains(finished: dict) -> None:
    out = finished["stdout"]
    base = float(np.mean(baseline.baseline_j(GS, {"suite": "train-v0-quick"}, EVAL)))
    head = re.search(r"val-v0-quick, base gains of the env \(hand-tuned cooperative gains\): "
                     r"val J (\d+\.\d{4}) \(mean over its 3 cases\)", out)
    assert head and float(head[1]) == pytest.approx(base, abs=5e-5), out
    evals = re.findall(r"eval at [\d,]+ steps: val J (\d+\.\d+) \(base gains (\d+\.\d+), "
                       r"([+-]\d+\.\d) %\)", out)
    assert len(evals) == 2, out  # at 128 steps and at the end
    for j, b, pct in evals:
        assert float(b) == pytest.approx(base, abs=5e-5)
        assert float(pct) == pytest.approx(100 * (float(j) - base) / base, abs=0.06)
    best = json.loads((finished["out"] / "best.json").read_text())["val_j"]
    final = re.search(r"best val J (\d+\.\d{4}) \(base gains (\d+\.\d{4}), ([+-]\d+\.\d) %\); "
                      r"run folder", out)
    assert final, out
    assert float(final[1]) == pytest.approx(best, abs=5e-5)
    assert float(final[2]) == pytest.approx(base, abs=5e-5)
    assert float(final[3]) == pytest.approx(100 * (best - base) / base, abs=0.06)
    assert json.loads((finished["out"] / "result.json").read_text())["base_val_j"] == \
        pytest.approx(base, rel=1e-12)


def test_a_finished_run_says_so_and_how_to_train_longer(
        finished: dict, capsys: pytest.CaptureFixture) -> None:
    out, argv = finished["out"], [*finished["argv"], "--no-progress"]
    assert train_main(argv) == 2  # the same command again
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("python -m agents.train: error: "), err
    for words in ("holds a finished run", "It trained 256 steps, best val J",
                  "(base gains", f"results are in {out}", "result.json", "best_model.zip",
                  f"python -m agents.evaluate {out}", "a larger --timesteps and another --out"):
        assert words in err, (words, err)
    assert "pass --resume" not in err
    assert train_main([*argv, "--resume"]) == 0
    captured = capsys.readouterr()
    assert "is finished: nothing left to train" in captured.out, captured.out
    assert "a larger --timesteps and another --out" in captured.out
    assert train_main(["--out", str(out), "--resume", "--timesteps", "512",
                       "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "it is finished, and the saved config differs" in err, err
    assert "a larger --timesteps and another --out" in err


def test_evaluate_names_the_baselines_gains(finished: dict,
                                            capsys: pytest.CaptureFixture) -> None:
    assert evaluate.main([str(finished["out"]), "--suite", EVAL]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == ("baseline: base gains of the env (hand-tuned cooperative gains); "
                        "change: agent against baseline")
    assert lines[2].split() == ["case", "agent", "baseline", "change"]
    rows = [line.split() for line in lines[3:]]
    assert [r[0] for r in rows] == ["heave-square-20mm", "pitch-square", "random-smooth-a",
                                    "IQM"]
    for _, a, b, pct, unit in rows:
        assert unit == "%" and float(pct) == pytest.approx(
            100 * (float(a) - float(b)) / float(b), abs=0.06)


@pytest.mark.parametrize(("env_id", "kw", "name"), [
    (GS, {}, "base gains of the env (hand-tuned cooperative gains)"),
    (GS, {"controller": "pid"}, "base gains of the env (hand-tuned pid gains)"),
    (GS, {"base_gains": "runs/x/best_gains.json"},
     "base gains of the env (cooperative gains of runs/x/best_gains.json)"),
    ("PneumaGym/GainTuning-v0", {"base_gains": [55.0, 12.0, 30.0, 6.5]},
     "base gains of the env (cooperative gains 55, 12, 30, 6.5)"),
    ("PneumaGym/ValveControl-v0", {"mode": "residual"},
     "base controller without residual (hand-tuned cooperative gains)"),
    ("PneumaGym/ValveControl-v0", {}, "base controller (hand-tuned cooperative gains)"),
])
def test_baseline_name(env_id: str, kw: dict, name: str) -> None:
    assert baseline.baseline_name(env_id, kw) == name
    assert baseline.baseline_label(env_id) == name.split(" without")[0].split(" of")[0] \
        .split(" (")[0]


@pytest.mark.parametrize(("module", "argv"), [
    ("train", ["--timesteps", "0", "--no-progress"]),
    ("train", ["--algo", "a2c"]),  # argparse's own error
    ("evaluate", ["NO-SUCH-RUN"]),
    ("benchmark", ["--suite", "nope", "--no-progress"]),
    ("experiments", ["--fixed", "NO-SUCH-FILE.json"]),
    ("oracle", ["--segments", "a"]),
])
def test_every_agents_command_names_itself_in_its_errors(
        module: str, argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    import importlib

    monkeypatch.chdir(tmp_path)
    main = importlib.import_module(f"agents.{module}").main
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith(f"python -m agents.{module}: error: "), err
    assert not any("Traceback" in line for line in err)
    assert not list(tmp_path.iterdir())  # nothing written
