"""stable-baselines3 on the PneumaGym envs: SB3's checker, the VecEnv adapter, the
rl-zoo3 hyperparameter files, training (evaluations, checkpoints, resume after SIGKILL,
seeds), evaluation beside the fixed-gain baseline, and rl-zoo3 itself on the same files
(torch comes from the ``rl`` extra, rl-zoo3 from ``zoo``)."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3 as sb3  # the rl extra, installed by `make test`
import yaml
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.utils import LinearSchedule

from agents import evaluate, hyperparams
from agents.hyperparams import HyperparamError, parse_kwargs, parse_overrides, resolve
from agents.sb3_vec import make_sb3_vec_env, make_suite_vec_env
from agents.train import TrainError, TrainSpec, read_evaluations, train
from pneuma_gym import protocol, scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.envs.episodes import EpisodeCase
from pneuma_gym.randomization import DomainRandomization

ROOT = Path(__file__).resolve().parents[1]
SHORT = scenarios.get_scenario("paper-heave", duration_s=0.5)
GS = "PneumaGym/GainScheduling-v0"
EVAL = "val-v0-quick"   # 3 cases, 13 s
#: a tiny PPO entry: 2 envs x 64 steps per rollout on the quick train suite
TINY_PPO = {"n_timesteps": 512, "policy": "MlpPolicy", "n_envs": 2, "normalize": True,
            "env_kwargs": {"suite": "train-v0-quick"}, "n_steps": 64, "batch_size": 64,
            "n_epochs": 2, "gamma": 0.98, "learning_rate": "lin_3e-4",
            "policy_kwargs": "dict(net_arch=[16], activation_fn=nn.Tanh, log_std_init=-1.0)"}
TINY_SAC = {"n_timesteps": 192, "n_envs": 2, "normalize": True,
            "env_kwargs": {"suite": "train-v0-quick"}, "buffer_size": 1000,
            "learning_starts": 64, "batch_size": 32, "gradient_steps": 1,
            "policy_kwargs": "dict(net_arch=[16])"}


def _conf(tmp_path: Path, entry: dict, env_id: str = GS, name: str = "tiny.yml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({env_id: entry}))
    return path


def _spec(tmp_path: Path, out: str = "run", entry: dict | None = None, algo: str = "ppo",
          **kw) -> TrainSpec:
    conf = _conf(tmp_path, TINY_PPO if entry is None else entry, name=f"{out}.yml")
    kw = {"eval_suite": EVAL, "eval_freq": 200, "checkpoint_freq": 256,
          "progress": False, **kw}
    return TrainSpec(GS, algo, conf_file=conf, out=tmp_path / out, **kw)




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


def test_adapter_pins_reset_options_on_every_reset() -> None:
    """make_suite_vec_env: sub-env i plays case i at reset() and at every auto-reset."""
    venv = make_suite_vec_env(GS, EVAL)
    suite = protocol.get_suite(EVAL)
    assert venv.num_envs == len(suite) == 3
    first = venv.reset()
    single = gym.make(GS, suite=EVAL)
    for i in range(3):
        np.testing.assert_array_equal(first[i], single.reset(options={"suite_case": i})[0])
    steps = [round(c.build_scenario().duration_s / 0.05) for c in suite]  # 120, 80, 60
    ended = {}
    for k in range(1, max(steps) + 1):
        obs, _, dones, _ = venv.step(np.zeros((3, 4), dtype=np.float32))
        for i in np.flatnonzero(dones):
            ended.setdefault(int(i), (k, obs[i].copy()))
    assert {i: k for i, (k, _) in ended.items()} == dict(enumerate(steps))
    for i, (_, reset_obs) in ended.items():  # the auto-reset played the same case again
        np.testing.assert_array_equal(reset_obs, first[i])
    with pytest.raises(ValueError, match="reset_options"):
        make_sb3_vec_env(GS, n_envs=2, reset_options=[{}], scenario=SHORT)


# ------------------------------------------------------------ hyperparameter files


@pytest.mark.parametrize("algo", hyperparams.ALGOS)
def test_packaged_files_have_every_env_in_rl_zoo_format(algo: str) -> None:
    """Every id, rl-zoo3's keys, numbers that PyYAML reads as numbers (rl-zoo3 passes a
    string such as "1e-3" on unparsed), and each entry resolves."""
    entries = yaml.safe_load(hyperparams.default_conf_file(algo).read_text())
    assert set(entries) == set(ENV_IDS)
    for env_id, entry in entries.items():
        for key in ("n_timesteps", "policy", "n_envs", "normalize", "env_kwargs"):
            assert key in entry, (algo, env_id, key)
        assert entry["env_kwargs"]["suite"] == "train-v0"
        if env_id != "PneumaGym/GainTuning-v0":
            assert entry["env_kwargs"]["preview_intervals"] == 4
            assert entry["env_kwargs"]["action_rate_penalty"] == 0.0
        for key, value in entry.items():
            if isinstance(value, str) and key not in ("policy", "policy_kwargs", "ent_coef",
                                                      "noise_type", "learning_rate"):
                pytest.fail(f"{algo}.yml {env_id} {key}: string {value!r}")
            if key == "learning_rate" and isinstance(value, str):
                assert value.startswith("lin_")
        r = resolve(entry, algo)
        assert r.normalize and r.normalize_kwargs == {"gamma": entry["gamma"]}
        assert isinstance(r.n_timesteps, int) and r.n_timesteps >= 10_000
        if algo == "ppo":
            assert r.model_kwargs["policy_kwargs"]["log_std_init"] == -1.0
        if algo == "td3":
            assert r.noise == ("normal", 0.05)
        env = gym.make(env_id, **r.env_kwargs)  # the env takes the entry's arguments
        assert env.action_space.shape[0] in (3, 4)


def test_hyperparams_entry_overrides_and_errors(tmp_path: Path) -> None:
    hp = hyperparams.load_hyperparams("ppo", GS, overrides={"n_steps": 32})
    assert hp["n_steps"] == 32 and hp["env_kwargs"]["suite"] == "train-v0"
    merged = hyperparams.merge_env_kwargs(hp, {"suite": "train-v0-quick", "max_scale": 2.0})
    assert merged["env_kwargs"]["suite"] == "train-v0-quick"
    assert merged["env_kwargs"]["preview_intervals"] == 4 and "max_scale" not in hp["env_kwargs"]
    with pytest.raises(HyperparamError, match="no entry for 'PneumaGym/Nope-v0'; valid ids: "
                                              "PneumaGym/GainScheduling-v0"):
        hyperparams.load_hyperparams("ppo", "PneumaGym/Nope-v0")
    with pytest.raises(HyperparamError, match="unknown algorithm 'a2c'"):
        hyperparams.default_conf_file("a2c")
    with pytest.raises(HyperparamError, match="does not exist"):
        hyperparams.load_hyperparams("ppo", GS, tmp_path / "none.yml")
    (tmp_path / "bad.yml").write_text("a: [1,\n")
    with pytest.raises(HyperparamError, match="not valid YAML"):
        hyperparams.load_hyperparams("ppo", GS, tmp_path / "bad.yml")


def test_rl_zoo_strings_are_parsed_without_eval() -> None:
    from torch import nn

    kw = parse_kwargs("dict(net_arch=dict(pi=[64, 64], vf=[32]), activation_fn=nn.ReLU, "
                      "log_std_init=-1, ortho_init=False, optimizer_kwargs={'eps': 1e-5})")
    assert kw == {"net_arch": {"pi": [64, 64], "vf": [32]}, "activation_fn": nn.ReLU,
                  "log_std_init": -1, "ortho_init": False, "optimizer_kwargs": {"eps": 1e-5}}
    assert parse_kwargs("dict(activation_fn=th.nn.Tanh)")["activation_fn"] is nn.Tanh
    for text in ("__import__('os').system('true')", "dict(a=os.system)",
                 "dict(a=nn.functional)", "dict(a=(lambda: 1))", "dict(**x)", "[1, 2]",
                 "dict(a=nn.init)"):
        with pytest.raises(HyperparamError):
            parse_kwargs(text)
    r = resolve({"n_timesteps": "1e3", "learning_rate": "lin_3e-4", "clip_range": 0.2,
                 "normalize": "dict(norm_obs=True, norm_reward=False)", "gamma": 0.9,
                 "train_freq": [1, "episode"], "noise_type": "ornstein-uhlenbeck",
                 "noise_std": 0.2, "batch_size": "64"}, "td3")
    assert r.n_timesteps == 1000 and r.n_envs == 1 and r.noise == ("ornstein-uhlenbeck", 0.2)
    assert isinstance(r.model_kwargs["learning_rate"], LinearSchedule)
    assert r.model_kwargs["learning_rate"](1.0) == pytest.approx(3e-4)
    assert r.model_kwargs["learning_rate"](0.25) == pytest.approx(7.5e-5)
    assert r.model_kwargs["clip_range"] == 0.2 and r.model_kwargs["batch_size"] == 64
    assert r.model_kwargs["train_freq"] == (1, "episode")
    assert r.normalize and r.normalize_kwargs == {"norm_obs": True, "norm_reward": False,
                                                  "gamma": 0.9}
    for bad, match in (({"learning_rate": "exp_1"}, "learning_rate must be"),
                       ({"n_envs": 0}, "n_envs must be"), ({"noise_type": "pink"}, "pink"),
                       ({"normalize": 3}, "normalize must be"), ({}, None)):
        entry = {"n_timesteps": 10, **bad} if bad else {}
        with pytest.raises(HyperparamError, match=match or "no n_timesteps"):
            resolve(entry, "ppo")
    assert parse_overrides(["n_steps:128", "lr:1e-3", "norm:true", "suite:train-v0",
                            "net:[64, 64]", "path:a:b.json", "kw:dict(a=1)"]) == {
        "n_steps": 128, "lr": 1e-3, "norm": True, "suite": "train-v0", "net": [64, 64],
        "path": "a:b.json", "kw": "dict(a=1)"}
    with pytest.raises(HyperparamError, match="key:value"):
        parse_overrides(["n_steps"])


# ------------------------------------------------------------------------ training


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[TrainSpec, object]:
    """One tiny PPO run with evaluations and checkpoints, shared by the tests below."""
    tmp = tmp_path_factory.mktemp("tiny")
    spec = _spec(tmp)
    return spec, train(spec)


def test_train_writes_the_run_folder(tiny_run: tuple[TrainSpec, object]) -> None:
    spec, result = tiny_run
    run = spec.run_dir
    assert result.timesteps == 512 and result.start_timesteps == 0 and result.wall_s > 0
    for name in ("config.json", "model.zip", "vecnormalize.pkl", "best_model.zip",
                 "best_vecnormalize.pkl", "best.json", "result.json", "evaluations.csv"):
        assert (run / name).is_file(), name
    config = json.loads((run / "config.json").read_text())
    assert config["spec"]["env_id"] == GS and config["spec"]["eval_suite"] == EVAL
    assert config["hyperparams"]["n_steps"] == 64
    assert config["hyperparams"]["env_kwargs"] == {"suite": "train-v0-quick"}
    rows = read_evaluations(run)
    assert [r["timesteps"] for r in rows] == [200, 400, 512]  # every 200 steps and the end
    assert list(rows[0]) == ["timesteps", "wall_s", "val_j_mean", "j_heave-square-20mm",
                             "j_pitch-square", "j_random-smooth-a"]
    for r in rows:
        assert r["val_j_mean"] == pytest.approx(np.mean([r[k] for k in r if k[:2] == "j_"]))
    best = json.loads((run / "best.json").read_text())
    assert best["val_j"] == pytest.approx(min(r["val_j_mean"] for r in rows))
    assert result.best_val_j == best["val_j"]
    steps = sorted(int(p.name.split("_")[2]) for p in (run / "checkpoints").glob("*.json"))
    assert steps == [256, 512]
    for n in steps:
        assert (run / "checkpoints" / f"rl_model_vecnormalize_{n}_steps.pkl").is_file()


def test_evaluation_rows_are_the_j_that_evaluate_run_gives(
        tiny_run: tuple[TrainSpec, object]) -> None:
    """The last row of evaluations.csv (final model, final statistics, eval env of
    EvalCallback) and agents.evaluate on the same suite agree per case (SB3's float32
    rewards against float64 sums)."""
    spec, _ = tiny_run
    last = read_evaluations(spec.run_dir)[-1]
    j = evaluate.evaluate_run(spec.run_dir, EVAL, which="final")
    ids = protocol.get_suite(EVAL).case_ids
    np.testing.assert_allclose(j, [last[f"j_{c}"] for c in ids], rtol=1e-5)
    assert evaluate.evaluate_run(spec.run_dir, EVAL).shape == (3,)  # the best model


def test_evaluate_cli_prints_agent_baseline_and_iqm(tiny_run: tuple[TrainSpec, object],
                                                   capsys: pytest.CaptureFixture) -> None:
    spec, _ = tiny_run
    assert evaluate.main([str(spec.run_dir), "--suite", "test-v0-quick"]) == 0
    out = capsys.readouterr().out
    for word in ("agent", "baseline", "paper-heave", "paper-single-0.5", "random-smooth-a",
                 "IQM"):
        assert word in out
    assert evaluate.main([str(spec.run_dir / "nothing")]) == 2
    assert evaluate.main([str(spec.run_dir), "--suite", "test-v9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "no config.json" in err[0] and "test-v0" in err[1]


def test_same_seed_same_parameters(tmp_path: Path) -> None:
    def params(out: str, seed: int) -> dict:
        entry = {**TINY_PPO, "n_timesteps": 128}
        train(_spec(tmp_path, out, entry, seed=seed, eval_suite=None))
        model = sb3.PPO.load(tmp_path / out / "model.zip", device="cpu")
        return {k: v.numpy() for k, v in model.policy.state_dict().items()}

    a, b, c = params("a", 3), params("b", 3), params("c", 4)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not all(np.array_equal(a[k], c[k]) for k in a)


def test_refusals_and_user_errors(tmp_path: Path, tiny_run: tuple[TrainSpec, object],
                                  capsys: pytest.CaptureFixture) -> None:
    spec, _ = tiny_run
    with pytest.raises(TrainError, match="holds a finished run"):
        train(spec)
    with pytest.raises(TrainError, match=r"saved config differs \(seed: 0 -> 1"):
        train(TrainSpec(**{**spec.__dict__, "seed": 1}), resume=True)
    with pytest.raises(TrainError, match="nothing to resume"):
        train(_spec(tmp_path, "empty"), resume=True)
    assert train(spec, resume=True).timesteps == 512  # finished: not trained again
    for bad, match in (({"env_id": "PneumaGym/Nope-v0"}, "env id"),
                       ({"algo": "a2c"}, "algorithm"), ({"eval_freq": 0}, "eval_freq"),
                       ({"eval_suite": "val-v9"}, "val-v0")):
        with pytest.raises(TrainError, match=match):
            TrainSpec(**{"env_id": GS, "algo": "ppo", **bad})
    with pytest.raises(TrainError, match="did you mean 'suite'"):
        train(_spec(tmp_path, "kw", env_kwargs={"suit": "x"}))
    with pytest.raises(TrainError, match=r"ppo: .*no_such"):
        train(_spec(tmp_path, "hp", hyperparams={"no_such": 1}))
    assert not (tmp_path / "hp").exists() and not (tmp_path / "kw").exists()
    from agents.train import main

    conf = str(_conf(tmp_path, TINY_PPO))
    for argv, match in ((["--env-kwargs", "suite:nope"], "nope"),
                        (["--hyperparams", "n_steps"], "key:value"),
                        (["--resume"], "nothing to resume")):
        assert main(["--conf-file", conf, "--no-progress", "--out", str(tmp_path / "cli"),
                     *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and match in err, err
        assert err.startswith("python -m agents.train: error: "), err
    with pytest.raises(SystemExit) as exc:
        main(["--algo", "a2c"])
    assert exc.value.code == 2


@pytest.mark.filterwarnings("ignore::tqdm.TqdmExperimentalWarning")  # SB3 hides it too
def test_tensorboard_logs_and_progress_bar_or_a_clear_error(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    entry = {**TINY_PPO, "n_timesteps": 128}
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if not installed
        with pytest.raises(TrainError, match=r"tensorboard package: pip install -e '\.\[tb\]'"):
            train(_spec(tmp_path, "notb", entry, tensorboard=True, eval_suite=None))
    pytest.importorskip("tensorboard")
    train(_spec(tmp_path, "tb", entry, tensorboard=True, eval_suite=None, progress=True))
    assert list((tmp_path / "tb" / "tensorboard").rglob("events.out.tfevents.*"))


def test_sac_resumes_with_its_replay_buffer(tmp_path: Path) -> None:
    """A run that stops after a checkpoint (here an exception, as a crash) resumes from it:
    replay buffer, VecNormalize and step counter restored, trained to the same total."""
    from stable_baselines3.common.callbacks import BaseCallback

    spec = _spec(tmp_path, "sac", TINY_SAC, algo="sac", eval_suite=None, checkpoint_freq=128)

    class Crash(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps > 140:
                raise KeyboardInterrupt
            return True

    original = sb3.SAC.learn

    def learn_then_crash(self, *args, callback=None, **kw):
        return original(self, *args, callback=[*callback, Crash()], **kw)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(sb3.SAC, "learn", learn_then_crash)
        with pytest.raises(KeyboardInterrupt):
            train(spec)
    assert not (spec.run_dir / "result.json").exists()
    loaded = {}
    original_load = sb3.SAC.load_replay_buffer

    def spy(self, path, *a, **kw):
        original_load(self, path, *a, **kw)
        loaded["size"] = self.replay_buffer.size()

    with pytest.MonkeyPatch.context() as m:
        m.setattr(sb3.SAC, "load_replay_buffer", spy)
        result = train(spec, resume=True)
    # 64 steps of 2 envs, less the last: SB3 calls the callbacks (the checkpoint) before
    # it stores the step's transition
    assert loaded["size"] == 128 // 2 - 1
    assert result.start_timesteps == 128 and result.timesteps == 192


@pytest.mark.slow
def test_a_run_killed_with_sigkill_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    """Training in a subprocess, SIGKILL after its first checkpoint, then --resume: the
    step counter goes on from the checkpoint to the same total; the evaluations of the
    killed session up to the checkpoint stay in evaluations.csv."""
    conf = _conf(tmp_path, {**TINY_PPO, "n_timesteps": 1024})
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "agents.train", "--conf-file", str(conf), "--out", str(out),
            "--eval-suite", EVAL, "--eval-freq", "128", "--checkpoint-freq", "256",
            "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    marker = out / "checkpoints" / "rl_model_256_steps.json"
    deadline = time.monotonic() + 120
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert marker.exists() and not (out / "result.json").exists(), proc.stderr.read()
    before = [r["timesteps"] for r in read_evaluations(out)]
    assert 256 in before
    from agents.train import main

    assert main(["--out", str(out), "--resume", "--no-progress"]) == 0  # flags from config
    result = json.loads((out / "result.json").read_text())
    assert result["start_timesteps"] == 256 and result["timesteps"] == 1024
    assert sorted(p.name for p in (out / "checkpoints").glob("*.json")) == [
        "rl_model_1024_steps.json", "rl_model_768_steps.json"]  # the two newest kept
    steps = [r["timesteps"] for r in read_evaluations(out)]
    assert steps == list(range(128, 1025, 128))  # 128 and 256 from before the kill
    wall = [r["wall_s"] for r in read_evaluations(out)]
    assert wall == sorted(wall)  # the resumed session adds its time to the checkpoint's
    model = sb3.PPO.load(out / "model.zip", device="cpu")
    assert model.num_timesteps == 1024


# ---------------------------------------------------------------------- evaluation


TUNED = (55.0, 12.0, 30.0, 6.0)  # some cooperative gains other than the hand-tuned ones


@pytest.mark.parametrize(("env_id", "kw"), [
    ("PneumaGym/GainTuning-v0", {}),
    ("PneumaGym/GainTuning-v0", {"action_mode": "scale", "base_gains": "tuned"}),
    ("PneumaGym/GainScheduling-v0", {"reward_scale": 2.0, "preview_intervals": 4}),
    ("PneumaGym/GainScheduling-v0", {"action_mode": "absolute", "base_gains": "tuned"}),
    ("PneumaGym/GainScheduling-v0", {"controller": "pid"}),
    ("PneumaGym/ValveControl-v0", {"mode": "residual", "base_gains": "tuned"}),
    ("PneumaGym/ValveControl-v0", {"mode": "direct", "base_gains": "tuned"}),
])
def test_baseline_is_the_fixed_gain_j_of_evaluate_suite(env_id: str, kw: dict,
                                                        tmp_path: Path) -> None:
    """The env's fixed-gain episode J (minus its return over reward_scale) is the J that
    evaluate_suite gives for the same gains and cases, to 1e-9 relative; base gains from
    a best_gains.json; direct valve control is compared with its base controller, not
    with zero commands."""
    from pneuma_gym.controllers.gains import GainSet

    suite = "test-v0-quick"
    controller = kw.get("controller", "cooperative")
    gains = hand_tuned(controller).values
    if kw.get("base_gains") == "tuned":
        GainSet("cooperative", "shared", TUNED).save(tmp_path / "best_gains.json")
        kw = {**kw, "base_gains": str(tmp_path / "best_gains.json")}
        gains = TUNED
    j = evaluate.baseline_j(env_id, {"suite": "train-v0", **kw}, suite)
    ref = protocol.evaluate_suite(controller, gains, suite)
    np.testing.assert_allclose(j, ref.per_case[0], rtol=1e-9)


@pytest.mark.slow
def test_rl_zoo3_trains_on_the_same_hyperparameter_file(tmp_path: Path) -> None:
    pytest.importorskip("rl_zoo3")
    argv = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", GS,
            "--gym-packages", "pneuma_gym", "--conf-file",
            str(ROOT / "agents" / "hyperparams" / "ppo.yml"), "-n", "64", "-f",
            str(tmp_path / "logs"), "--seed", "0", "--eval-freq", "-1", "--device", "cpu",
            "--hyperparams", "n_envs:2", "n_steps:32", "batch_size:32", "n_epochs:1"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_WAIT_POLICY": "PASSIVE"}
    done = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    run = tmp_path / "logs" / "ppo" / "PneumaGym-GainScheduling-v0_1"
    assert (run / "PneumaGym-GainScheduling-v0.zip").is_file()
    assert (run / "PneumaGym-GainScheduling-v0" / "vecnormalize.pkl").is_file()
    assert "Normalization activated: {'gamma': 0.98}" in done.stdout
