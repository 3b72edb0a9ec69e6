"""Evaluate a trained agent against the hand-tuned baseline on held-out episodes.

    python -m agents.evaluate runs/agents/GainScheduling-v0-ppo-0 --episodes 5

Reads ``config.json`` and ``model.zip`` from the run folder, runs ``--episodes`` episodes
(reset seeds from ``--seed``, default 1000: held out from training seeds) with the
deterministic policy and with the baseline action (zeros: the base gains for
GainScheduling in scale mode, no residual for ValveControl residual; the hand-tuned gains
for GainTuning), and prints mean return and cost parts of both.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def baseline_action(env) -> np.ndarray:
    """The action that reproduces the hand-tuned baseline in ``env``.

    Parameters
    ----------
    env : gymnasium.Env
        A PneumaGym environment (wrappers allowed).

    Returns
    -------
    numpy.ndarray
        float32 action: the normalised hand-tuned gains for GainTuning, zeros otherwise
        (the base gains in scale mode, no residual for ValveControl residual).
    """
    from pneuma_gym.controllers.defaults import hand_tuned
    from pneuma_gym.envs.gain_tuning import GainTuningEnv

    u = env.unwrapped
    if isinstance(u, GainTuningEnv):
        gs = hand_tuned(u.layout.controller).with_layout(u.layout.layout)
        return u.layout.to_normalized(gs.values).astype(np.float32)
    return np.zeros(env.action_space.shape, dtype=np.float32)


def run(env, policy, episodes: int, seed: int) -> dict[str, float]:
    """Run episodes with a policy and average what they scored.

    Parameters
    ----------
    env : gymnasium.Env
        A PneumaGym environment.
    policy : callable
        ``policy(obs) -> action``.
    episodes : int
        Number of episodes; episode e is reset with seed ``seed + e``.
    seed : int
        First reset seed.

    Returns
    -------
    dict[str, float]
        Mean episode ``return`` and the per-step means of ``tracking_mm`` and ``sync_mm``
        over the episodes.
    """
    returns, track, sync = [], [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        done, ret, tr, sy, n = False, 0.0, 0.0, 0.0, 0
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs))
            ret += r
            tr += info["tracking_mm"]
            sy += info["sync_mm"]
            n += 1
            done = term or trunc
        returns.append(ret)
        track.append(tr / n)
        sync.append(sy / n)
    return {"return": float(np.mean(returns)), "tracking_mm": float(np.mean(track)),
            "sync_mm": float(np.mean(sync))}


def main(argv: list[str] | None = None) -> int:
    """Evaluate a trained agent against the hand-tuned baseline; print both.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        Exit status: 0, or 2 when the run folder lacks ``config.json`` or ``model.zip``.
    """
    p = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="run folder written by agents.train")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=1000)
    args = p.parse_args(argv)
    cfg_path, model_path = args.run / "config.json", args.run / "model.zip"
    if not cfg_path.is_file() or not model_path.is_file():
        print(f"error: {args.run} has no config.json and model.zip (run agents.train first)",
              file=sys.stderr)
        return 2
    import gymnasium as gym
    import stable_baselines3 as sb3

    from agents.train import env_kwargs

    cfg = argparse.Namespace(**json.loads(cfg_path.read_text()))
    env = gym.make(cfg.env, **env_kwargs(cfg))
    model = getattr(sb3, cfg.algo.upper()).load(model_path, device="cpu")
    agent = run(env, lambda o: model.predict(o, deterministic=True)[0], args.episodes,
                args.seed)
    base_a = baseline_action(env)
    base = run(env, lambda o: base_a, args.episodes, args.seed)
    print(f"{'':12} {'return':>10} {'tracking_mm':>12} {'sync_mm':>9}")
    for name, m in (("agent", agent), ("baseline", base)):
        print(f"{name:12} {m['return']:10.3f} {m['tracking_mm']:12.3f} {m['sync_mm']:9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
