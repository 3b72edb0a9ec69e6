"""What was tried to make gain scheduling learnable: the experiments of ``docs/agents.md``.

    python -m agents.experiments --out runs/agent-experiments --results results

Each experiment is one training (seed 0) of ``python -m agents.train`` on ``train-v0``
with a validation evaluation on every case of ``val-v0`` at ten evenly spaced points;
the figure divides each evaluation's J, case by case, by the J of the CMA-ES fixed gains
that ``python -m agents.benchmark`` selected (``results/agents/fixed_gains.json``), and
the table gives the first, best and last points. A finished experiment is read back, so
a rerun only draws. One seed per experiment: this screens settings, the benchmark gives
the seeds and intervals (SAC and TD3 are screened there, and learning from scratch by
``benchmarks/bench_agents.py``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.benchmark import read_curve

ENV = "PneumaGym/GainScheduling-v0"
FIXED = Path("results/agents/fixed_gains.json")

#: the program name of the command line (in its usage and its error lines)
PROG = "python -m agents.experiments"


@dataclass(frozen=True)
class Experiment:
    """One training: a name, what it tests, and its env and hyperparameter overrides."""

    name: str
    question: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    algo: str = "ppo"
    timesteps: int = 300_000
    tuned_base: bool = True


_PK = "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init={})"
EXPERIMENTS = (
    Experiment("ppo-tuned", "the packaged PPO entry around the tuned gains (preview 4)"),
    Experiment("ppo-tuned-no-preview", "is the demand preview worth anything?",
               {"preview_intervals": 0}),
    Experiment("ppo-tuned-quiet", "less exploration noise and smaller steps (std 0.05, "
               "lr 5e-5, clip 0.1, target KL 0.02)", {},
               {"learning_rate": 5e-5, "clip_range": 0.1, "n_epochs": 5, "target_kl": 0.02,
                "policy_kwargs": _PK.format(-3.0)}),
    Experiment("ppo-tuned-sde-250ms", "decisions every 250 ms with state-dependent "
               "exploration held over the rollout (gSDE)", {"decision_interval_s": 0.25},
               {"use_sde": True, "sde_sample_freq": -1, "n_steps": 64, "batch_size": 256,
                "policy_kwargs": _PK.format(-2.0)}),
    Experiment("ppo-tuned-action-rate", "an action-rate penalty against gain chatter",
               {"action_rate_penalty": 0.5}),
    Experiment("ppo-hand", "around the hand-tuned gains (scale 4): is there a learning "
               "signal at all?", tuned_base=False),
)


def run_experiment(exp: Experiment, out: Path, base_gains: Path) -> np.ndarray:
    """Train (or read back) one experiment; return its curve (points, 1 + val cases)."""
    from agents.train import RESULT, TrainSpec, train

    run_dir = out / exp.name
    if not (run_dir / RESULT).is_file():
        if run_dir.exists():
            import shutil

            shutil.rmtree(run_dir)  # an interrupted screen run: start again
        kw = dict(exp.env_kwargs)
        if exp.tuned_base:
            kw["base_gains"] = str(base_gains)
        spec = TrainSpec(env_id=ENV, algo=exp.algo, seed=0, timesteps=exp.timesteps,
                         env_kwargs=kw, hyperparams=exp.hyperparams, eval_suite="val-v0",
                         eval_freq=exp.timesteps // 10, checkpoint_freq=exp.timesteps,
                         out=run_dir, progress=False)
        train(spec)
    return read_curve(run_dir)


def write_results(curves: dict[str, np.ndarray], fixed_val: np.ndarray, results: Path,
                  command: str) -> Path:
    """``agent_experiments.md`` and ``agents/experiments.png`` into ``results``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (results / "agents").mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    lines = ["# Gain-scheduling experiments (one seed each)", "",
             f"Made by `{command}`; see docs/agents.md for the reading. Validation J "
             "(`val-v0`, 14 cases) divided case by case by the J of the CMA-ES fixed gains, "
             "averaged over the cases (below 1: better than the fixed gains).", "",
             "| experiment | what it tests | env steps | first | best | last |",
             "|---|---|---|---|---|---|"]
    for exp in EXPERIMENTS:
        c = curves[exp.name]
        ratio = (c[:, 1:] / fixed_val).mean(axis=1)
        ax.plot(c[:, 0], ratio, marker="o", ms=3, label=exp.name,
                ls="--" if not exp.tuned_base else "-")
        lines.append(f"| {exp.name} | {exp.question} | {int(c[-1, 0])} | {ratio[0]:.3f} | "
                     f"{ratio.min():.3f} | {ratio[-1]:.3f} |")
    ax.axhline(1.0, color="k", lw=1)
    ax.axhline(0.9, color="k", lw=1, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("val-v0 J / fixed gains (mean over cases)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(results / "agents" / "experiments.png", dpi=120)
    plt.close(fig)
    lines += ["", "![experiments](agents/experiments.png)", ""]
    path = results / "agent_experiments.md"
    path.write_text("\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit status (2 without the fixed gains' file)."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/agent-experiments"))
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--fixed", type=Path, default=FIXED,
                   help="the fixed gains of the agent benchmark (default "
                        "results/agents/fixed_gains.json)")
    args = p.parse_args(argv)
    if "\x00" not in str(args.fixed) and not args.fixed.exists():
        print(f"{PROG}: error: {args.fixed} does not exist: run python -m agents.benchmark first",
              file=sys.stderr)
        return 2
    from pneuma_gym import protocol
    from pneuma_gym.controllers.gains import GainSet
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.toml_files import check_output_dir

    try:
        gains = GainSet.load(args.fixed)
        if (gains.controller, gains.layout) != ("cooperative", "shared"):
            raise ParameterError(f"{args.fixed} holds {gains.controller}/{gains.layout} "
                                 "gains; the experiments work around cooperative/shared")
        check_output_dir(args.out, "--out", ParameterError)
        check_output_dir(args.results, "--results", ParameterError)
    except ParameterError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    base = args.out / "fixed_gains.json"
    args.out.mkdir(parents=True, exist_ok=True)
    gains.save(base)
    fixed_val = protocol.evaluate_suite(gains.controller, np.array(gains.values)[None],
                                        "val-v0").per_case[0]
    curves = {}
    for exp in EXPERIMENTS:
        curves[exp.name] = run_experiment(exp, args.out, base)
        print(f"{exp.name}: best val J / fixed "
              f"{(curves[exp.name][:, 1:] / fixed_val).mean(axis=1).min():.3f}", flush=True)
    command = "python -m agents.experiments " + " ".join(
        sys.argv[1:] if argv is None else argv)
    print(f"wrote {write_results(curves, fixed_val, args.results, command)}")
    print(json.dumps({"fixed_val_j": float(fixed_val.mean())}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
