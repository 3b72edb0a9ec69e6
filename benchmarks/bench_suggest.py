"""Speed of the amortised tuner and of its RL training. Run with ``make bench``; prints,
as its last lines::

    suggest_ms=<median ms of one forward pass of the shipped tuner>
    suggest_total_s=<s of python -m agents.suggest's work after imports: features, forward
                     pass and its two simulations (paper-heave, 20 s)>
    contextual_episodes_per_s=<PPO on GainTuning-v0 over fresh train-proc-v0 draws>

Baselines run in the same process: the per-case alternative to a forward pass, a CMA-ES
search of 128 rollouts on the same case (the labels' search of ``python -m
agents.amortized``), and PPO on GainTuning-v0 over the 8 fixed cases of ``train-v0`` (the
procedural draws' overhead is the ratio). PPO: the packaged hyperparameters, 16 native
sub-envs, 1 torch thread, 2048 episodes after a 512-episode warm-up, best of 2.
"""

from __future__ import annotations

import agents  # noqa: F401  (first: OMP_WAIT_POLICY before torch and numba load)

# isort: split
import time

import numpy as np

from agents import suggest
from agents.amortized_search import SearchSettings, gains_of, search
from agents.gain_tuner import GainTuner
from agents.sb3_vec import make_sb3_vec_env
from agents.train import TrainSpec, resolve_spec
from pneuma_gym.evaluation import evaluate

ENV = "PneumaGym/GainTuning-v0"


def episodes_per_s(suite: str, episodes: int = 2048) -> float:
    """Episodes per second of PPO learning on GainTuning-v0 over ``suite``."""
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(1)
    _, r = resolve_spec(TrainSpec(env_id=ENV, algo="ppo", eval_suite=None,
                                  env_kwargs={"suite": suite, "action_mode": "scale",
                                              "reward": "log-cost"}))
    venv = VecNormalize(VecMonitor(make_sb3_vec_env(ENV, n_envs=16, seed=0,
                                                    **r.env_kwargs)), **r.normalize_kwargs)
    model = sb3.PPO(r.policy, venv, seed=0, device="cpu", verbose=0, **r.model_kwargs)
    model.learn(512)  # warm-up: kernels loaded, first draws realised
    t0 = time.perf_counter()
    start = model.num_timesteps
    model.learn(episodes, reset_num_timesteps=False)
    rate = (model.num_timesteps - start) / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> None:
    tuner = GainTuner.load(suggest.DEFAULT_MODEL)
    obs, _ = suggest.observation("paper-heave", "paper-rig")
    tuner.gains(obs)
    times = []
    for _ in range(1000):
        t0 = time.perf_counter()
        tuner.gains(obs)
        times.append(time.perf_counter() - t0)
    forward_ms = 1e3 * float(np.median(times))
    suggest.suggest("paper-heave", "paper-rig")  # warm: kernels loaded from the cache
    t0 = time.perf_counter()
    suggest.suggest("paper-heave", "paper-rig")
    total_s = time.perf_counter() - t0

    fixed = tuner.fixed
    t0 = time.perf_counter()
    search(lambda x: evaluate("cooperative", gains_of(fixed, x), scenario="paper-heave").cost,
           SearchSettings(tuple(fixed), budget=128, popsize=8))
    study_s = time.perf_counter() - t0
    print(f"shipped tuner: forward pass {forward_ms:.3f} ms; suggest (features, forward "
          f"pass, 2 simulations of paper-heave) {total_s:.2f} s; a 128-rollout CMA-ES "
          f"search on the same case {study_s:.1f} s: {study_s / total_s:.0f}x the suggest "
          "call")
    proc = max(episodes_per_s("train-proc-v0") for _ in range(2))
    fixed_suite = max(episodes_per_s("train-v0") for _ in range(2))
    print(f"PPO on GainTuning-v0, 16 native envs: {proc:.0f} episodes/s over fresh "
          f"train-proc-v0 draws, {fixed_suite:.0f} episodes/s over train-v0's 8 cases: "
          f"procedural/fixed = {proc / fixed_suite:.2f}x")
    print(f"suggest_ms={forward_ms:.3f}")
    print(f"suggest_total_s={total_s:.2f}")
    print(f"contextual_episodes_per_s={proc:.0f}")


if __name__ == "__main__":
    main()
