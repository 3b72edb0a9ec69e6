"""What the PneumaGym environments share: arguments, plant/scenario draws, observations.

The environments are thin layers over :mod:`pneuma_gym.rollout_kernel`: the controller and
the plant run in the same compiled loop, the environment only decides gains (or valve
commands) between calls.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pneuma_gym import scenarios as S
from pneuma_gym.controllers import kernel as K
from pneuma_gym.controllers.config import Options, check_demand, pack_controller
from pneuma_gym.controllers.gains import GainLayout, GainSet, layout_for
from pneuma_gym.cost import N_ACC
from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.params import PlantParams, resolve
from pneuma_gym.plant import layout as L
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.pack import PackedPlant, pack
from pneuma_gym.plant.state import initial_state
from pneuma_gym.randomization import DomainRandomization

ScenarioLike = str | Path | S.Scenario


def reject_unknown(cls: type, kwargs: dict[str, Any]) -> None:
    """Raise a TypeError naming an unknown argument, a suggestion and the valid ones."""
    if not kwargs:
        return
    valid = [name for name, p in inspect.signature(cls.__init__).parameters.items()
             if name != "self" and p.kind is not inspect.Parameter.VAR_KEYWORD]
    key = next(iter(kwargs))
    raise TypeError(unknown_choice(f"argument of {cls.__name__}", key, valid))


@dataclass
class Episode:
    """The plant and demand of one episode, packed for the kernel."""

    params: PlantParams
    packed: PackedPlant
    demand: np.ndarray        #: (N, 3) leg demands, m
    pose_demand: np.ndarray   #: (N, 3)
    scenario: str
    noise_seed: np.uint64


class EpisodeSource:
    """Draws episodes: a fixed scenario (or one of several, or ``random-smooth`` with a
    seed drawn per episode), and the nominal or a randomised plant, from a Generator."""

    def __init__(self, scenario: ScenarioLike | Sequence[ScenarioLike], plant: str | Path
                 | PlantParams, randomization: DomainRandomization | None,
                 solver: Solver, options: Options | None = None) -> None:
        items = list(scenario) if isinstance(scenario, (list, tuple)) else [scenario]
        if not items:
            raise ParameterError("scenario list is empty")
        self.scenarios = [S.resolve(s) for s in items]
        self.base = resolve(plant)
        self.randomization = randomization
        self.solver = solver
        self.options = options
        self._cache: dict[int, Any] = {}

    def draw(self, rng: np.random.Generator) -> Episode:
        i = int(rng.integers(len(self.scenarios))) if len(self.scenarios) > 1 else 0
        scen = self.scenarios[i]
        if scen.name == "random-smooth":
            scen = scen.with_overrides(seed=int(rng.integers(0, 1000)))
            dem = self._sample(scen)
        else:
            if i not in self._cache:
                self._cache[i] = self._sample(scen)
            dem = self._cache[i]
        params = (self.randomization.sample(self.base, rng) if self.randomization
                  else self.base)
        return Episode(params=params, packed=pack(params, self.solver.control_period),
                       demand=np.ascontiguousarray(dem.legs), pose_demand=dem.pose,
                       scenario=scen.name,
                       noise_seed=np.uint64(rng.integers(0, 2**63, dtype=np.int64)))

    def _sample(self, scen: S.Scenario):
        dem = scen.sample(self.solver.control_period, radius=self.base.geometry.radius,
                          stroke_limit_m=self.base.cylinder.half_stroke)
        check_demand(self.options, dem.legs, self.solver.control_period)
        return dem


def plant_features(params: PlantParams, base: PlantParams) -> np.ndarray:
    """(14,) float32 plant descriptors, ~0 at ``base`` and O(1) over the default
    randomisation ranges: per branch friction, viscous and dead-volume log-ratios and
    null-offset, payload; supply pressure and noise log-ratios."""
    f = []
    for b, b0 in zip(params.branches, base.branches, strict=True):
        f.append(np.log(b.friction_scale / b0.friction_scale) / 0.3)
        f.append((b.null_offset - b0.null_offset) / 0.02)
        f.append(np.log(b.dead_volume_scale / b0.dead_volume_scale) / 0.25)
        f.append((b.payload - b0.payload) / 0.5)
    f.append((params.supply.pressure - base.supply.pressure) / 5e4)
    noise0 = max(base.sensors.position_noise, 1e-12)
    f.append(np.log(max(params.sensors.position_noise, 1e-12) / noise0))
    return np.clip(np.array(f, dtype=np.float32), -10.0, 10.0)


def scenario_features(demand: np.ndarray, pose: np.ndarray, dt: float) -> np.ndarray:
    """(6,) float32: RMS of h (/30 mm), alpha and beta (/0.2 rad), largest leg demand
    (/50 mm), mean leg-demand speed (/0.1 m/s), duration (/20 s)."""
    rate = np.abs(np.diff(demand, axis=0)).mean() / dt if len(demand) > 1 else 0.0
    return np.clip(np.array([
        np.sqrt(np.mean(pose[:, 2] ** 2)) / 0.03,
        np.sqrt(np.mean(pose[:, 0] ** 2)) / 0.2,
        np.sqrt(np.mean(pose[:, 1] ** 2)) / 0.2,
        np.abs(demand).max() / 0.05,
        rate / 0.1,
        len(demand) * dt / 20.0,
    ], dtype=np.float32), -10.0, 10.0)


class KernelState:
    """Plant, controller and cost state of one running episode (continued call by call)."""

    def __init__(self, episode: Episode) -> None:
        self.y, self.mode = initial_state(episode.packed)
        self.cs = np.zeros(K.N_CS)
        self.acc = np.zeros(N_ACC)
        self.impact = np.zeros(3)
        self.tick = 0
        self.failed = False


def positions(y: np.ndarray) -> np.ndarray:
    """(3,) piston positions, m, from a packed state."""
    return y[[c * L.N_CYL_STATE + L.S_X for c in range(3)]]


def interval_features(state: KernelState, episode: Episode, k: int, integ: np.ndarray,
                      gains_norm: np.ndarray) -> np.ndarray:
    """Observation of the scheduling/valve envs at tick ``k`` (after the last interval).

    Leg errors (/30 mm), pair average and difference errors (/10 mm), error integrals
    over the episode (/30 mm s), demands (/50 mm), velocities (/0.3 m/s), cap and rod
    pressures ((p - p_atm)/(p_s - p_atm) in 0..1), demand change over the next interval
    (/30 mm), and the current normalised gains (or commands).
    """
    y = state.y
    x = positions(y)
    v = y[[c * L.N_CYL_STATE + L.S_V for c in range(3)]]
    pc = y[[c * L.N_CYL_STATE + L.S_P_CAP for c in range(3)]]
    pr = y[[c * L.N_CYL_STATE + L.S_P_ROD for c in range(3)]]
    n = episode.demand.shape[0]
    r = episode.demand[min(k, n - 1)]
    r_next = episode.demand[min(k + 1, n - 1)]
    e = r - x
    j = [1, 2, 0]
    e_avg = 0.5 * (e + e[j])
    e_diff = e - e[j]
    g = episode.packed.glob
    p_atm, p_s = g[L.G_P_ATM], g[L.G_P_SUPPLY]
    obs = np.concatenate([
        e / 0.03, e_avg / 0.01, e_diff / 0.01, integ / 0.03, r / 0.05, v / 0.3,
        (pc - p_atm) / (p_s - p_atm), (pr - p_atm) / (p_s - p_atm), (r_next - r) / 0.03,
        gains_norm,
    ])
    return np.clip(obs, -10.0, 10.0).astype(np.float32)


def make_config(gl: GainLayout, gains: np.ndarray, options: Options | None,
                solver: Solver) -> np.ndarray:
    """Controller configuration vector for physical gains (G,) (see also
    :func:`pneuma_gym.controllers.config.check_demand`, run at each reset)."""
    return pack_controller(GainSet(gl.controller, gl.layout, tuple(gains)), options,
                           solver.control_period)


def resolve_layout(controller: str, gain_layout: str) -> GainLayout:
    return layout_for(controller, gain_layout)


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """float64 action of ``shape``; NaN/inf or a wrong shape raise ValueError; values
    outside [-1, 1] are clipped (documented in each env)."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a}")
    return np.clip(a, -1.0, 1.0)

