"""Open-loop simulation: valve commands per control tick in, time series out.

>>> import numpy as np
>>> from pneuma_gym.plant import simulate_open_loop
>>> u = np.zeros((2000, 3)); u[:, 0] = 0.3          # 2 s, cylinder 1 valve 30 % open
>>> traj = simulate_open_loop(u, "paper-rig", seed=0)
>>> traj.x.shape                                     # (ticks, cylinders), metres
(2000, 3)

Commands of shape (B, N, 3) simulate B platforms at once, in parallel over all cores
(numba ``prange``); ``plant`` may then be one parameter set or a sequence of B of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.errors import CommandError, ParameterError
from pneuma_gym.kernel_cache import kernel_array
from pneuma_gym.parallel import numba_threads
from pneuma_gym.params import PlantParams, resolve
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import (
    Solver,
    Stepping,
    advance_tick,
    make_workspace,
    pack_for,
    solver_for,
)
from pneuma_gym.plant.pack import PackedPlant, plant_row, stack_packed
from pneuma_gym.plant.sensors import measure, platform_seeds, record
from pneuma_gym.plant.state import InitialState, initial_state
from pneuma_gym.plant.status import NO_FAILURE, encode_failure, raise_failure


@njit(cache=True, error_model="numpy")
def _run_one(commands, plant, stepping, seed, y, mode, impact, record_every, records) -> int:
    """Simulate one platform under ``commands`` (N, 3): ``plant`` a PackedPlant,
    ``stepping`` a Stepping (or the tuples of their fields), uint64 ``seed``; ``y``
    (N_STATE,), ``mode`` (3,) and ``impact`` (3,) in/out; every ``record_every``-th tick
    into ``records`` (ceil(N / record_every), N_REC). Returns -1 or the failure code."""
    workspace = make_workspace()
    meas = np.zeros((2, 3))
    return _run_ticks(commands, PackedPlant(*plant), Stepping(*stepping), seed, y, mode,
                      impact, record_every, records, workspace, meas)


@njit(cache=True, error_model="numpy", _nrt=False)
def _run_ticks(commands, plant, stepping, seed, y, mode, impact, record_every, records,
               workspace, meas) -> int:
    """The tick loop of :func:`_run_one` given its scratch (``workspace`` of
    make_workspace, ``meas`` (2, 3): position and pressure readings); allocates nothing,
    so it runs without reference counting."""
    stages, small, work, spool_cache = workspace
    meas_x = meas[0]
    meas_p = meas[1]
    n = commands.shape[0]
    for k in range(n):
        recording = k % record_every == 0
        measure(y, k, seed, plant.glob, meas_x, meas_p, recording)
        if recording:
            record(records[k // record_every], y, commands[k], meas_x, meas_p)
        status = advance_tick(y, mode, commands[k], plant.cyl, plant.glob, plant.mass,
                              plant.coupled, stepping.physics_dt, stepping.substeps,
                              stepping.method, stepping.max_rate_dt, stages, small, work,
                              impact, spool_cache)
        if status != plant_layout.STATUS_OK:
            return encode_failure(k, status)
    return NO_FAILURE


@njit(cache=True, error_model="numpy", parallel=True)
def _run_batch(commands, plants, stepping, seeds, y, mode, impact, record_every, records,
               fail_codes) -> None:
    """B platforms of :func:`_run_one` in parallel: ``commands`` (B, N, 3), ``plants`` a
    PlantBatch, ``y``, ``mode``, ``impact``, ``records`` and ``fail_codes`` with a
    leading axis B."""
    cyl, glob, mass, coupled = plants
    physics_dt, substeps, method, max_rate_dt = stepping  # scalars into the parallel loop
    for b in prange(commands.shape[0]):
        fail_codes[b] = _run_one(commands[b], plant_row(cyl, glob, mass, coupled, b),
                                 Stepping(physics_dt, substeps, method, max_rate_dt),
                                 seeds[b], y[b], mode[b], impact[b], record_every,
                                 records[b])


@dataclass(frozen=True)
class PlantTrajectory:
    """Recorded time series of an open-loop run.

    Arrays have shape (n_records, 3) for one platform or (B, n_records, 3) for a batch;
    sample k is the state at the start of control tick k * record_every (before the command
    of that tick acts) and the command applied during that tick.
    """

    t: np.ndarray  #: (n_records,) s
    records: np.ndarray  #: (B, n_records, N_REC), channels of layout.R_*
    final_state: np.ndarray  #: (B, N_STATE)
    final_mode: np.ndarray  #: (B, 3) layout.MODE_*
    impact_speed: np.ndarray  #: (B, 3) largest end-stop impact speed per cylinder, m/s
    batched: bool
    #: the solver the run took: the one asked for, or for a stiff plant its refinement
    #: (the finest step any plant of a batch needs, for all of them)
    solver: Solver | None = None

    def _channel(self, start: int, width: int = 3) -> np.ndarray:
        out = self.records[..., start : start + width]
        if width == 1:
            out = out[..., 0]
        return out if self.batched else out[0]

    @property
    def x(self) -> np.ndarray:
        """Piston positions from mid-stroke, m (+ = extended)."""
        return self._channel(plant_layout.R_X)

    @property
    def v(self) -> np.ndarray:
        """Piston velocities, m/s."""
        return self._channel(plant_layout.R_V)

    @property
    def p_cap(self) -> np.ndarray:
        """Cap (lower) chamber pressures p_d, Pa abs."""
        return self._channel(plant_layout.R_P_CAP)

    @property
    def p_rod(self) -> np.ndarray:
        """Rod (upper) chamber pressures p_u, Pa abs."""
        return self._channel(plant_layout.R_P_ROD)

    @property
    def spool(self) -> np.ndarray:
        """Spool positions, fraction of travel (-1..1)."""
        return self._channel(plant_layout.R_SPOOL)

    @property
    def command(self) -> np.ndarray:
        """Applied (saturated) valve commands, -1..1 (0-10 V: u = (V - 5)/5)."""
        return self._channel(plant_layout.R_COMMAND)

    @property
    def x_meas(self) -> np.ndarray:
        """Position sensor readings, m."""
        return self._channel(plant_layout.R_X_MEAS)

    @property
    def p_meas(self) -> np.ndarray:
        """Cap-chamber pressure sensor readings, Pa abs."""
        return self._channel(plant_layout.R_P_MEAS)

    @property
    def p_line(self) -> np.ndarray:
        """Supply-line pressure, Pa abs (the supply pressure when the line is ideal)."""
        return self._channel(plant_layout.R_P_LINE, 1)


def validate_commands(commands: np.ndarray) -> np.ndarray:
    """(B, N, 3) float64 commands; NaN/inf or a wrong shape raise :class:`CommandError`."""
    u = np.asarray(commands, dtype=float)
    if u.ndim == 2:
        u = u[None]
    if u.ndim != 3 or u.shape[-1] != 3 or u.shape[1] == 0:
        raise CommandError(
            f"commands must have shape (ticks, 3) or (platforms, ticks, 3), got {u.shape}"
        )
    bad = ~np.isfinite(u)
    if bad.any():
        b, k, c = np.argwhere(bad)[0]
        raise CommandError(
            f"command of cylinder {c + 1} at tick {k} (platform {b}) is {u[b, k, c]}; "
            "commands must be finite (values outside [-1, 1] saturate)"
        )
    return kernel_array(u)  # one compiled signature for every caller


def pack_batch(plant: str | PlantParams | Sequence[str | PlantParams], n: int,
               solver: Solver) -> tuple[list[PlantParams], list[PackedPlant], Solver]:
    """Resolve one plant (used n times) or a sequence of n plants, pack them for
    ``solver`` and choose the batch's step
    (:func:`~pneuma_gym.plant.integrator.solver_for`)."""
    plants = [plant] * n if isinstance(plant, (str, PlantParams)) else list(plant)
    if len(plants) != n:
        raise ParameterError(f"got {len(plants)} plants for {n} platforms; give one or {n}")
    params = [resolve(p) for p in plants]
    packed = [pack_for(p, solver) for p in params]
    return params, packed, solver_for(packed[:1] if len(set(map(id, params))) == 1
                                      else packed, solver)


def simulate_open_loop(
    commands: np.ndarray,
    plant: str | PlantParams | Sequence[str | PlantParams] = "ideal",
    *,
    solver: Solver | None = None,
    seed: int = 0,
    initial: InitialState | None = None,
    record_every: int = 1,
    threads: int | None = None,
) -> PlantTrajectory:
    """Simulate the platform(s) under given valve commands.

    Parameters
    ----------
    commands
        (N, 3) or (B, N, 3) valve commands in [-1, 1], one row per control tick. Values
        outside [-1, 1] saturate (the valve cannot open further); NaN/inf raise
        :class:`~pneuma_gym.errors.CommandError`.
    plant
        Preset name, TOML path or :class:`PlantParams`; for a batch also a sequence of B.
    solver
        Control period, physics step and method (default :class:`Solver`()); a stiff
        plant takes a finer physics step (``PlantTrajectory.solver``, with a
        :class:`~pneuma_gym.errors.StepRefinedWarning`).
    seed
        Sensor-noise seed; platform b of a batch uses an independent stream derived from it.
    initial
        Starting state (default: at rest at mid-stroke, pressurised and balanced).
    record_every
        Record every k-th control tick (k >= 1) to save memory on long batches.
    threads
        Worker threads for a batch (default: all cores).

    Raises
    ------
    SimulationError
        When a state leaves its physical bounds, naming the time and the state.
    """
    solver = solver or Solver()
    u = validate_commands(commands)
    n_plat, n_ticks = u.shape[0], u.shape[1]
    if not isinstance(record_every, int) or record_every < 1:
        raise ParameterError(f"record_every = {record_every!r} must be a whole number >= 1")
    _, packed, solver = pack_batch(plant, n_plat, solver)
    plants = stack_packed(packed)
    y = np.empty((n_plat, plant_layout.N_STATE))
    mode = np.empty((n_plat, 3), dtype=np.int64)
    for b, p in enumerate(packed):
        y[b], mode[b] = initial_state(p, initial)
    n_rec = (n_ticks + record_every - 1) // record_every
    records = np.zeros((n_plat, n_rec, plant_layout.N_REC))
    impact = np.zeros((n_plat, 3))
    fail_codes = np.full(n_plat, NO_FAILURE, dtype=np.int64)
    seeds = platform_seeds(seed, n_plat)
    with numba_threads(threads):
        _run_batch(u, plants, solver.stepping, seeds, y, mode, impact, record_every, records,
                   fail_codes)
    for b in range(n_plat):
        if fail_codes[b] >= 0:
            raise_failure(fail_codes[b], b, y[b], solver.control_period)
    t = np.arange(n_rec) * record_every * solver.control_period
    return PlantTrajectory(t=t, records=records, final_state=y, final_mode=mode,
                           impact_speed=impact, batched=u.shape[0] > 1 or np.ndim(commands) == 3,
                           solver=solver)
