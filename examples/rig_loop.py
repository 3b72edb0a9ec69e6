"""A rig's control loop in Python: the base controller with tuned gains plus an exported
residual policy (a ValveControl-v0 agent in residual mode), tick by tick.

    python -m agents.train --env PneumaGym/ValveControl-v0 --out runs/vc
    python -m agents.export runs/vc --format onnx --out runs/vc/policy.onnx
    python examples/rig_loop.py runs/vc/policy.json --suite val-v0-quick --case 0

The loop talks to the platform through :class:`RigIO` alone: ``read_positions()`` (the
position sensors, every control tick), ``read_signals()`` (the state the policy observes,
at every decision) and ``write_valves(u)`` (the three valve commands, held for one control
tick). :class:`SimulatedRig` implements it on the simulator
(:class:`pneuma_gym.stepping.PlantStepper`); a rig replaces it with its I/O and its
clock. Run as a script, the loop plays a suite case on the simulator and prints its J
beside the env's rollout of the same policy on the same case (they agree to rounding).

What runs where: the loop below (when to read, decide, command; the observation of
:func:`pneuma_gym.envs.features.interval_observation`; the error integrals) is Python;
the base controller's update is the compiled controller of the envs
(:class:`pneuma_gym.stepping.BaseController`); the policy is onnxruntime or the numpy
forward pass (:mod:`agents.deploy`); on the simulator, the sensors, plant and cost are the
compiled kernels of the envs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pneuma_gym.envs.features import interval_observation
from pneuma_gym.stepping import BaseController, PlantStepper

Policy = Callable[[np.ndarray], np.ndarray]
#: env arguments a suite case replaces, and the action-rate penalty (training only)
_NOT_FOR_EVALUATION = ("suite", "scenario", "plant", "randomization", "action_rate_penalty")


@dataclass(frozen=True)
class RigSignals:
    """What the policy observes of the platform, at a decision.

    Attributes
    ----------
    x, v : ndarray, shape (3,)
        Piston positions, m, and velocities, m/s, legs 1-3.
    p_cap, p_rod : ndarray, shape (3,)
        Absolute chamber pressures, Pa.
    p_atm, p_supply : float
        Atmospheric and supply pressure, Pa (absolute).
    """

    x: np.ndarray
    v: np.ndarray
    p_cap: np.ndarray
    p_rod: np.ndarray
    p_atm: float
    p_supply: float


class RigIO(Protocol):
    """The platform as the loop sees it (one control tick per :meth:`write_valves`)."""

    def read_positions(self) -> np.ndarray:
        """(3,) position-sensor readings at the current tick, m."""
        ...

    def read_signals(self) -> RigSignals:
        """The observed state now (see the policy sheet's ``state_source``)."""
        ...

    def write_valves(self, u: np.ndarray) -> None:
        """Hold commands ``u`` (3,) in [-1, 1] for one control tick (a rig returns at the
        tick's end)."""
        ...


class SimulatedRig:
    """:class:`RigIO` on the simulator: one env episode's plant, sensors and demand (the
    demand only scores the ticks; the loop has its own copy).

    Parameters
    ----------
    episode : pneuma_gym.envs.episodes.Episode
        ``env.unwrapped.episode`` after a reset.
    solver : Solver
        The env's solver.
    """

    def __init__(self, episode: Any, solver: Any) -> None:
        self.plant = PlantStepper(episode.packed, episode.noise_seed, solver)
        self.demand = episode.demand

    def read_positions(self) -> np.ndarray:
        return self.plant.read_positions()

    def read_signals(self) -> RigSignals:
        p = self.plant
        return RigSignals(p.positions, p.velocities, p.cap_pressures, p.rod_pressures,
                          p.atmospheric_pressure, p.supply_pressure)

    def write_valves(self, u: np.ndarray) -> None:
        self.plant.advance(u, self.demand[self.plant.tick])

    @property
    def failed(self) -> bool:
        """The simulated state left its bounds."""
        return self.plant.failed


@dataclass
class LoopLog:
    """What a run of :func:`run_rig_loop` did: the observation (O,) and action (3,) of
    every decision, and the control ticks run."""

    observations: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    ticks: int = 0


def run_rig_loop(io: RigIO, demand: np.ndarray, policy: Policy, controller: BaseController,
                 residual_scale: float, ticks: int, preview: int, control_period: float,
                 stop: Callable[[], bool] = lambda: False) -> LoopLog:
    """Run a trajectory: every ``ticks`` control ticks the policy chooses residuals from
    the observation, and every tick the base controller's command plus ``residual_scale``
    times the residual goes to the valves -- ValveControl-v0's residual mode, step for
    step.

    Parameters
    ----------
    io : RigIO
    demand : ndarray, shape (N, 3)
        The planned leg demands, m, one row per control tick.
    policy : callable
        Raw observations (1, O) float32 -> actions (1, 3) (an exported policy).
    controller : BaseController
        The base controller (fresh: its memory is zero).
    residual_scale : float
    ticks : int
        Control ticks per decision.
    preview : int
        Preview intervals of the observation.
    control_period : float
        s.
    stop : callable
        Checked after every tick; True ends the run (e.g. the rig failed).

    Returns
    -------
    LoopLog
    """
    n = demand.shape[0]
    log = LoopLog()
    err_integral = np.zeros(3)
    last_action = np.zeros(3)
    tick, t = 0, 0.0  # t sums the control periods, as the envs' clock does
    while tick < n:
        s = io.read_signals()
        obs = interval_observation(s.x, s.v, s.p_cap, s.p_rod, s.p_atm, s.p_supply, demand,
                                   tick, err_integral, last_action, preview, ticks)
        action = np.clip(np.asarray(policy(obs[None]), dtype=float).reshape(3), -1.0, 1.0)
        log.observations.append(obs)
        log.actions.append(action)
        last_action = action
        residual = action * residual_scale
        end, t_start = min(tick + ticks, n), t
        for k in range(tick, end):
            u = controller.step(demand[k], io.read_positions())
            io.write_valves(np.minimum(1.0, np.maximum(-1.0, u + residual)))
            t += control_period
            log.ticks += 1
            if stop():
                return log
        # the error integral at the decision: demand of the interval's last tick minus
        # the position at its end, times the interval's duration
        err_integral = err_integral + (demand[end - 1] - io.read_signals().x) * (t - t_start)
        tick = end
    return log


# --------------------------------------------------------------------------- the script


def load_sheet(path: str | Path) -> dict[str, Any]:
    """The JSON policy sheet of ``python -m agents.export``."""
    return json.loads(Path(path).read_text())


def controller_from_sheet(sheet: Mapping[str, Any], gains_file: str | Path | None = None,
                          ) -> BaseController:
    """The sheet's base controller with its options; gains from ``gains_file`` (a
    ``best_gains.json`` of ``pneuma-tune``) or, None, the sheet's."""
    from pneuma_gym.controllers.config import CooperativeOptions, PIDOptions
    from pneuma_gym.controllers.gains import GainSet

    base = sheet["base_controller"]
    cls = CooperativeOptions if base["controller"] == "cooperative" else PIDOptions
    if gains_file is None:
        gains = [g["value"] for g in base["gains"]]
    else:
        gains = GainSet.load(gains_file).with_layout("shared").values
    return BaseController(base["controller"], gains, cls(**base["options"]),
                          sheet["timing"]["control_period_s"])


def rig_run(sheet: Mapping[str, Any], policy: Policy, suite: str, case: int,
            gains_file: str | Path | None = None) -> tuple[float, LoopLog]:
    """J of the rig loop on the simulator on case ``case`` of ``suite``, and its log."""
    env = _case_env(sheet, suite, case)
    rig = SimulatedRig(env.episode, env.solver)
    tim = sheet["timing"]
    scale = float(sheet["env"]["kwargs"].get("residual_scale", 0.3))
    log = run_rig_loop(rig, env.episode.demand, policy, controller_from_sheet(sheet, gains_file),
                       scale, tim["ticks_per_decision"], tim["preview_intervals"],
                       tim["control_period_s"], stop=lambda: rig.failed)
    j = rig.plant.cost(env.episode.demand.shape[0], env.weights).total
    return j, log


def env_run(sheet: Mapping[str, Any], policy: Policy, suite: str, case: int
            ) -> tuple[float, list[np.ndarray]]:
    """J of the env's rollout of the policy on the same case, and its observations."""
    env = _case_env(sheet, suite, case)
    obs, _ = env.reset(options={"suite_case": case})
    seen, ret, done = [obs], 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs[None])[0])
        ret += reward
        done = terminated or truncated
        seen.append(obs)
    return -ret / float(sheet["env"]["kwargs"].get("reward_scale", 1.0)), seen[:-1]


def _case_env(sheet: Mapping[str, Any], suite: str, case: int) -> Any:
    import gymnasium as gym

    import pneuma_gym  # noqa: F401  (registers the ids)

    if sheet["env"]["id"] != "PneumaGym/ValveControl-v0" or \
            sheet["env"]["kwargs"].get("mode") != "residual":
        raise ValueError("the rig loop runs a ValveControl-v0 policy in residual mode")
    kw = {k: v for k, v in sheet["env"]["kwargs"].items() if k not in _NOT_FOR_EVALUATION}
    env = gym.make(sheet["env"]["id"], suite=suite, **kw).unwrapped
    env.reset(options={"suite_case": case})
    return env


def main(argv: list[str] | None = None) -> int:
    """Play a suite case with the rig loop on the simulator and with the env."""
    from agents.deploy import PolicyFileError, load_policy
    from pneuma_gym.errors import ParameterError

    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sheet", type=Path, help="policy.json written by agents.export")
    p.add_argument("--gains", type=Path, default=None,
                   help="best_gains.json of the base controller (default: the sheet's)")
    p.add_argument("--suite", default="val-v0-quick", help="suite of the case")
    p.add_argument("--case", type=int, default=0, help="case index in the suite")
    args = p.parse_args(argv)
    try:
        sheet = load_sheet(args.sheet)
        policy = load_policy(args.sheet.parent / sheet["policy"]["file"])
        j_rig, log = rig_run(sheet, policy, args.suite, args.case, args.gains)
        j_env, _ = env_run(sheet, policy, args.suite, args.case)
    except (OSError, KeyError, ValueError, PolicyFileError, ParameterError) as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    print(f"rig loop: J = {j_rig:.9f} ({log.ticks} ticks, {len(log.actions)} decisions)")
    print(f"env:      J = {j_env:.9f} (relative difference {abs(j_rig - j_env) / j_env:.1e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
