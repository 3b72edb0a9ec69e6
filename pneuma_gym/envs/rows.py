"""Kernel inputs and state of ``b`` platforms, one row each, and the one kernel call.

A single env owns a one-row :class:`KernelRows`; the native vector env one row per
sub-environment. :func:`run_closed_loop` is the only place in the envs that calls the
compiled closed loop (one platform, or all rows in one parallel call).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.cost import N_ACC
from pneuma_gym.envs.episodes import Episode
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.state import initial_state
from pneuma_gym.rollout_kernel import N_REC_CL, closed_loop, closed_loop_batch_continue

Rows = np.ndarray | slice  #: a selection of rows: an index array (m,) or a slice

_NO_RECORD = np.zeros((0, N_REC_CL))


class KernelRows(ABC):
    """Inputs and state of the compiled closed loop for ``b`` platforms, one row each.

    The kernel updates the state rows in place, so a step neither stacks nor scatters.

    Attributes
    ----------
    y : ndarray, shape (b, N_STATE)
        Plant states. ``mode`` (b, 3) int64 end-stop modes, ``cost_sums`` (b, N_ACC) cost
        accumulators, ``impact`` (b, 3), ``ctrl_state`` (b, N_CS) controller memory, all
        continued call by call.
    tick : ndarray, shape (b,), int64
        Control ticks done in the episode; ``failed`` (b,) bool, the episode diverged.
    cyl_params, global_params, mass, coupled, noise_seeds
        The packed plant of each row's episode (:meth:`load`): (b, 3, N_CYL_PARAMS),
        (b, N_GLOBAL_PARAMS), (b, 3, 3) kg, (b,) bool, (b,) uint64.
    demand : ndarray, shape (b, capacity, 3)
        Leg demands, m; row i is valid for ``n_ticks[i]`` ticks.
    episodes : list of Episode or None
        The episode of each row (None before its first reset).
    cfg : ndarray, shape (b, N_CFG)
        Controller configuration of the next call; ``lengths`` (b,) ticks it runs (0
        skips the row); after it ``fail_code`` (b,): -1, or tick * 16 + status.

    Methods take a selection of rows ``idx`` (:data:`Rows`): a slice reads views, an
    index array copies. Subclasses say where the kernel reads its demand and feed-forward
    (:meth:`batch_inputs`) and add their own per-episode rows.
    """

    def __init__(self, b: int) -> None:
        self.b = b
        self.index = np.arange(b)
        self.y = np.zeros((b, plant_layout.N_STATE))
        self.mode = np.zeros((b, 3), dtype=np.int64)
        self.cost_sums = np.zeros((b, N_ACC))
        self.impact = np.zeros((b, 3))
        self.ctrl_state = np.zeros((b, controller_kernel.N_CS))
        self.tick = np.zeros(b, dtype=np.int64)
        self.failed = np.zeros(b, dtype=bool)
        self.cyl_params = np.zeros((b, 3, plant_layout.N_CYL_PARAMS))
        self.global_params = np.zeros((b, plant_layout.N_GLOBAL_PARAMS))
        self.mass = np.zeros((b, 3, 3))
        self.coupled = np.zeros(b, dtype=bool)
        self.noise_seeds = np.zeros(b, dtype=np.uint64)
        self.demand = np.zeros((b, 0, 3))
        self.n_ticks = np.zeros(b, dtype=np.int64)
        self.episodes: list[Episode | None] = [None] * b
        self.y0 = np.zeros_like(self.y)
        self.mode0 = np.zeros_like(self.mode)
        self.cfg = np.zeros((b, controller_kernel.N_CFG))
        self.lengths = np.zeros(b, dtype=np.int64)
        self.fail_code = np.full(b, -1, dtype=np.int64)

    def load(self, i: int, episode: Episode) -> None:
        """Put ``episode`` in row ``i``, at its initial state."""
        packed = episode.packed
        self.cyl_params[i], self.global_params[i] = packed.cyl, packed.glob
        self.mass[i] = packed.mass
        self.coupled[i] = packed.coupled
        self.noise_seeds[i] = episode.noise_seed
        n = episode.demand.shape[0]
        if n > self.demand.shape[1]:
            self._grow(n)
        self.demand[i, :n] = episode.demand
        self.n_ticks[i] = n
        self.episodes[i] = episode
        self.y0[i], self.mode0[i] = initial_state(packed)
        self.restart(i)

    def restart(self, idx: Rows | int) -> None:
        """Rows ``idx`` back to the initial state of their episodes."""
        self.y[idx] = self.y0[idx]
        self.mode[idx] = self.mode0[idx]
        self.cost_sums[idx] = 0.0
        self.impact[idx] = 0.0
        self.ctrl_state[idx] = 0.0
        self.tick[idx] = 0
        self.failed[idx] = False

    def scenario_names(self, sel: np.ndarray) -> np.ndarray:
        """Object array (m,) of the scenario names of rows ``sel``."""
        return object_array(self.episodes[i].scenario for i in sel.tolist())

    def _grow(self, n: int) -> None:
        grown = np.zeros((self.b, n, 3))
        grown[:, : self.demand.shape[1]] = self.demand
        self.demand = grown

    @abstractmethod
    def batch_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Demand and feed-forward (b, >= max(lengths), 3) of the next call."""

    def inputs(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row ``i`` of the next call: demand (n, 3), feed-forward (n, 3) and cfg."""
        demand, feedforward = self.batch_inputs()
        n = self.lengths[i]
        return demand[i, :n], feedforward[i, :n], self.cfg[i]

    def state(self, i: int) -> KernelState:
        """The state of row ``i``, as views."""
        return KernelState(self, i)


class KernelState:
    """Plant, controller and cost state of one running episode: views of one row of a
    :class:`KernelRows` (the kernel updates them in place).

    Attributes
    ----------
    y : ndarray, shape (N_STATE,)
    mode : ndarray, shape (3,), int64
    ctrl_state : ndarray, shape (N_CS,)
    cost_sums : ndarray, shape (N_ACC,)
    impact : ndarray, shape (3,)
    """

    def __init__(self, rows: KernelRows, i: int) -> None:
        self.y, self.mode, self.ctrl_state = rows.y[i], rows.mode[i], rows.ctrl_state[i]
        self.cost_sums, self.impact = rows.cost_sums[i], rows.impact[i]
        self._rows, self._i = rows, i

    @property
    def tick(self) -> int:
        """Control ticks done in the episode."""
        return int(self._rows.tick[self._i])


@dataclass
class StepBatch:
    """One step of m platforms.

    Attributes
    ----------
    obs : ndarray, shape (m, O), float32
    reward : ndarray, shape (m,), float64
    terminated, truncated : ndarray, shape (m,), bool
    info : dict of str to ndarray, shape (m,)
        float64, bool or object columns.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, np.ndarray]

    def row(self, j: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Row ``j`` as a single env's step result (Python scalars)."""
        return (self.obs[j], float(self.reward[j]), bool(self.terminated[j]),
                bool(self.truncated[j]), info_row(self.info, j))

    def info_dicts(self) -> list[dict[str, Any]]:
        """The info of every row as a dict of Python scalars."""
        return info_dicts(self.info)


def info_row(columns: dict[str, np.ndarray], j: int) -> dict[str, Any]:
    """Row ``j`` of info columns as a dict of Python scalars (objects as they are)."""
    return {k: v[j] if v.dtype == object else v[j].item() for k, v in columns.items()}


def info_dicts(columns: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Every row of info columns (m,) as a dict of Python scalars."""
    cols = {k: v.tolist() for k, v in columns.items()}
    return [dict(zip(cols, vals, strict=True)) for vals in zip(*cols.values(), strict=True)]


def object_array(values: Iterable[Any]) -> np.ndarray:
    """1-D object array of ``values`` (never split into a 2-D array, whatever they are)."""
    values = list(values)
    out = np.empty(len(values), dtype=object)
    for j, v in enumerate(values):
        out[j] = v
    return out


def run_closed_loop(rows: KernelRows, solver: Solver) -> None:
    """Run the compiled closed loop on ``rows`` as their ``lengths`` say.

    One row: the single-platform kernel on views of the row. Several: one parallel call
    over all rows (rows of length 0 are skipped). Updates the state rows in place and
    writes ``rows.fail_code``.

    Parameters
    ----------
    rows : KernelRows
    solver : Solver
    """
    if rows.b == 1:
        demand, feedforward, cfg = rows.inputs(0)
        rows.fail_code[0] = closed_loop(
            demand, feedforward, cfg, rows.cyl_params[0], rows.global_params[0],
            rows.mass[0], bool(rows.coupled[0]), rows.y[0], rows.mode[0],
            rows.noise_seeds[0], solver.physics_dt, solver.substeps, solver.method_id,
            solver.max_rate_dt, 0, _NO_RECORD, rows.cost_sums[0], rows.impact[0],
            rows.ctrl_state[0])
        return
    demand, feedforward = rows.batch_inputs()
    closed_loop_batch_continue(
        demand, rows.lengths, feedforward, rows.cfg, rows.cyl_params, rows.global_params,
        rows.mass, rows.coupled, rows.y, rows.mode, rows.noise_seeds, solver.physics_dt,
        solver.substeps, solver.method_id, solver.max_rate_dt, rows.cost_sums, rows.impact,
        rows.ctrl_state, rows.fail_code)
