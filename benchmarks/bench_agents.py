"""Training speed of the agents. Run with ``make bench``; prints, as its last lines::

    train_steps_per_s=<PPO on GainScheduling-v0, 16 native envs, env steps per second>
    train_s_to_fixed=<wall s until the validation J matches the tuned fixed gains, or "not reached">

``train_steps_per_s``: PPO with the packaged hyperparameters (``agents/hyperparams/ppo.yml``,
16 sub-envs of the native vector env, VecNormalize), 65 536 env steps after a 4096-step
warm-up that loads the compiled kernels, no evaluations; best of 2. The same training on
SB3's ``DummyVecEnv`` of 16 single envs runs in the same process as the baseline, and 8
native envs for reference.

``train_s_to_fixed``: PPO learning the gains from scratch (``action_mode="absolute"``:
action 0 is the middle of the gain ranges, J about 3 on ``val-v0``), evaluated on
``val-v0`` every 100 000 steps up to 1 000 000; the wall seconds (evaluations included) of the
first evaluation whose J is at most the validation J of the CMA-ES-tuned fixed gains that
``python -m agents.benchmark`` selected (``results/agents/fixed_gains.json``).
"""

from __future__ import annotations

import agents  # noqa: F401  (first: OMP_WAIT_POLICY before torch and numba load)

# isort: split
import json
import tempfile
import time
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

from agents.sb3_vec import make_sb3_vec_env
from agents.train import TrainSpec, read_evaluations, resolve_spec, train

ENV = "PneumaGym/GainScheduling-v0"
ROOT = Path(__file__).resolve().parents[1]
FIXED = ROOT / "results" / "agents" / "fixed_gains.json"


def _ppo(venv, seed: int = 0):
    import stable_baselines3 as sb3

    _, r = resolve_spec(TrainSpec(env_id=ENV, algo="ppo", eval_suite=None))
    return sb3.PPO(r.policy, venv, seed=seed, device="cpu", verbose=0, **r.model_kwargs), r


def steps_per_s(n_envs: int, steps: int, native: bool = True) -> float:
    """Env steps per second of PPO learning on ``n_envs`` envs (after a warm-up)."""
    import torch

    torch.set_num_threads(1)
    _, r = resolve_spec(TrainSpec(env_id=ENV, algo="ppo", eval_suite=None))
    kw = dict(r.env_kwargs)
    if native:
        venv = make_sb3_vec_env(ENV, n_envs=n_envs, seed=0, **kw)
    else:
        venv = DummyVecEnv([lambda: gym.make(ENV, **kw) for _ in range(n_envs)])
        venv.seed(0)
    venv = VecNormalize(VecMonitor(venv), **r.normalize_kwargs)
    model, r = _ppo(venv)
    model.learn(r.model_kwargs.get("n_steps", 256) * n_envs)  # warm-up
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    rate = (model.num_timesteps - model.n_steps * n_envs) / (time.perf_counter() - t0)
    venv.close()
    return rate


def seconds_to_fixed() -> tuple[str, str]:
    """(train_s_to_fixed, a description of what the run reached)."""
    if not FIXED.is_file():
        return "not measured", f"{FIXED} is missing: run python -m agents.benchmark first"
    target = json.loads(FIXED.read_text())["val_j"]
    with tempfile.TemporaryDirectory() as tmp:
        spec = TrainSpec(env_id=ENV, algo="ppo", seed=0, timesteps=1_000_000,
                         env_kwargs={"action_mode": "absolute"}, eval_suite="val-v0",
                         eval_freq=100_000, checkpoint_freq=1_000_000, out=Path(tmp) / "run",
                         progress=False)
        train(spec)
        rows = read_evaluations(spec.run_dir)
    hit = next((r for r in rows if r["val_j_mean"] <= target), None)
    best = min(rows, key=lambda r: r["val_j_mean"])
    what = (f"val J {rows[0]['val_j_mean']:.3f} at {rows[0]['timesteps']:.0f} steps, best "
            f"{best['val_j_mean']:.3f} at {best['timesteps']:.0f} steps ({best['wall_s']:.0f} "
            f"s); target {target:.3f} (the fixed gains)")
    return ("not reached" if hit is None else f"{hit['wall_s']:.0f}"), what


def main() -> None:
    native16 = max(steps_per_s(16, 65_536) for _ in range(2))
    native8 = steps_per_s(8, 32_768)
    dummy16 = steps_per_s(16, 16_384, native=False)
    print(f"PPO on {ENV}, packaged hyperparameters (train-v0, preview 4), 1 torch thread")
    print(f"16 native envs {native16:.0f} steps/s, 8 native envs {native8:.0f} steps/s, "
          f"16 DummyVecEnv envs {dummy16:.0f} steps/s: native/dummy = "
          f"{native16 / dummy16:.2f}x")
    t0 = time.perf_counter()
    to_fixed, what = seconds_to_fixed()
    print(f"learning from scratch (absolute gains): {what}; {time.perf_counter() - t0:.0f} s")
    print(f"train_steps_per_s={native16:.0f}")
    print(f"train_s_to_fixed={to_fixed}")


if __name__ == "__main__":
    main()
