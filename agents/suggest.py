"""Gains for a scenario and a plant in one forward pass of a trained tuner.

    python -m agents.suggest --scenario paper-heave --plant paper-rig
    python -m agents.suggest --scenario my_run.csv --plant runs/fit/fitted_plant.toml \\
        --out suggested_gains.json

The tuner sees what a GainTuning-v0 agent sees, the plant's features (relative to the
``paper-rig`` preset the tuners were trained around) and the scenario's (its RMS pose
demands, largest leg demand, mean leg speed and duration), and answers a correction
``fixed * 4 ** a`` of its fixed gains for the cooperative controller (shared layout). The
command prints the suggested gains with their units, then the J of the suggested gains and
of the tuner's fixed gains on that scenario and plant (one simulation each, the
sensor-noise seed ``--seed``), and with ``--out`` writes the gains as a
``best_gains.json`` that ``pneuma-tune show``, ``base_gains=`` and ``simulate(gains=...)``
read.

The default tuner is the supervised one shipped in the package
(``agents/models/gain_tuner.json``, made by ``python -m agents.amortized --suite full
... --ship agents/models/gain_tuner.json``; docs/agents.md). ``--agent RUN_DIR`` takes a
GainTuning-v0 run of ``python -m agents.train`` (scale mode, cooperative, shared; its best
checkpoint) or another tuner file. A feature outside the range the tuner was trained on is
named: there the suggestion extrapolates. User errors exit with status 2 and one line.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PROG = "python -m agents.suggest"
#: the tuner shipped with the package
DEFAULT_MODEL = Path(__file__).parent / "models" / "gain_tuner.json"
#: the plant the tuners' plant features are relative to
REFERENCE_PLANT = "paper-rig"
CONTROLLER, LAYOUT = "cooperative", "shared"


class SuggestError(ValueError):
    """A bad input of ``python -m agents.suggest`` (one line for the user)."""


@dataclass(frozen=True)
class Tuner:
    """A loaded tuner: its fixed gains (4,), ``suggest(obs (20,)) -> gains (4,)``, a label,
    and the features it would extrapolate on."""

    label: str
    fixed: np.ndarray
    suggest: Callable[[np.ndarray], np.ndarray]
    outside: Callable[[np.ndarray], list[str]]


def observation(scenario: str, plant: str) -> tuple[np.ndarray, float]:
    """The GainTuning-v0 observation (20,) of ``scenario`` on ``plant``, and the
    scenario's duration (s).

    Raises
    ------
    SuggestError
        An unknown or invalid scenario or plant (the library's message).
    """
    from pneuma_gym.envs.features import plant_features, scenario_features
    from pneuma_gym.params import preset
    from pneuma_gym.run_inputs import prepare_run

    try:
        run = prepare_run(plant, scenario)
    except (ValueError, OSError) as exc:
        raise SuggestError(str(exc)) from None
    obs = np.concatenate([
        plant_features(run.params, preset(REFERENCE_PLANT)),
        scenario_features(run.demand.legs, run.demand.pose, run.solver.control_period),
    ]).astype(np.float32)
    return obs, run.demand.duration_s


def _tuner_file(path: Path) -> Tuner:
    from agents.gain_tuner import GainTuner, outside_training

    try:
        t = GainTuner.load(path)
    except ValueError as exc:
        raise SuggestError(str(exc)) from None
    return Tuner(f"supervised tuner {path}", t.fixed, lambda o: t.gains(o),
                 lambda o: outside_training(t, o))


def _agent_run(run_dir: Path) -> Tuner:
    from agents.evaluate import load_agent
    from agents.train import load_config
    from pneuma_gym.controllers.gains import layout_for
    from pneuma_gym.envs.controller_configs import resolve_base_gains

    try:
        config = load_config(run_dir)
    except (ValueError, OSError) as exc:
        raise SuggestError(str(exc)) from None
    spec = config.get("spec", config)
    env_id = spec.get("env_id", "")
    kw = spec.get("env_kwargs", {})
    if (env_id != "PneumaGym/GainTuning-v0" or kw.get("action_mode") != "scale"
            or kw.get("controller", CONTROLLER) != CONTROLLER
            or kw.get("gain_layout", LAYOUT) != LAYOUT):
        mode = f" ({kw['action_mode']} mode)" if kw.get("action_mode") else ""
        raise SuggestError(f"--agent {run_dir} is a run of {env_id or 'an unknown env'}"
                           f"{mode}; a tuner is a GainTuning-v0 run in scale mode of the "
                           "cooperative controller, shared layout")
    layout = layout_for(CONTROLLER, LAYOUT)
    fixed = np.asarray(resolve_base_gains(kw.get("base_gains"), layout), dtype=float)
    scale = float(kw.get("max_scale", 4.0))
    try:
        _, policy = load_agent(run_dir)
    except (ValueError, OSError) as exc:
        raise SuggestError(str(exc)) from None

    def suggest(obs: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(policy(obs[None].astype(np.float32)))[0], -1.0, 1.0)
        return np.clip(fixed * scale ** a, layout.lower, layout.upper)
    return Tuner(f"RL tuner {run_dir}", fixed, suggest, lambda o: [])


def load_tuner(agent: Path | None) -> Tuner:
    """The shipped tuner, a tuner file, or an RL run folder.

    Raises
    ------
    SuggestError
        A missing default model (naming the command that makes it), a path that is
        neither a tuner file nor a GainTuning-v0 run folder.
    """
    if agent is None:
        if not DEFAULT_MODEL.is_file():
            raise SuggestError(f"no shipped tuner at {DEFAULT_MODEL}: make it with "
                               "python -m agents.amortized --suite full --ship "
                               f"{DEFAULT_MODEL}, or pass --agent")
        return _tuner_file(DEFAULT_MODEL)
    if agent.is_file():
        return _tuner_file(agent)
    if agent.is_dir():
        return _agent_run(agent)
    raise SuggestError(f"--agent {agent}: no such file or run folder")


def suggest(scenario: str, plant: str, agent: Path | None = None, seed: int = 0
            ) -> dict[str, object]:
    """Suggest gains and score them.

    Returns
    -------
    dict
        ``gains`` (GainSet), ``fixed`` (GainSet), ``j`` and ``j_fixed`` (J of both on
        the scenario and plant, sensor seed ``seed``), ``tuner`` (label), ``outside``
        (features the tuner extrapolates on), ``suggest_ms`` (the forward pass),
        ``duration_s``.
    """
    from pneuma_gym.controllers.gains import GainSet
    from pneuma_gym.evaluation import evaluate

    obs, duration = observation(scenario, plant)
    tuner = load_tuner(agent)
    t0 = time.perf_counter()
    gains = tuner.suggest(obs)
    ms = 1e3 * (time.perf_counter() - t0)
    ev = evaluate(CONTROLLER, np.array([gains, tuner.fixed]), scenario=scenario, plant=plant,
                  seed=seed)
    j = np.asarray(ev.cost, dtype=float)
    return {"gains": GainSet(CONTROLLER, LAYOUT, tuple(gains)),
            "fixed": GainSet(CONTROLLER, LAYOUT, tuple(tuner.fixed)),
            "j": float(j[0]), "j_fixed": float(j[1]), "tuner": tuner.label,
            "outside": tuner.outside(obs), "suggest_ms": ms, "duration_s": duration}


def main(argv: list[str] | None = None) -> int:
    """The command line of ``python -m agents.suggest``; returns the exit status."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", required=True,
                   help="scenario name (pneuma-tune list scenarios) or .csv/.toml file")
    p.add_argument("--plant", default="paper-rig",
                   help="plant preset or TOML file, e.g. a fitted_plant.toml of pneuma-tune "
                        "fit (default paper-rig)")
    p.add_argument("--agent", type=Path, default=None,
                   help="a tuner file, or a GainTuning-v0 run folder of agents.train "
                        "(default: the shipped tuner)")
    p.add_argument("--out", type=Path, default=None,
                   help="write the suggested gains there (best_gains.json format)")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed of the two "
                                                        "simulations (default 0)")
    args = p.parse_args(argv)
    try:
        if args.out is not None and args.out.is_dir():
            raise SuggestError(f"--out {args.out} is a folder; give a file path, e.g. "
                               f"{args.out / 'suggested_gains.json'}")
        res = suggest(args.scenario, args.plant, args.agent, args.seed)
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            res["gains"].save(args.out)
    except (SuggestError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    units = [g.unit for g in res["gains"].gain_layout.specs]
    print(f"{args.scenario} on {args.plant} ({res['duration_s']:g} s), {res['tuner']}:")
    print(f"  suggested gains (forward pass {res['suggest_ms']:.2f} ms):")
    for k, (name, v) in enumerate(res["gains"].as_dict().items()):
        f = res["fixed"].values[k]
        print(f"    {name:5s} = {v:10.4g} {units[k]:9s} ({v / f:.2f} x the tuner's fixed "
              f"gains' {f:.4g})")
    change = (res["j"] - res["j_fixed"]) / res["j_fixed"]
    print(f"  J of the suggested gains: {res['j']:.4f}, of the tuner's fixed gains "
          f"{res['j_fixed']:.4f} ({100 * change:+.1f} %), one simulation each, sensor seed "
          f"{args.seed}")
    for line in res["outside"]:
        print(f"  note: {line}: outside the tuner's training contexts, it extrapolates")
    if args.out is not None:
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
