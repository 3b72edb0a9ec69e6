"""Replaying measured logs on candidate plants: the residuals a fit minimises.

Two replays (``docs/fitting.md``):

* **open loop** -- the logged valve commands drive the plant, one control tick per log
  sample (the log must be evenly sampled; its spacing becomes the control period). Since a
  pneumatic leg integrates its valve command, a small model error makes a long free replay
  drift; ``segment_s`` > 0 restarts the replay every ``segment_s`` seconds from the measured
  positions (*N-step prediction error*, a form of multiple shooting): each leg moved to a
  local quadratic fit of its measured positions (+-:data:`ANCHOR_WINDOW_S`), chamber
  pressures from the log where it has them, everything else (velocities, spool, unlogged
  pressures, supply line) carried over from the end of the previous segment;
* **closed loop** -- the demand (the log's demand columns, or a scenario) and the
  controller with its gains re-run the loop on the simulator's control grid, under
  ``noise_streams`` sensor-noise streams whose mean positions are read at the log's sample
  times: logs slower than the loop (the paper logged at 4 Hz) work too.

The replay simulates the *true* positions and compares them with the *measured* ones. In
open loop the sensor model is switched off (no noise, no quantisation), so a perfect model
leaves only the sensor noise as residual; in closed loop it stays on (the controller's
reaction to the noise is part of the loop's behaviour), and the residual then also holds
the difference between the rig's noise and the simulated noise, which the loop turns into
motion (``docs/fitting.md``). Residuals are scaled by the channel's noise level
(``position_sigma`` m, ``pressure_sigma`` Pa), so the cost -- their mean square -- is
about 1 for a perfect model and its variance is what a confidence interval needs.

Initial state: at rest at the measured start positions (the mean of the samples before
the legs move, at most :data:`REST_WINDOW_S`), the logged chamber pressures where the log
has them, else the balanced pressures of :class:`~pneuma_gym.plant.state.InitialState`
(a rig at rest before its test); the controller's integrators start at 0.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import Options, pack_controllers
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.errors import ParameterError, StepRefinedWarning, did_you_mean
from pneuma_gym.fitting.kernels import closed_loop_batch_recorded
from pneuma_gym.fitting.logs import RigLog
from pneuma_gym.fitting.parameters import ParameterSpace
from pneuma_gym.kernel_cache import kernel_array
from pneuma_gym.params import PlantParams
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import (
    MAX_REFINEMENT,
    Solver,
    pack_for,
    solver_for,
    stiffness_factor,
)
from pneuma_gym.plant.openloop import _run_batch
from pneuma_gym.plant.pack import PackedPlant, PlantBatch, stack_packed
from pneuma_gym.plant.sensors import platform_seeds
from pneuma_gym.plant.state import InitialState, initial_state
from pneuma_gym.rollout_kernel import N_REC_CL, new_loop_state

MODES = ("open-loop", "closed-loop")
CHANNELS = ("x", "p_cap", "p_rod")
#: Half-width of the window of the straight-line fit that gives a segment's start state, s.
ANCHOR_WINDOW_S = 0.01
#: Longest stretch of the log's first samples averaged for the start positions, s.
REST_WINDOW_S = 0.2
#: Residuals are grouped into clusters of this many s (or of one segment, if longer) for
#: the confidence intervals (:mod:`pneuma_gym.fitting.statistics`).
CLUSTER_BLOCK_S = 1.0


@dataclass(frozen=True)
class ReplaySettings:
    """How logs are replayed and their residuals weighed.

    Attributes
    ----------
    mode : str
        ``"open-loop"`` or ``"closed-loop"``.
    segment_s : float
        Open loop: restart from the measured state every ``segment_s`` s (0: one free
        replay of the whole log).
    gains : GainSet or None
        Closed loop: the controller and gains that ran on the rig (required there).
    options : Options or None
        Closed loop: controller options (None: the defaults).
    control_period : float
        Closed loop: the controller's period, s (open loop uses the log's spacing).
    scenario : str, Path, Scenario or None
        Closed loop: the demand of the logs slower than the control rate (or without
        demand columns). A log at the control rate replays its own demand columns; a
        slower one without a scenario replays its demand interpolated linearly, which
        smears its steps.
    channels : tuple of str
        Residual channels: ``x`` (positions) and optionally ``p_cap``, ``p_rod``.
    position_sigma, pressure_sigma : float
        Noise levels that scale the residuals, m and Pa.
    noise_streams : int
        Closed loop: replay each candidate under this many sensor-noise streams and
        compare their mean positions with the log (the rig's own noise stream is unknown;
        one stream's reaction to its noise would bias the fit toward that stream).
    fast : bool
        Replay with :meth:`Solver.fast` (one RK4 step per tick, split only for stability):
        about a fifth faster, a few um off the default solver over 2 s, much less within
        the restarted segments of an open-loop replay (the fit's global search uses it).
    """

    mode: str = "open-loop"
    segment_s: float = 0.0
    gains: GainSet | None = None
    options: Options | None = None
    control_period: float = 1e-3
    scenario: str | Path | scenarios.Scenario | None = None
    channels: tuple[str, ...] = ("x",)
    position_sigma: float = 2e-5
    pressure_sigma: float = 500.0
    noise_streams: int = 4
    fast: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"replay mode {self.mode!r}{did_you_mean(self.mode, MODES)}"
                                 f"; valid: {', '.join(MODES)}")
        if not (math.isfinite(self.segment_s) and self.segment_s >= 0.0):
            raise ParameterError(f"segment_s = {self.segment_s!r} must be a time >= 0 s")
        if self.mode == "closed-loop" and self.gains is None:
            raise ParameterError("a closed-loop replay needs the gains that ran on the rig "
                                 "(a gains JSON file: --gains)")
        if self.mode == "closed-loop" and self.segment_s > 0.0:
            raise ParameterError("segment_s restarts an open-loop replay; a closed-loop "
                                 "replay runs whole")
        bad = [c for c in self.channels if c not in CHANNELS]
        if bad or not self.channels or "x" not in self.channels:
            raise ParameterError(f"channels {self.channels!r}: use x, optionally with "
                                 f"p_cap and p_rod (valid: {', '.join(CHANNELS)})")
        if not (isinstance(self.noise_streams, int) and 1 <= self.noise_streams <= 64):
            raise ParameterError(f"noise_streams = {self.noise_streams!r} must be a whole "
                                 "number in 1..64")
        for name in ("position_sigma", "pressure_sigma", "control_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f"{name} = {value!r} must be positive")


@dataclass(frozen=True, eq=False)
class PreparedLog:
    """A log mapped onto the simulator's control grid (built by :func:`prepare_log`).

    ``sample_ticks`` (N,) tick of each log sample; ``inputs`` (n_ticks, 3) the valve
    commands (open loop) or leg demands in m (closed loop) per tick; ``x`` (N, 3) measured
    positions, m; ``pressures`` channel -> (N, 3) Pa for the pressure channels weighed;
    ``x0`` (3,) start positions, m; ``p0`` (2, 3) logged start pressures (cap, rod) in Pa
    or None; ``segments`` the (start, stop) ticks of the replay's segments with the measured
    start positions ``anchor_x`` (S, 3), m, and pressures ``anchor_p`` (S, 2, 3) Pa or None.
    """

    name: str
    solver: Solver
    sample_ticks: np.ndarray
    inputs: np.ndarray
    x: np.ndarray
    pressures: dict[str, np.ndarray]
    x0: np.ndarray
    p0: np.ndarray | None
    segments: tuple[tuple[int, int], ...]
    anchor_x: np.ndarray
    anchor_p: np.ndarray | None
    record_every: int = 1

    @property
    def n_ticks(self) -> int:
        """Control ticks the replay runs."""
        return int(self.inputs.shape[0])

    @property
    def n_samples(self) -> int:
        """N, the log samples compared."""
        return int(self.x.shape[0])


def _local_position(t: np.ndarray, x: np.ndarray, i: int, half: int) -> np.ndarray:
    """(3,) position at t[i] from a quadratic through x[i-half : i+half+1] (clipped to the
    log): the noise averages out and, unlike a straight line, an accelerating leg does not
    bias it."""
    lo, hi = max(0, i - half), min(len(t), i + half + 1)
    tt = t[lo:hi] - t[i]
    if len(tt) < 4:
        return x[i].copy()
    scale = max(float(np.max(np.abs(tt))), 1e-12)
    a = np.column_stack([np.ones_like(tt), tt / scale, (tt / scale) ** 2])
    coef, *_ = np.linalg.lstsq(a, x[lo:hi], rcond=None)
    return coef[0]


def _rest_positions(t: np.ndarray, x: np.ndarray, sigma: float) -> np.ndarray:
    """(3,) start positions: per leg the mean of the first samples before it moves (more
    than 5 sigma from its first-samples median), over at most REST_WINDOW_S."""
    out = np.empty(3)
    n_max = max(1, int(np.searchsorted(t, t[0] + REST_WINDOW_S)))
    for c in range(3):
        head = x[:n_max, c]
        ref = float(np.median(head[: min(len(head), 10)]))
        moved = np.nonzero(np.abs(head - ref) > 5.0 * sigma)[0]
        n = int(moved[0]) if moved.size else len(head)
        out[c] = float(np.mean(head[: max(1, n)]))
    return out


def _pressure_pair(log: RigLog, i: int) -> np.ndarray | None:
    if log.p_cap is None or log.p_rod is None:
        return None
    return np.stack([np.asarray(log.p_cap[i], dtype=float),
                     np.asarray(log.p_rod[i], dtype=float)])


def _open_loop_grid(log: RigLog, base: PlantParams, fast: bool = False) -> Solver:
    t = np.asarray(log.t, dtype=float)
    step = np.diff(t)
    dt = float(np.median(step))
    bad = np.nonzero(np.abs(step - dt) > 1e-6 * dt + 1e-9)[0]
    if bad.size:
        i = int(bad[0]) + 1
        where = log.where(i)
        raise ParameterError(
            f"log {log.name!r}: an open-loop replay needs evenly spaced samples (one per "
            f"control tick), but the step at {where} is {step[i - 1]:g} s against "
            f"{dt:g} s; resample the log, or replay it in closed loop")
    dt = float(round(dt, 12))
    if fast:
        return Solver.fast(dt)
    physics = Solver().physics_dt
    return Solver(control_period=dt, physics_dt=dt / max(1, math.ceil(dt / physics - 1e-9)))


def prepare_log(log: RigLog, settings: ReplaySettings, base: PlantParams) -> PreparedLog:
    """Map ``log`` onto the control grid of its replay and estimate its start state.

    Parameters
    ----------
    log
        A measured log.
    settings
        The replay.
    base
        The base plant (its stroke bounds the start positions).

    Returns
    -------
    PreparedLog

    Raises
    ------
    ParameterError
        A log without the columns its replay needs (commands for open loop, demands or
        a scenario for closed loop, pressures for a pressure channel), an unevenly sampled
        log in open loop, or a log whose times do not fall on the control grid.
    """
    t = np.asarray(log.t, dtype=float)
    x = np.ascontiguousarray(log.x, dtype=float)
    sigma = settings.position_sigma
    pressures: dict[str, np.ndarray] = {}
    for ch in settings.channels:
        if ch == "x":
            continue
        values = getattr(log, ch)
        if values is None:
            raise ParameterError(f"log {log.name!r} has no {ch} columns, which the residual "
                                 f"channel {ch!r} needs")
        pressures[ch] = np.ascontiguousarray(values, dtype=float)
    half_stroke = base.cylinder.half_stroke
    x0 = np.clip(_rest_positions(t, x, sigma), -half_stroke, half_stroke)
    p0 = _pressure_pair(log, 0)
    if settings.mode == "open-loop":
        if log.u is None:
            raise ParameterError(f"log {log.name!r} has no valve commands (u1..u3), which an "
                                 "open-loop replay needs; replay it in closed loop")
        solver = _open_loop_grid(log, base, settings.fast)
        n = len(t)
        ticks = np.arange(n)
        inputs = np.ascontiguousarray(log.u, dtype=float)
        seg = (max(1, round(settings.segment_s / solver.control_period))
               if settings.segment_s > 0 else n)
        starts = list(range(0, n, seg))
        segments = tuple((s, min(n, s + seg)) for s in starts)
        half = max(2, round(ANCHOR_WINDOW_S / solver.control_period))
        ax = np.empty((len(starts), 3))
        for j, s in enumerate(starts):
            ax[j] = x0 if s == 0 else np.clip(_local_position(t, x, s, half),
                                              -half_stroke, half_stroke)
        ap = (np.stack([_pressure_pair(log, s) for s in starts])
              if p0 is not None else None)
        record_every = 1
    else:
        solver = (Solver.fast(settings.control_period) if settings.fast
                  else Solver(control_period=settings.control_period))
        dt = solver.control_period
        ticks_f = (t - t[0]) / dt
        ticks = np.round(ticks_f).astype(np.int64)
        off = np.nonzero(np.abs(ticks_f - ticks) > 1e-3)[0]
        if off.size:
            i = int(off[0])
            raise ParameterError(
                f"log {log.name!r}: sample {i} at t = {t[i]:g} s is not on the "
                f"{dt:g} s control grid that starts at the log's first sample; give the "
                "control period of the rig's controller (control_period)")
        n_ticks = int(ticks[-1]) + 1
        every_tick = len(ticks) == n_ticks  # sampled at the control rate
        if settings.scenario is not None and not (every_tick and log.demand is not None):
            scen = scenarios.resolve(settings.scenario)
            dem = scen.sample(dt, radius=base.geometry.radius,
                              stroke_limit_m=base.cylinder.half_stroke).legs
            if dem.shape[0] < n_ticks:
                raise ParameterError(
                    f"scenario {scen.name!r} lasts {dem.shape[0] * dt:g} s, shorter than log "
                    f"{log.name!r} ({(n_ticks - 1) * dt:g} s)")
            inputs = np.ascontiguousarray(dem[:n_ticks])
        elif log.demand is not None:
            grid = np.arange(n_ticks) * dt + t[0]
            inputs = np.ascontiguousarray(np.column_stack(
                [np.interp(grid, t, np.asarray(log.demand)[:, c]) for c in range(3)]))
        else:
            raise ParameterError(f"log {log.name!r} has no demand columns (demand1_m.."
                                 "demand3_m), which a closed-loop replay needs; or give the "
                                 "scenario that ran (scenario)")
        segments = ((0, n_ticks),)
        ax = x0[None].copy()
        ap = p0[None] if p0 is not None else None
        record_every = int(np.gcd.reduce(ticks)) if len(ticks) > 1 else 1
        record_every = max(1, record_every)
    return PreparedLog(name=log.name, solver=solver, sample_ticks=ticks, inputs=inputs,
                       x=x, pressures=pressures, x0=x0, p0=p0, segments=segments,
                       anchor_x=ax, anchor_p=ap, record_every=record_every)


@dataclass(frozen=True)
class Traces:
    """Simulated channels of B candidates at a log's N samples.

    ``x`` (B, N, 3) m, ``p_cap`` and ``p_rod`` (B, N, 3) Pa abs, ``failed`` (B,) True where
    the candidate was infeasible or its replay left the state's bounds. A closed-loop
    replay also gives ``x_spread`` (B, N, 3) m^2: the variance of the positions between
    its noise streams (unbiased; None in open loop or with one stream).
    """

    x: np.ndarray
    p_cap: np.ndarray
    p_rod: np.ndarray
    failed: np.ndarray
    x_spread: np.ndarray | None = None


@dataclass(frozen=True)
class FitEvaluation:
    """Costs of B candidates: ``cost`` (B,) mean squared scaled residual (a failed
    candidate gets :attr:`FitProblem.penalty`), ``parts`` name -> (B,) RMS residual per
    log and channel (um for positions, kPa for pressures), ``failed`` (B,)."""

    cost: np.ndarray
    parts: dict[str, np.ndarray]
    failed: np.ndarray


def replay_plant(params: PlantParams, mode: str, control_period: float) -> PlantParams:
    """``params`` as the replay simulates it. Open loop: the sensors act on nothing, so they
    are read every tick without noise or quantisation. Closed loop: the sensor model stays
    as it is (one fixed noise stream, the same for every candidate): the controller's
    reaction to the noise dithers the valves, and a noise-free loop would stick where the
    rig slides -- fitting friction to the dither."""
    if mode != "open-loop":
        return params
    sensors = dataclasses.replace(params.sensors, position_noise=0.0,
                                  position_resolution=0.0, pressure_noise=0.0,
                                  pressure_resolution=0.0, position_rate=1.0 / control_period)
    return dataclasses.replace(params, sensors=sensors)


@dataclass(frozen=True, eq=False)
class FitProblem:
    """Logs, replay and parameter space: candidate z (B, P) -> residuals and costs.

    A pure function of its inputs (picklable, so Dask workers can evaluate it): the same z
    gives the same costs anywhere, for any number of threads.
    """

    space: ParameterSpace
    logs: tuple[PreparedLog, ...]
    settings: ReplaySettings
    threads: int | None = None
    _sizes: tuple[int, ...] = field(default=(), init=False, repr=False)

    @property
    def n_residuals(self) -> int:
        """M, the length of the residual vector of one candidate."""
        per = len(self.settings.channels) * 3
        return sum(log.n_samples * per for log in self.logs)

    def clusters(self) -> np.ndarray:
        """(M,) cluster label of each residual, in the layout of :meth:`residuals`: its log
        and its CLUSTER_BLOCK_S block of the log, or its segment where segments are longer.
        The restarts reset positions only, so errors carry from one short segment into the
        next: a cluster spans several."""
        out, offset = [], 0
        for log in self.logs:
            ticks = max(1, round(CLUSTER_BLOCK_S / log.solver.control_period))
            if len(log.segments) > 1:
                ticks = max(ticks, log.segments[0][1] - log.segments[0][0])
            labels = np.repeat(log.sample_ticks // ticks + offset, 3)
            out.extend(labels for _ in self.settings.channels)
            offset = int(labels.max()) + 1
        return np.concatenate(out)

    @property
    def penalty(self) -> float:
        """Cost of a failed candidate: above that of any replay within the stroke."""
        stroke = self.space.base.cylinder.stroke
        return 10.0 * (stroke / self.settings.position_sigma) ** 2

    def plants(self, z: np.ndarray) -> tuple[list[PlantParams | None], np.ndarray]:
        """The candidate plants of z (B, P) (None where infeasible) and (B,) infeasible."""
        values = self.space.values(np.atleast_2d(z))
        plants: list[PlantParams | None] = []
        for v in values:
            try:
                plants.append(self.space.apply(v))
            except ParameterError:
                plants.append(None)
        return plants, np.array([p is None for p in plants])

    def simulate(self, z: np.ndarray) -> list[Traces]:
        """Replay every log on the candidates z (B, P) in [-1, 1]; one Traces per log."""
        from pneuma_gym.parallel import numba_threads

        plants, infeasible = self.plants(z)
        with numba_threads(self.threads):
            return [self._replay(log, plants, infeasible) for log in self.logs]

    def _packed(self, log: PreparedLog, plants: Sequence[PlantParams | None],
                infeasible: np.ndarray) -> tuple[list[PackedPlant], np.ndarray, Solver]:
        """The candidates packed (the base plant in place of an infeasible one, flagged
        failed), and the solver the batch takes: the log's, or the finest step a stiff
        candidate needs (:func:`~pneuma_gym.plant.integrator.solver_for`), said once per
        log. A candidate no refinement can follow is flagged failed instead."""
        packed, failed = [], infeasible.copy()
        fallback = None
        for b, p in enumerate(plants):
            pk = None
            if p is not None:
                try:
                    pk = pack_for(replay_plant(p, self.settings.mode,
                                               log.solver.control_period), log.solver)
                except ParameterError:  # a plant the kernels cannot take
                    failed[b] = True
                if pk is not None and stiffness_factor(pk, log.solver).factor > MAX_REFINEMENT:
                    pk, failed[b] = None, True  # a plant no step can follow
            if pk is None:
                if fallback is None:
                    fallback = pack_for(replay_plant(self.space.base, self.settings.mode,
                                                     log.solver.control_period), log.solver)
                pk = fallback
            packed.append(pk)
        solver = solver_for(packed, log.solver, warn=False)
        if solver is not log.solver:
            warnings.warn(
                f"log {log.name!r}: candidate plants with a time scale shorter than "
                f"Solver.physics_dt = {log.solver.physics_dt:g} s can follow are replayed "
                "at a finer physics step (the whole batch of candidates, slower)",
                StepRefinedWarning, stacklevel=1)
        return packed, failed, solver

    def _start(self, log: PreparedLog, packed: list[PackedPlant]
               ) -> tuple[np.ndarray, np.ndarray]:
        b_n = len(packed)
        y = np.empty((b_n, plant_layout.N_STATE))
        mode = np.empty((b_n, 3), dtype=np.int64)
        start = InitialState(positions=tuple(float(v) for v in log.x0))
        for b, pk in enumerate(packed):
            y[b], mode[b] = initial_state(pk, start)
            if log.p0 is not None:
                for c in range(3):
                    base = c * plant_layout.N_CYL_STATE
                    y[b, base + plant_layout.S_P_CAP] = log.p0[0, c]
                    y[b, base + plant_layout.S_P_ROD] = log.p0[1, c]
        return y, mode

    def _replay(self, log: PreparedLog, plants: Sequence[PlantParams | None],
                infeasible: np.ndarray) -> Traces:
        packed, failed, solver = self._packed(log, plants, infeasible)
        b_n = len(packed)
        batch = stack_packed(packed)
        y, mode = self._start(log, packed)
        seeds = platform_seeds(0, b_n)
        stepping = solver.stepping
        n = log.n_samples
        out = np.zeros((b_n, n, 9))
        spread = None
        if self.settings.mode == "open-loop":
            impact = np.zeros((b_n, 3))
            fail_codes = np.full(b_n, -1, dtype=np.int64)
            half = np.array([pk.cyl[c, plant_layout.C_HALF_STROKE] for pk in packed
                             for c in range(3)]).reshape(b_n, 3)
            for j, (s0, s1) in enumerate(log.segments):
                if j > 0:
                    _restart(y, mode, log.anchor_x[j],
                             None if log.anchor_p is None else log.anchor_p[j], half)
                u = kernel_array(np.broadcast_to(log.inputs[s0:s1], (b_n, s1 - s0, 3)))
                records = np.zeros((b_n, s1 - s0, plant_layout.N_REC))
                _run_batch(u, batch, stepping, seeds, y, mode, impact, 1, records,
                           fail_codes)
                failed |= fail_codes >= 0
                fail_codes[:] = -1
                out[:, s0:s1] = records[:, :, :9]
        else:
            settings = self.settings
            gains = settings.gains
            assert gains is not None  # ReplaySettings checked it
            k = settings.noise_streams
            batch_k = PlantBatch(*(np.ascontiguousarray(np.repeat(a, k, axis=0))
                                   for a in batch))
            configs = np.ascontiguousarray(np.repeat(
                pack_controllers(gains.gain_layout, np.array([gains.values]),
                                 settings.options, log.solver.control_period), b_n * k,
                axis=0))
            states = new_loop_state(np.repeat(y, k, axis=0), np.repeat(mode, k, axis=0))
            fail_codes = np.full(b_n * k, -1, dtype=np.int64)
            every = log.record_every
            records = np.zeros((b_n * k, (log.n_ticks + every - 1) // every, N_REC_CL))
            closed_loop_batch_recorded(kernel_array(log.inputs), configs, batch_k, stepping,
                                       states, np.tile(platform_seeds(0, k), b_n), every,
                                       records, fail_codes)
            failed |= (fail_codes >= 0).reshape(b_n, k).any(axis=1)
            picked = records[:, log.sample_ticks // every, :9].reshape(b_n, k, n, 9)
            out[:] = picked.mean(axis=1)
            if k > 1:
                spread = picked[:, :, :, plant_layout.R_X:plant_layout.R_X + 3].var(
                    axis=1, ddof=1)
        return Traces(x=out[:, :, plant_layout.R_X:plant_layout.R_X + 3],
                      p_cap=out[:, :, plant_layout.R_P_CAP:plant_layout.R_P_CAP + 3],
                      p_rod=out[:, :, plant_layout.R_P_ROD:plant_layout.R_P_ROD + 3],
                      failed=failed, x_spread=spread)

    def residuals(self, z: np.ndarray, traces: list[Traces] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Scaled residuals (B, M) (simulated - measured, over noise level) of the
        candidates z (B, P) and (B,) failed."""
        traces = traces if traces is not None else self.simulate(z)
        parts, failed = [], np.zeros(len(traces[0].failed), dtype=bool)
        for log, tr in zip(self.logs, traces, strict=True):
            failed |= tr.failed
            for ch in self.settings.channels:
                if ch == "x":
                    r = (tr.x - log.x[None]) / self.settings.position_sigma
                else:
                    r = (getattr(tr, ch) - log.pressures[ch][None]) / \
                        self.settings.pressure_sigma
                parts.append(r.reshape(r.shape[0], -1))
        res = np.concatenate(parts, axis=1)
        return np.where(np.isfinite(res), res, self.penalty), failed

    def plant_costs(self, plants: Sequence[PlantParams | None], chunk: int = 32
                    ) -> np.ndarray:
        """Costs (B,) of whole plants replayed on the logs, in batches of ``chunk``
        (None, or a plant whose replay fails, costs :attr:`penalty`): plants that differ
        in parameters outside the fit's space, such as the probes of the parameters not
        fitted."""
        from pneuma_gym.parallel import numba_threads

        out = []
        for lo in range(0, len(plants), chunk):
            part = list(plants[lo:lo + chunk])
            infeasible = np.array([pl is None for pl in part])
            with numba_threads(self.threads):
                traces = [self._replay(log, part, infeasible) for log in self.logs]
            res, failed = self.residuals(np.empty((len(part), 0)), traces)
            out.append(np.where(failed, self.penalty, np.mean(res * res, axis=1)))
        return np.concatenate(out) if out else np.empty(0)

    def evaluate(self, z: np.ndarray) -> FitEvaluation:
        """Costs and RMS parts of the candidates z (B, P)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        traces = self.simulate(z)
        res, failed = self.residuals(z, traces)
        cost = np.where(failed, self.penalty, np.mean(res * res, axis=1))
        return FitEvaluation(cost=cost, parts=self.rms_parts(traces), failed=failed)

    def noise_floor(self, z: np.ndarray) -> float:
        """The RMS scaled residual that the plant z (P,) leaves on logs it made itself, if
        it is right: 1 (the sensor noise) in open loop. In closed loop the rig's log is
        one noise stream's trajectory plus the sensor's noise, and the replay the mean
        of ``noise_streams`` streams: with s^2 the variance of the positions between the
        replay's streams (scaled by the position noise level, averaged over the
        residuals; pressure residuals count as 0), a right model leaves
        sqrt(1 + (1 + 1/k) s^2) -- the loop's own noise, which no replay repeats."""
        k = self.settings.noise_streams
        if self.settings.mode != "closed-loop" or k < 2:
            return 1.0
        traces = self.simulate(np.atleast_2d(z))
        total = sum(float(np.sum(tr.x_spread[0])) for tr in traces
                    if tr.x_spread is not None)
        s2 = total / self.settings.position_sigma**2 / self.n_residuals
        return float(np.sqrt(1.0 + (1.0 + 1.0 / k) * s2))

    def rms_parts(self, traces: list[Traces]) -> dict[str, np.ndarray]:
        """RMS residual per log and channel, name -> (B,): ``rms_x_um[<log>]`` in um,
        ``rms_p_cap_kpa[<log>]`` in kPa."""
        parts: dict[str, np.ndarray] = {}
        for log, tr in zip(self.logs, traces, strict=True):
            for ch in self.settings.channels:
                if ch == "x":
                    e = (tr.x - log.x[None]) * 1e6
                    key = f"rms_x_um[{log.name}]"
                else:
                    e = (getattr(tr, ch) - log.pressures[ch][None]) * 1e-3
                    key = f"rms_{ch}_kpa[{log.name}]"
                parts[key] = np.sqrt(np.mean(e * e, axis=(1, 2)))
        return parts


def _restart(y: np.ndarray, mode: np.ndarray, x: np.ndarray, p: np.ndarray | None,
             half_stroke: np.ndarray) -> None:
    """Move every platform's legs to the measured positions ``x`` (3,) m of a segment
    start (and set the logged pressures ``p`` (2, 3) Pa, if any), keeping the simulated
    velocities and contact modes: a leg resting on a stop stays there, and a leg moved
    onto a stop is put on it at rest."""
    for c in range(3):
        base = c * plant_layout.N_CYL_STATE
        if p is not None:
            y[:, base + plant_layout.S_P_CAP] = p[0, c]
            y[:, base + plant_layout.S_P_ROD] = p[1, c]
        hs = half_stroke[:, c]
        on_stop = (mode[:, c] == plant_layout.MODE_UPPER_STOP) | \
            (mode[:, c] == plant_layout.MODE_LOWER_STOP)
        free = ~on_stop
        y[free, base + plant_layout.S_X] = np.clip(x[c], -hs[free], hs[free])
        upper, lower = free & (x[c] >= hs), free & (x[c] <= -hs)
        mode[upper, c] = plant_layout.MODE_UPPER_STOP
        mode[lower, c] = plant_layout.MODE_LOWER_STOP
        y[upper | lower, base + plant_layout.S_V] = 0.0
