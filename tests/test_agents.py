"""stable-baselines3 on the PneumaGym envs: SB3's checker, the VecEnv adapter, PPO runs and
the training / evaluation scripts (torch comes from the ``rl`` extra)."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3 as sb3  # the rl extra, installed by `make test`
from stable_baselines3.common.env_checker import check_env

from agents import evaluate, train
from agents.sb3_vec import make_sb3_vec_env
from pneuma_gym import scenarios
from pneuma_gym.envs import ENV_IDS

SHORT = scenarios.get_scenario("paper-heave", duration_s=0.5)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_env_checker_passes_without_warnings(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, scenario=SHORT).unwrapped, warn=True)


def test_adapter_follows_the_sb3_vecenv_protocol() -> None:
    venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=2, seed=0, scenario=SHORT)
    obs = venv.reset()
    assert obs.shape == (2, *venv.observation_space.shape)
    dones_seen = 0
    for _ in range(12):  # 0.5 s / 50 ms = 10 steps per episode
        obs, rew, dones, infos = venv.step(np.zeros((2, 4), dtype=np.float32))
        assert rew.dtype == np.float32 and dones.dtype == bool
        for d, info in zip(dones, infos, strict=True):
            if d:
                dones_seen += 1
                assert info["TimeLimit.truncated"] is True
                assert info["terminal_observation"].shape == venv.observation_space.shape
    assert dones_seen == 2
    assert venv.get_attr("ticks") == [50, 50]
    venv.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_short_ppo_run(env_id: str) -> None:
    venv = make_sb3_vec_env(env_id, n_envs=2, seed=0, scenario=SHORT)
    model = sb3.PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=2, seed=0,
                    device="cpu")
    model.learn(total_timesteps=64)
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (2, *venv.action_space.shape)
    assert np.all(np.isfinite(act))


@pytest.mark.slow
def test_train_and_evaluate_scripts(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "run"
    rc = train.main(["--env", "PneumaGym/GainScheduling-v0", "--timesteps", "64",
                     "--n-envs", "2", "--scenario", "paper-single-0.5", "--out", str(out)])
    assert rc == 0
    assert (out / "model.zip").is_file() and (out / "config.json").is_file()
    assert (out / "progress.csv").read_text().startswith("timesteps,episode_return")
    rc = evaluate.main([str(out), "--episodes", "1"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "agent" in text and "baseline" in text


def test_scripts_reject_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert train.main(["--scenario", "paper-heav", "--timesteps", "8", "--n-envs", "1",
                       "--out", str(tmp_path / "x")]) == 2
    assert "did you mean 'paper-heave'" in capsys.readouterr().err
    assert evaluate.main([str(tmp_path / "nothing")]) == 2
    with pytest.raises(SystemExit) as exc:
        train.main(["--algo", "dqn"])
    assert exc.value.code == 2
