"""What the PneumaGym environments share: arguments, plant/scenario draws, observations.

The environments are thin layers over :mod:`pneuma_gym.rollout_kernel`: the controller and
the plant run in the same compiled loop, the environment only decides gains (or valve
commands) between calls.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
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
Rows = np.ndarray | slice  #: a selection of rows: an index array (m,) or a slice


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


_X = np.array([c * L.N_CYL_STATE + L.S_X for c in range(3)])  # positions in a state


class KernelRows(ABC):
    """Inputs and state of the compiled closed loop for ``b`` platforms, one row each.

    A single env owns a one-row instance; the native vector env shares one among its
    sub-environments (row i = sub-env i), so that one call of
    :func:`~pneuma_gym.rollout_kernel.closed_loop_batch_continue` steps them all and nothing
    is stacked or scattered per step. The kernel updates the state rows in place.

    State, continued call by call: ``y`` (b, N_STATE), ``mode`` (b, 3) int64, ``acc``
    (b, N_ACC), ``impact`` (b, 3), ``cs`` (b, N_CS); ``tick`` (b,) control ticks done,
    ``failed`` (b,) bool. The plant and demand of each row's episode (:meth:`load`):
    ``cp`` (b, 3, N_CYL_PARAMS), ``gp`` (b, N_GLOBAL_PARAMS), ``mass`` (b, 3, 3) kg,
    ``coupled`` (b,) bool, ``seeds`` (b,) uint64, ``demand`` (b, capacity, 3) leg demands
    in m (row i valid for ``n_ticks[i]`` ticks), ``scenario`` names, and the initial state
    ``y0``, ``mode0``. The next call: ``cfg`` (b, N_CFG) and ``lengths`` (b,) ticks to run
    (0 skips the row); after it, ``fail`` (b,) (-1, or tick * 16 + status).

    Methods take a selection of rows ``idx`` (:data:`Rows`): a slice reads views, an
    index array copies. Subclasses say where the kernel reads its demand and feed-forward
    (:meth:`batch_inputs`) and add their own per-episode rows.
    """

    def __init__(self, b: int) -> None:
        self.b = b
        self.index = np.arange(b)
        self.y = np.zeros((b, L.N_STATE))
        self.mode = np.zeros((b, 3), dtype=np.int64)
        self.acc = np.zeros((b, N_ACC))
        self.impact = np.zeros((b, 3))
        self.cs = np.zeros((b, K.N_CS))
        self.tick = np.zeros(b, dtype=np.int64)
        self.failed = np.zeros(b, dtype=bool)
        self.cp = np.zeros((b, 3, L.N_CYL_PARAMS))
        self.gp = np.zeros((b, L.N_GLOBAL_PARAMS))
        self.mass = np.zeros((b, 3, 3))
        self.coupled = np.zeros(b, dtype=bool)
        self.seeds = np.zeros(b, dtype=np.uint64)
        self.demand = np.zeros((b, 0, 3))
        self.n_ticks = np.zeros(b, dtype=np.int64)
        self.scenario: list[str] = [""] * b
        self.y0 = np.zeros_like(self.y)
        self.mode0 = np.zeros_like(self.mode)
        self.cfg = np.zeros((b, K.N_CFG))
        self.lengths = np.zeros(b, dtype=np.int64)
        self.fail = np.full(b, -1, dtype=np.int64)

    def load(self, i: int, episode: Episode) -> None:
        """Put a new episode in row ``i``, at its initial state."""
        pk = episode.packed
        self.cp[i], self.gp[i], self.mass[i] = pk.cyl, pk.glob, pk.mass
        self.coupled[i] = pk.coupled
        self.seeds[i] = episode.noise_seed
        n = episode.demand.shape[0]
        if n > self.demand.shape[1]:
            self._grow(n)
        self.demand[i, :n] = episode.demand
        self.n_ticks[i] = n
        self.scenario[i] = episode.scenario
        self.y0[i], self.mode0[i] = initial_state(pk)
        self.restart(i)

    def restart(self, idx: Rows | int) -> None:
        """Rows ``idx`` back to the initial state of their episodes."""
        self.y[idx] = self.y0[idx]
        self.mode[idx] = self.mode0[idx]
        self.acc[idx] = 0.0
        self.impact[idx] = 0.0
        self.cs[idx] = 0.0
        self.tick[idx] = 0
        self.failed[idx] = False

    def _grow(self, n: int) -> None:
        grown = np.zeros((self.b, n, 3))
        grown[:, : self.demand.shape[1]] = self.demand
        self.demand = grown

    @abstractmethod
    def batch_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Demand and feed-forward (b, >= max(lengths), 3) of the next call."""

    def inputs(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row ``i`` of the next call: demand (n, 3), feed-forward (n, 3) and cfg."""
        dem, ff = self.batch_inputs()
        n = self.lengths[i]
        return dem[i, :n], ff[i, :n], self.cfg[i]

    def state(self, i: int) -> KernelState:
        """The state of row ``i``, as views."""
        return KernelState(self, i)


class KernelState:
    """Plant, controller and cost state of one running episode: views of one row of a
    :class:`KernelRows` (the kernel updates them in place)."""

    def __init__(self, rows: KernelRows, i: int) -> None:
        self.y, self.mode, self.cs = rows.y[i], rows.mode[i], rows.cs[i]
        self.acc, self.impact = rows.acc[i], rows.impact[i]
        self._rows, self._i = rows, i

    @property
    def tick(self) -> int:
        """Control ticks done in the episode."""
        return int(self._rows.tick[self._i])

    @tick.setter
    def tick(self, value: int) -> None:
        self._rows.tick[self._i] = value

    @property
    def failed(self) -> bool:
        return bool(self._rows.failed[self._i])

    @failed.setter
    def failed(self, value: bool) -> None:
        self._rows.failed[self._i] = value


@dataclass
class StepBatch:
    """One step of m platforms: ``obs`` (m, O) float32, ``reward`` (m,) float64,
    ``terminated`` and ``truncated`` (m,) bool, ``info`` key -> (m,) array (float64, bool
    or object)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, np.ndarray]

    def row(self, j: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Row ``j`` as a single env's step result (Python scalars)."""
        info = {k: v[j] if v.dtype == object else v[j].item() for k, v in self.info.items()}
        return (self.obs[j], float(self.reward[j]), bool(self.terminated[j]),
                bool(self.truncated[j]), info)

    def info_dicts(self) -> list[dict[str, Any]]:
        """The info of every row as a dict of Python scalars."""
        cols = {k: v.tolist() for k, v in self.info.items()}
        return [dict(zip(cols, vals, strict=True)) for vals in zip(*cols.values(), strict=True)]


def object_array(values: Iterable[Any]) -> np.ndarray:
    """1-D object array of ``values`` (never split into a 2-D array, whatever they are)."""
    values = list(values)
    out = np.empty(len(values), dtype=object)
    for j, v in enumerate(values):
        out[j] = v
    return out


def positions(y: np.ndarray) -> np.ndarray:
    """(..., 3) piston positions, m, from packed states (..., N_STATE)."""
    return y[..., _X]


def make_config(gl: GainLayout, gains: np.ndarray, options: Options | None,
                solver: Solver) -> np.ndarray:
    """Controller configuration vector for physical gains (G,) (see also
    :func:`pneuma_gym.controllers.config.check_demand`, run at each reset)."""
    return pack_controller(GainSet(gl.controller, gl.layout, tuple(gains)), options,
                           solver.control_period)


class ConfigPacker:
    """Configuration vectors (M, N_CFG) for physical gains (M, G): row j is
    :func:`make_config` of ``gains[j]``. The options part is packed once, by
    :func:`make_config` at the first call (so a wrong options type raises there), and
    again only when another layout, options or solver object is passed."""

    def __init__(self) -> None:
        self._for: tuple[Any, ...] = ()
        self._template = np.zeros(K.N_CFG)

    def __call__(self, gl: GainLayout, gains: np.ndarray, options: Options | None,
                 solver: Solver) -> np.ndarray:
        key = (gl, options, solver)
        if len(self._for) != 3 or any(a is not b for a, b in zip(key, self._for, strict=True)):
            self._template = make_config(gl, gains[0], options, solver)
            self._for = key
        cfg = np.empty((gains.shape[0], K.N_CFG))
        cfg[:] = self._template
        cfg[:, K.K_GAINS:] = gl.expand(gains)
        return cfg


def resolve_layout(controller: str, gain_layout: str) -> GainLayout:
    return layout_for(controller, gain_layout)


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """float64 actions (M, *shape); NaN/inf or a wrong shape raise ValueError (naming the
    first bad action); values outside [-1, 1] are clipped (documented in each env)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape[1:] != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape[1:]}")
    finite = np.isfinite(a).reshape(a.shape[0], -1).all(axis=1)
    if not finite.all():
        raise ValueError(f"action must be finite, got {a[np.argmin(finite)]}")
    return np.clip(a, -1.0, 1.0)
