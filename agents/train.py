"""Train a stable-baselines3 agent on a PneumaGym environment.

    python -m agents.train --env PneumaGym/GainScheduling-v0 --algo ppo --timesteps 20000

Writes to ``--out`` (default ``runs/agents/<env>-<algo>-<seed>``): ``model.zip``,
``config.json`` (the resolved arguments) and ``progress.csv`` (episode rewards as they
come). User errors exit with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

ALGOS = ("ppo", "sac", "td3", "a2c")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse the command line of ``python -m agents.train``.

    Parameters
    ----------
    argv : list of str or None
        Arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    argparse.Namespace
        env, algo, timesteps, n_envs, seed, scenario, plant, controller, mode, fast_solver,
        out.
    """
    import pneuma_gym.envs

    p = argparse.ArgumentParser(prog="python -m agents.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="PneumaGym/GainScheduling-v0",
                   choices=pneuma_gym.envs.ENV_IDS)
    p.add_argument("--algo", default="ppo", choices=ALGOS)
    p.add_argument("--timesteps", type=int, default=20_000)
    p.add_argument("--n-envs", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="paper-heave")
    p.add_argument("--plant", default="paper-rig")
    p.add_argument("--controller", default=None,
                   help="pid | cooperative (GainTuning/GainScheduling) or the base "
                        "controller (ValveControl residual)")
    p.add_argument("--mode", default=None, help="ValveControl: direct | residual")
    p.add_argument("--fast-solver", action="store_true",
                   help="1 ms physics step (about twice as fast, ~1 um less accurate)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if args.timesteps < 1 or args.n_envs < 1:
        p.error("--timesteps and --n-envs must be >= 1")
    return args


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of the environment from the command line.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by :func:`parse_args`.

    Returns
    -------
    dict[str, Any]
        ``scenario``, ``plant`` and, where given, ``controller`` (``base_controller`` for
        ValveControl), ``mode`` and ``solver``.
    """
    from pneuma_gym.plant import Solver

    kw: dict[str, Any] = {"scenario": args.scenario, "plant": args.plant}
    if args.controller:
        key = "base_controller" if args.env.endswith("ValveControl-v0") else "controller"
        kw[key] = args.controller
    if args.mode:
        kw["mode"] = args.mode
    if args.fast_solver:
        kw["solver"] = Solver(physics_dt=1e-3)
    return kw


def make_model(algo: str, venv: Any, seed: int, n_steps: int | None = None) -> Any:
    """A stable-baselines3 model with an MLP policy on the CPU.

    Parameters
    ----------
    algo : str
        One of :data:`ALGOS`: ``ppo``, ``sac``, ``td3``, ``a2c``.
    venv : stable_baselines3.common.vec_env.VecEnv
        The training environments.
    seed : int
        Seed of the model.
    n_steps : int, optional
        PPO rollout length per environment (default 256).

    Returns
    -------
    stable_baselines3.common.base_class.BaseAlgorithm
        The untrained model.
    """
    import stable_baselines3 as sb3

    if algo == "ppo":
        return sb3.PPO("MlpPolicy", venv, seed=seed, n_steps=n_steps or 256, batch_size=64,
                       verbose=0, device="cpu")
    if algo == "a2c":
        return sb3.A2C("MlpPolicy", venv, seed=seed, verbose=0, device="cpu")
    cls = sb3.SAC if algo == "sac" else sb3.TD3
    return cls("MlpPolicy", venv, seed=seed, learning_starts=100, verbose=0, device="cpu")


def main(argv: list[str] | None = None) -> int:
    """Train an agent and save ``config.json``, ``model.zip`` and ``progress.csv``.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        Exit status: 0, or 2 for an invalid environment argument (message on stderr).
    """
    args = parse_args(argv)
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.sb3_vec import make_sb3_vec_env
    from pneuma_gym.errors import ParameterError, ScenarioError

    try:
        venv = make_sb3_vec_env(args.env, n_envs=args.n_envs, seed=args.seed,
                                **env_kwargs(args))
    except (ParameterError, ScenarioError, ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs/agents") / (
        f"{args.env.split('/')[-1]}-{args.algo}-{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    (out / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    rows: list[tuple[int, float]] = []

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.returns = [0.0] * args.n_envs

        def _on_step(self) -> bool:
            for i, (r, d) in enumerate(zip(self.locals["rewards"], self.locals["dones"],
                                           strict=True)):
                self.returns[i] += float(r)
                if d:
                    rows.append((self.num_timesteps, self.returns[i]))
                    self.returns[i] = 0.0
            return True

    model = make_model(args.algo, venv, args.seed)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=Progress(), progress_bar=False)
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    with (out / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "episode_return"])
        w.writerows(rows)
    last = [r for _, r in rows[-10:]]
    print(f"trained {args.algo} on {args.env} for {args.timesteps} steps in {wall:.1f} s; "
          f"{len(rows)} episodes; mean return of the last {len(last)}: "
          f"{(sum(last) / len(last)) if last else float('nan'):.3f}")
    print(f"saved {out / 'model.zip'}")
    venv.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
