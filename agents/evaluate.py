"""Evaluate a trained agent on a benchmark suite, beside the fixed controller it works on.

    python -m agents.evaluate runs/agents/GainScheduling-v0-ppo-0
    python -m agents.evaluate runs/agents/GainScheduling-v0-ppo-0 --suite test-v0-quick \\
        --which final

Plays every case of ``--suite`` (default ``test-v0``) once, in the order of
:func:`pneuma_gym.protocol.get_suite`, with the deterministic policy of the run's best
(default) or final model, observations normalised with the statistics saved beside it,
and the env arguments of the training (the suite replacing its ``suite``). The J of a
case is minus its episode return over the env's ``reward_scale``. The baseline is the
fixed controller the env works around (:mod:`agents.baseline`): the env's base gains
(``base_gains``, default hand-tuned) for GainScheduling and GainTuning, the base
controller without residual for ValveControl ``residual``, and the base controller itself
for ValveControl ``direct`` -- not zero valve commands; the table names its gains. Prints
both per case, their interquartile means (:func:`pneuma_gym.stats.iqm`) and the agent's
change against the baseline.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agents.baseline import Policy, baseline_j, baseline_name, play_suite, relative_change
from agents.train import TrainError, TrainSpec, load_config

PROG = "python -m agents.evaluate"
WHICH = ("best", "final")
#: model and statistics file of each choice of ``which``
MODEL_FILES = {"best": ("best_model.zip", "best_vecnormalize.pkl"),
          "final": ("model.zip", "vecnormalize.pkl")}


def load_model(run_dir: str | Path, which: str = "best") -> tuple[dict[str, Any], Any, Any]:
    """A run's config, SB3 model and VecNormalize statistics (None without them).

    Parameters
    ----------
    run_dir : str or Path
        A run folder of :mod:`agents.train`.
    which : {"best", "final"}
        ``best_model.zip`` (lowest validation J) or ``model.zip``, each with the
        VecNormalize statistics saved beside it (``training`` switched off: used without
        updating them).

    Returns
    -------
    config : dict
        The run's ``config.json``.
    model : BaseAlgorithm
        The PPO, SAC or TD3 model, on the CPU.
    stats : VecNormalize or None
        Its statistics (without an env), or None if the run saved none.

    Raises
    ------
    TrainError
        Not a run folder, an unknown ``which``, a missing or unloadable model or
        statistics file.
    """
    import stable_baselines3 as sb3

    if which not in WHICH:
        raise TrainError(f"which must be one of {', '.join(WHICH)}, got {which!r}")
    run = Path(run_dir)
    config = load_config(run)
    model_file, stats_file = (run / f for f in MODEL_FILES[which])
    if not model_file.is_file():
        hint = " (trained without evaluations? try --which final)" if which == "best" else ""
        raise TrainError(f"{run} has no {model_file.name}{hint}")
    algo = TrainSpec.from_json(config["spec"]).algo
    try:
        model = getattr(sb3, algo.upper()).load(str(model_file), device="cpu")
    except Exception as exc:  # a truncated or foreign zip: zipfile's, torch's, pickle's
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrainError(f"{model_file} cannot be loaded: {type(exc).__name__}: "
                         f"{first}") from None
    if not stats_file.is_file():
        return config, model, None
    import pickle

    try:
        with stats_file.open("rb") as f:
            # what VecNormalize.load does before set_venv; only normalize_obs is used
            stats = pickle.load(f)
    except Exception as exc:  # a truncated or foreign pickle
        raise TrainError(f"{stats_file} cannot be loaded: {type(exc).__name__}") from None
    stats.training = False
    return config, model, stats


def load_agent(run_dir: str | Path, which: str = "best") -> tuple[dict[str, Any], Policy]:
    """A run's config and its deterministic policy on raw observations.

    Parameters
    ----------
    run_dir : str or Path
        A run folder of :mod:`agents.train`.
    which : {"best", "final"}
        As :func:`load_model`.

    Returns
    -------
    config : dict
        The run's ``config.json``.
    policy : callable
        Raw observations (n, O) -> actions (n, A): ``model.predict`` of the observations
        normalised with the statistics, ``deterministic=True``.

    Raises
    ------
    TrainError
        See :func:`load_model`.
    """
    config, model, stats = load_model(run_dir, which)
    if stats is None:
        return config, lambda obs: model.predict(obs, deterministic=True)[0]
    return config, lambda obs: model.predict(stats.normalize_obs(obs), deterministic=True)[0]


def evaluate_run(run_dir: str | Path, suite: str = "test-v0",
                 which: str = "best") -> np.ndarray:
    """J per case of a trained agent on every case of a suite.

    Parameters
    ----------
    run_dir : str or Path
        A run folder of :mod:`agents.train`.
    suite : str
        A registered suite (default ``test-v0``).
    which : {"best", "final"}

    Returns
    -------
    numpy.ndarray
        (n_cases,) J per case, in the order of ``get_suite(suite).cases``.

    Raises
    ------
    TrainError
        See :func:`load_agent`.
    """
    config, policy = load_agent(run_dir, which)
    spec = config["spec"]
    return play_suite(spec["env_id"], config["hyperparams"]["env_kwargs"], suite, policy)


def main(argv: list[str] | None = None) -> int:
    """Print a trained agent's J beside the baseline's on every case of a suite.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        0, or 2 for a user error (one line on stderr).
    """
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.protocol import get_suite
    from pneuma_gym.stats import iqm

    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="run folder written by agents.train")
    p.add_argument("--suite", default="test-v0", help="benchmark suite (default test-v0)")
    p.add_argument("--which", choices=WHICH, default="best",
                   help="best (lowest validation J, default) or final model")
    args = p.parse_args(argv)
    try:
        case_ids = get_suite(args.suite).case_ids
        config = load_config(args.run)
        TrainSpec.from_json(config["spec"])  # an env id and algorithm it knows
        if not isinstance(config["hyperparams"].get("env_kwargs", {}), dict):
            raise TrainError(f"{args.run}: env_kwargs of its config.json is not a mapping")
        agent = evaluate_run(args.run, args.suite, args.which)
    except (TrainError, ParameterError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    spec = config["spec"]
    env_kwargs = config["hyperparams"]["env_kwargs"]
    base = baseline_j(spec["env_id"], env_kwargs, args.suite)
    width = max(len(c) for c in (*case_ids, "IQM"))
    print(f"{spec['algo']} on {spec['env_id']} ({args.which} model of {args.run}), "
          f"suite {args.suite}: J per case (lower is better)")
    print(f"baseline: {baseline_name(spec['env_id'], env_kwargs)}; change: agent against "
          "baseline")
    print(f"{'case':{width}}  {'agent':>10}  {'baseline':>10}  {'change':>8}")
    for case, a, b in zip(case_ids, agent, base, strict=True):
        print(f"{case:{width}}  {a:10.4f}  {b:10.4f}  {relative_change(a, b):>8}")
    a, b = iqm(agent), iqm(base)
    print(f"{'IQM':{width}}  {a:10.4f}  {b:10.4f}  {relative_change(a, b):>8}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
