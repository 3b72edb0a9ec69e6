"""python -m agents.export: the exported policies (ONNX through onnxruntime, the plain
numpy forward pass) act as stable-baselines3's deterministic policy on the observations
of real episodes, normalisation and output transform included; the sheet describes the
env the policy was trained on; bad input is one line and exit status 2.

The agents are tiny (a few hundred env steps): the test is about the export, not the
skill."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from agents import export
from agents.deploy import NumpyPolicy, OnnxPolicy, PolicyFileError, load_policy
from agents.evaluate import load_model
from agents.train import TrainSpec, train
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.envs.features import describe_channel
from pneuma_gym.randomization import DomainRandomization
from pneuma_gym.scenarios import get_scenario

GT, GS, VC = "PneumaGym/GainTuning-v0", "PneumaGym/GainScheduling-v0", "PneumaGym/ValveControl-v0"
#: observations per env id that every exported policy is checked on
N_OBS = 10_000
QUICK = {"suite": "train-v0-quick"}
ENV_KWARGS = {GT: QUICK, GS: {**QUICK, "preview_intervals": 4},
              VC: {**QUICK, "mode": "residual", "preview_intervals": 4}}
#: tiny entries: PPO on every env id, SAC and TD3 on one each (every output transform)
ENTRIES = {
    ("ppo", GT): {"n_timesteps": 16, "n_steps": 8, "batch_size": 8, "n_epochs": 1},
    ("ppo", GS): {"n_timesteps": 256, "n_steps": 64, "batch_size": 64, "n_epochs": 2},
    ("ppo", VC): {"n_timesteps": 256, "n_steps": 64, "batch_size": 64, "n_epochs": 2},
    ("sac", VC): {"n_timesteps": 160, "buffer_size": 1000, "learning_starts": 64,
                  "batch_size": 32},
    ("td3", GS): {"n_timesteps": 160, "buffer_size": 1000, "learning_starts": 64,
                  "batch_size": 32},
}
NETS = {"ppo": "dict(net_arch=[16, 16], activation_fn=nn.Tanh, log_std_init=-1.0)",
        "sac": "dict(net_arch=[16, 16])", "td3": "dict(net_arch=[16, 16])"}


def train_tiny(tmp: Path, algo: str, env_id: str, entry: dict, env_kwargs: dict) -> Path:
    """A finished tiny run (2 envs, VecNormalize, no evaluations) and its folder."""
    name = f"{env_id.split('/')[-1]}-{algo}"
    conf = tmp / f"{name}.yml"
    conf.write_text(yaml.safe_dump({env_id: {
        "policy": "MlpPolicy", "n_envs": 2, "normalize": True, "env_kwargs": env_kwargs,
        "policy_kwargs": NETS[algo], **entry}}))
    spec = TrainSpec(env_id, algo, conf_file=conf, out=tmp / name, eval_suite=None,
                     checkpoint_freq=10**9, progress=False)
    train(spec)
    return spec.run_dir


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    tmp = tmp_path_factory.mktemp("runs")
    return {key: train_tiny(tmp, *key, entry, ENV_KWARGS[key[1]])
            for key, entry in ENTRIES.items()}


def record_observations(env_id: str, policy, n: int = N_OBS) -> np.ndarray:
    """At least ``n`` observations (float32) of episodes of ``env_id`` played by
    ``policy``: 16 sub-envs of the native vector env on the procedural train suite
    (interval envs), or the one observation of each of ``n`` episodes of randomised plants and
    short scenarios (GainTuning, whose episodes are one decision each: a rollout would
    add nothing to the observations)."""
    if env_id == GT:
        short = [get_scenario(s, duration_s=0.5) for s in ("paper-heave", "random-smooth")]
        vec = gym.make_vec(env_id, num_envs=500, vectorization_mode="vector_entry_point",
                           scenario=short, randomization=DomainRandomization()).unwrapped
        seen = [vec.reset_envs(range(500), seeds=[s * 500 + i for i in range(500)])[0]
                for s in range(n // 500)]
        vec.close()
        return np.concatenate(seen)
    # the procedural suite: every episode a new plant and scenario (the quick suite's 3
    # cases would repeat the same few noise-free trajectories)
    vec = gym.make_vec(env_id, num_envs=16, vectorization_mode="vector_entry_point",
                       **{**ENV_KWARGS[env_id], "suite": "train-proc-v0"}).unwrapped
    obs, _ = vec.reset(seed=0)
    seen = [obs]
    while sum(len(o) for o in seen) < n:
        obs, *_ = vec.step(policy(obs))  # auto-resets (next-step mode)
        seen.append(obs)
    vec.close()
    return np.concatenate(seen)


@pytest.fixture(scope="module")
def observations(runs: dict[tuple[str, str], Path]) -> dict[str, np.ndarray]:
    """Observations of each env id's episodes, played by its PPO agent (numpy export)."""
    out = {}
    for env_id in ENV_IDS:
        policy = NumpyPolicy(export.numpy_arrays(*load_model(runs["ppo", env_id], "final")[1:]))
        out[env_id] = record_observations(env_id, policy)
    return out


@pytest.mark.parametrize("key", list(ENTRIES), ids=lambda k: f"{k[0]}-{k[1].split('/')[1]}")
def test_exported_policies_act_as_sb3_predict(tmp_path: Path, runs, observations, key) -> None:
    env_id = key[1]
    obs = observations[env_id]
    assert obs.shape[0] >= N_OBS and obs.dtype == np.float32
    assert np.unique(obs, axis=0).shape[0] > N_OBS // 10  # episodes, not one state
    _, model, stats = load_model(runs[key], "final")
    assert stats is not None and stats.norm_obs  # the statistics matter below
    expected = model.predict(stats.normalize_obs(obs), deterministic=True)[0]
    assert np.ptp(expected, axis=0).max() > 1e-3  # the actions vary: a real comparison
    for fmt in ("onnx", "numpy"):
        out = tmp_path / f"policy{export.SUFFIX[fmt]}"
        assert export.main([str(runs[key]), "--format", fmt, "--out", str(out),
                            "--which", "final"]) == 0
        policy = load_policy(out)
        assert isinstance(policy, OnnxPolicy if fmt == "onnx" else NumpyPolicy)
        got = policy(obs)
        assert got.shape == expected.shape and got.dtype == np.float32
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5, err_msg=fmt)
        # batch 1, as a rig's loop calls it (BLAS may round another way than at batch n)
        np.testing.assert_allclose(policy(obs[:1]), expected[:1], rtol=0, atol=1e-5)
    # without the statistics folded in the actions differ: the check above can fail
    raw = model.predict(obs, deterministic=True)[0]
    assert np.abs(raw - expected).max() > 1e-3


def test_the_sheet_describes_the_env(tmp_path: Path, runs) -> None:
    run = runs["ppo", VC]
    policy_file, json_path, md_path = export.export(run, "onnx", tmp_path / "p.onnx", "final")
    assert (json_path, md_path) == (tmp_path / "p.json", tmp_path / "p.md")
    sheet = json.loads(json_path.read_text())
    env = gym.make(VC, **ENV_KWARGS[VC]).unwrapped
    names = [c["name"] for c in sheet["observation"]["channels"]]
    assert names == list(env.observation_names) and len(names) == 27 + 12 + 3
    assert [c["index"] for c in sheet["observation"]["channels"]] == list(range(len(names)))
    assert sheet["policy"]["input"]["shape"] == ["batch", len(names)]
    assert sheet["timing"] == {"control_period_s": 0.001, "decision_interval_s": 0.01,
                               "ticks_per_decision": 10, "preview_intervals": 4}
    assert [(c["low"], c["high"]) for c in sheet["action"]["components"]] == [(-1, 1)] * 3
    assert "0.3 * a_v" in sheet["action"]["rule"]
    base = sheet["base_controller"]
    assert base["controller"] == "cooperative"
    hand = [g["value"] for g in base["gains"]]
    from pneuma_gym.controllers.defaults import hand_tuned

    assert hand == list(hand_tuned("cooperative").values)
    assert sheet["env"] == {"id": VC, "kwargs": ENV_KWARGS[VC]}
    _, _, stats = load_model(run, "final")
    np.testing.assert_array_equal(sheet["policy"]["normalization"]["mean"], stats.obs_rms.mean)
    assert sheet["policy"]["normalization"]["clip_obs"] == stats.clip_obs
    tr = sheet["training"]
    assert tr["algo"] == "ppo" and tr["timesteps"] >= 256
    assert len(tr["sha256"]["model.zip"]) == 64 and tr["sha256"]["vecnormalize.pkl"]
    assert tr["train_suite"]["suite"] == "train-v0-quick"
    assert len(tr["train_suite"]["fingerprint"]) == 64
    assert sheet["policy"]["sha256"] == export._sha256(policy_file)
    md = md_path.read_text()
    for name in names:
        assert f"`{name}`" in md
    assert "10 ms" in md and "Kp_a" in md and tr["sha256"]["model.zip"] in md


def test_the_sheet_of_a_gain_env_names_the_gains(tmp_path: Path, runs) -> None:
    _, json_path, _ = export.export(runs["td3", GS], "numpy", tmp_path / "p.npz", "final")
    sheet = json.loads(json_path.read_text())
    assert sheet["policy"]["output_transform"] == "rescale"
    assert [c["meaning"] for c in sheet["action"]["components"]] == [
        f"gain {n} of the cooperative controller" for n in ("Kp_a", "Ki_a", "Kp_d", "Ki_d")]
    assert "4 ** a" in sheet["action"]["rule"]
    assert sheet["timing"]["ticks_per_decision"] == 50


def test_every_channel_of_every_env_is_described() -> None:
    for env_id in ENV_IDS:
        kw = {} if env_id == GT else {"preview_intervals": 2}
        for name in gym.make(env_id, **kw).unwrapped.observation_names:
            d = describe_channel(name)
            assert d["quantity"] and d["compute"] and d["scale"] > 0, name
    with pytest.raises(ValueError, match="not one of"):
        describe_channel("err_leg4_mm/30")


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], named: str) -> None:
    assert export.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and named in err, err
    assert "Traceback" not in err


def test_bad_input_is_one_line_and_status_2(tmp_path: Path, runs,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    run = str(runs["ppo", GS])
    _one_line_error(capsys, [str(tmp_path / "nowhere")], "has no config.json")
    _one_line_error(capsys, [run, "--format", "tflite"], "format")
    _one_line_error(capsys, [run], "has no best_model.zip (trained without evaluations?")
    _one_line_error(capsys, [run, "--which", "worst"], "which must be one of")
    _one_line_error(capsys, [run, "--which", "final", "--out", str(tmp_path / "p.npz")],
                    "must end in .onnx")
    empty = tmp_path / "no-model"
    empty.mkdir()
    (empty / "config.json").write_text((runs["ppo", GS] / "config.json").read_text())
    _one_line_error(capsys, [str(empty), "--which", "final"], "has no model.zip")
    (empty / "model.zip").write_bytes(b"not a zip")
    _one_line_error(capsys, [str(empty), "--which", "final"], "cannot be loaded")
    assert not list(tmp_path.glob("p.*"))  # nothing written on a refusal


def test_a_policy_file_that_is_not_one_is_refused(tmp_path: Path) -> None:
    for name in ("x.onnx", "x.npz", "x.pt"):
        (tmp_path / name).write_bytes(b"junk")
        with pytest.raises(PolicyFileError):
            load_policy(tmp_path / name)
    with pytest.raises(PolicyFileError, match="no policy file"):
        load_policy(tmp_path / "missing.onnx")
    np.savez(tmp_path / "y.npz", obs_mean=np.zeros(3))
    with pytest.raises(PolicyFileError, match="layout version None"):
        load_policy(tmp_path / "y.npz")
    np.savez(tmp_path / "z.npz", version=1, obs_mean=np.zeros(3))
    with pytest.raises(PolicyFileError, match="lack"):
        load_policy(tmp_path / "z.npz")
