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
from pneuma_gym.envs.episodes import EpisodeCase
from pneuma_gym.randomization import DomainRandomization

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
            else:  # as DummyVecEnv: on every step
                assert info["TimeLimit.truncated"] is False
                assert "terminal_observation" not in info
    assert dones_seen == 2
    assert venv.get_attr("ticks") == [50, 50]
    venv.close()


def _singles(n: int, **kw) -> list[gym.Env]:
    return [gym.make("PneumaGym/GainScheduling-v0", **kw) for _ in range(n)]


def test_adapter_seeds_like_sb3() -> None:
    """seed(s) gives sub-env i the seed s + i at the next reset only; seed(None) draws a
    seed (SB3's VecEnv.seed), it does not leave the envs unseeded."""
    kw = {"scenario": SHORT, "randomization": DomainRandomization()}
    venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=2, seed=None, **kw)
    assert venv.seed(7) == [7, 8]
    first = venv.reset()
    for i, env in enumerate(_singles(2, **kw)):
        np.testing.assert_array_equal(first[i], env.reset(seed=7 + i)[0])
    assert not np.array_equal(venv.reset(), first)  # the seeds were used once
    venv.seed(7)
    np.testing.assert_array_equal(venv.reset(), first)
    seeds = venv.seed(None)
    assert all(isinstance(s, int) for s in seeds) and seeds[1] == seeds[0] + 1
    drawn = venv.reset()
    for i, env in enumerate(_singles(2, **kw)):
        np.testing.assert_array_equal(drawn[i], env.reset(seed=seeds[i])[0])


def test_adapter_keeps_reset_infos() -> None:
    venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=2, seed=0, scenario=SHORT)
    venv.reset()
    assert venv.reset_infos == [{"scenario": "paper-heave"}] * 2
    venv.reset_infos = [{}, {}]
    for _ in range(10):  # to the end of the 0.5 s episodes: autoreset in step_wait
        _, _, dones, _ = venv.step(np.zeros((2, 4), dtype=np.float32))
    assert dones.all()
    assert venv.reset_infos == [{"scenario": "paper-heave"}] * 2


def test_adapter_passes_reset_options_once() -> None:
    kw = {"scenario": SHORT, "randomization": DomainRandomization()}
    venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=2, seed=0, **kw)
    case = EpisodeCase(SHORT, plant_seed=5, sensor_seed=9)
    venv.set_options([{"case": case}, {}])
    obs = venv.reset()
    single = gym.make("PneumaGym/GainScheduling-v0", **kw)
    np.testing.assert_array_equal(obs[0], single.reset(options={"case": case})[0])
    np.testing.assert_array_equal(obs[1], single.reset(seed=1)[0])  # no options: a draw
    venv.set_options({"case": case})  # one dict: for every sub-env
    obs = venv.reset()
    np.testing.assert_array_equal(obs[0], obs[1])
    assert not np.array_equal(venv.reset()[0], obs[0])  # the options were used once
    venv.set_options({"scenario": "paper-heave"})
    with pytest.raises(ValueError, match="unknown reset option 'scenario'"):
        venv.reset()


def test_adapter_attributes_are_shared_and_not_settable() -> None:
    venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=2, seed=0, scenario=SHORT)
    assert venv.get_attr("render_mode") == [None, None]
    assert venv.get_attr("observation_names", indices=[1])[0][0] == "err_leg1_mm/30"
    with pytest.raises(AttributeError, match="no_such"):
        venv.get_attr("no_such")
    with pytest.raises(AttributeError, match="share"):
        venv.set_attr("ticks", 10)
    assert venv.env_method("gains_for", np.zeros(4), indices=[0])[0].shape == (4,)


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
