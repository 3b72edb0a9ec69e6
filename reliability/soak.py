"""Soak test of the native vector env: many steps with autoresets, flat memory, same seed ->
same run.

    python reliability/soak.py --steps 1000000 --num-envs 64        # the soak of issue 13
    python reliability/soak.py --steps 50000 --check-repeat         # run twice, compare
    python reliability/soak.py --steps 1000000 --json runs/soak-a.json
    python reliability/soak.py --steps 1000000 --compare runs/soak-a.json   # another process

**Steps** are *env* steps (transitions): ``--steps 1000000 --num-envs 64`` makes ``ceil(10^6
/ 64)`` = 15 625 calls of the vector env's ``step``. (10^6 *vector* steps, 6.4 x 10^7
transitions, take ~42 min per run on 2 quiet cores (25 400 env steps/s measured there over
10^6) and took 71 min on the shared machine of docs/reliability.md; ``--steps 64000000``
runs them.) The env is the most-used configuration: the native vector env of
``PneumaGym/GainScheduling-v0`` as ``agents/hyperparams/ppo.yml`` trains it
(``suite="train-v0"``: every episode one of the suite's 8 cases, 100-160 decisions, so each
sub-env is autoreset every few hundred steps; ``preview_intervals=4``). Actions are uniform
in the action box, from ``numpy.random.default_rng([seed, ACTION_STREAM])`` (a stream apart
from the sub-envs' generators, which ``reset(seed=seed)`` seeds with ``seed + i``).

**Memory.** At ``--checkpoints`` evenly spaced steps the script collects garbage
(``gc.collect()``: cyclic garbage waiting for the collector is no leak) and reads the
anonymous resident memory ("RSS" below: ``RssAnon`` of ``/proc/self/status``, heap and
arrays; file-backed pages, which the kernel may reclaim mid-run, are left out;
:func:`rss_bytes`) and ``sys.getallocatedblocks()`` (Python memory blocks alive); the peak
is ``resource.getrusage``'s ``ru_maxrss`` (all resident pages). The first ``--warmup``
fraction of the run (the suite's episodes cached, numba's dispatch, the allocator's arenas)
is not judged; over the rest, a least-squares line through the checkpoints gives the slope
(bytes per 10^5 env steps) and the fitted growth (slope x the span after warm-up).
Python-level growth is measured with :mod:`tracemalloc` in a window at the end of every
checkpoint interval after warm-up (a quarter of it at most; tracing the whole run would slow
it by a third): the bytes the window allocated that are still alive at its end, counted from
a reading after its first fifth, per env step; the median over the windows times the env
steps after warm-up is the Python-level growth. (Each start and stop of tracemalloc leaves
a few KiB on the heap -- 56 KiB after 11 windows in a probe, none without -- so the windows,
one per checkpoint interval, add a bounded ~0.3 MiB to the RSS growth, whatever the run's
length; ``--trace-window 0`` runs without them.) The run fails (exit status 1) when a growth
exceeds its limit (:class:`Limits`; defaults: RSS 16 MiB, tracemalloc 4 MiB, 20 000 blocks,
each over the whole run after warm-up), or on an anomaly (:data:`ANOMALIES`: a non-finite
observation or reward, an observation outside the space, an autoreset out of turn).
:func:`check_memory` is the judge, a pure function of the readings.

**Reproducibility.** A rolling BLAKE2b hash over the reset observations and every step's
observations, rewards, terminations and truncations (their bytes, in order); its digest at
every checkpoint is kept, so two runs are compared checkpoint by checkpoint and the first
interval that differs is named (:func:`compare_runs`). ``--check-repeat`` runs twice in
the process; ``--compare F`` compares with the ``--json`` result of an earlier run
(another process, another ``PYTHONHASHSEED``).

**Autoresets.** Counted from the vector info: the rows a step reset (Gymnasium's NEXT_STEP
autoreset mode) are those without a ``cost`` entry (every PneumaGym step reports its cost,
a reset only its ``scenario``), and they must be exactly the rows whose episode ended at the
step before.

Exit status: 0 all checks held, 1 a check failed (memory growth, an anomaly, a hash
mismatch), 2 bad command-line input (no traceback, nothing written).
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import itertools
import json
import math
import os
import resource
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

# numba's OpenMP threads must not spin between steps on a shared machine (as in agents/;
# libgomp reads this when it loads, so before the first parallel kernel)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# isort: split
import gymnasium as gym
import numpy as np

import pneuma_gym  # noqa: F401  (registers the environments)
from pneuma_gym.envs.registration import ENV_IDS
from pneuma_gym.parallel import numba_threads

DEFAULT_ENV = "PneumaGym/GainScheduling-v0"
#: The env arguments of each id: those ``agents/hyperparams/ppo.yml`` trains with (a
#: benchmark suite's cases, so episodes vary in plant, scenario and length).
ENV_KWARGS: dict[str, dict[str, Any]] = {
    "PneumaGym/GainTuning-v0": {"suite": "train-v0"},
    "PneumaGym/GainScheduling-v0": {"suite": "train-v0", "preview_intervals": 4,
                                    "action_rate_penalty": 0.0},
    "PneumaGym/ValveControl-v0": {"suite": "train-v0", "mode": "residual",
                                  "base_controller": "cooperative", "preview_intervals": 4,
                                  "action_rate_penalty": 0.0},
}
#: the second word of the actions' seed, so they never share a stream with a sub-env
ACTION_STREAM = 0x50A4
MiB = 2**20
#: the checkpoints per run (``--checkpoints``), and the fewest vector steps between two
CHECKPOINTS = 50
MIN_INTERVAL = 20
#: the vector steps of a tracemalloc window, at most (a quarter of a checkpoint interval
#: at most)
TRACE_WINDOW = 200
#: slopes are in bytes per this many env steps
SLOPE_UNIT = 100_000
#: what a run counts as anomalies (each a failure): steps with a non-finite observation,
#: with one outside the observation space, with a non-finite reward, and steps whose
#: autoresets were not the episode ends of the step before
ANOMALIES = ("nonfinite_obs", "obs_outside_space", "nonfinite_reward", "autoreset_mismatch")


@dataclass(frozen=True)
class Limits:
    """What "memory stays flat" means: the growth allowed after the warm-up, over the
    whole rest of the run.

    Attributes
    ----------
    warmup_fraction : float
        In [0, 0.9]: the first this fraction of the run is not judged.
    max_rss_growth : float
        Bytes: the fitted RSS growth (least-squares slope x the span after warm-up).
    max_py_growth : float
        Bytes: the median tracemalloc rate (bytes allocated and kept per step) x the
        steps after warm-up.
    max_blocks_growth : float
        Python memory blocks: the fitted growth of ``sys.getallocatedblocks()``.
    """

    warmup_fraction: float = 0.1
    max_rss_growth: float = 16 * MiB
    max_py_growth: float = 4 * MiB
    max_blocks_growth: float = 20_000

    def __post_init__(self) -> None:
        if not (isinstance(self.warmup_fraction, (int, float))
                and 0.0 <= self.warmup_fraction <= 0.9):
            raise ValueError(f"warmup_fraction = {self.warmup_fraction!r} must be in [0, 0.9]")
        for name in ("max_rss_growth", "max_py_growth", "max_blocks_growth"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} = {value!r} must be a finite number >= 0")


@dataclass
class Checkpoint:
    """The state of a run after ``step`` env steps.

    Attributes
    ----------
    step : int
        Env steps done (vector steps x num_envs).
    rss : int
        Anonymous resident memory, bytes (:func:`rss_bytes`).
    blocks : int
        ``sys.getallocatedblocks()``.
    digest : str
        Hex digest of the rolling hash up to this step.
    """

    step: int
    rss: int
    blocks: int
    digest: str


@dataclass
class TraceWindow:
    """A tracemalloc window: env steps ``start`` .. ``end`` (read from ``read_at`` on).

    Attributes
    ----------
    start, read_at, end : int
        Env steps: tracing on, first reading, last reading (and tracing off); a full
        garbage collection before each reading.
    bytes_per_step : float
        (traced bytes at ``end`` - at ``read_at``) / (``end`` - ``read_at``): bytes
        allocated and kept per env step.
    """

    start: int
    read_at: int
    end: int
    bytes_per_step: float


@dataclass
class MemoryReport:
    """The memory figures of a run, judged against :class:`Limits`.

    Attributes
    ----------
    warmup_step : int
        Checkpoints from this env step on are judged.
    rss_warmup, rss_end : int
        Anonymous RSS at the first judged checkpoint and at the end, bytes.
    rss_peak : int
        The process's peak RSS (all resident pages), bytes.
    rss_slope : float
        Least-squares slope of RSS after warm-up, bytes per :data:`SLOPE_UNIT` env steps.
    rss_growth : float
        ``rss_slope`` x the span after warm-up, bytes.
    blocks_slope, blocks_growth : float
        The same for ``sys.getallocatedblocks()`` (blocks).
    py_bytes_per_step : float or None
        Median tracemalloc rate over the windows (None: no window).
    py_growth : float or None
        ``py_bytes_per_step`` x the env steps after warm-up, bytes.
    failures : list of str
        One sentence per limit exceeded (empty: memory stayed flat).
    """

    warmup_step: int
    rss_warmup: int
    rss_end: int
    rss_peak: int
    rss_slope: float
    rss_growth: float
    blocks_slope: float
    blocks_growth: float
    py_bytes_per_step: float | None
    py_growth: float | None
    failures: list[str] = field(default_factory=list)


@dataclass
class SoakResult:
    """Everything a soak run measured.

    Attributes
    ----------
    env_id, num_envs, vector_steps, env_steps, seed, env_kwargs
        What ran (``env_steps = vector_steps * num_envs``).
    wall_s : float
        Wall time of the steps (env construction and reset excluded), s.
    checkpoint_s : float
        The part of ``wall_s`` spent at checkpoints (garbage collections, readings).
    env_steps_per_s : float
        ``env_steps / (wall_s - checkpoint_s)``.
    episodes_ended, terminations, truncations : int
        Episode ends over all sub-envs (a termination is a failure, a truncation the end
        of the scenario).
    autoresets : int
        Sub-env resets the vector env made by itself (rows without ``cost`` in the info).
    anomalies : dict of str to int
        The steps of each of :data:`ANOMALIES`.
    digest : str
        The rolling hash of the whole run.
    checkpoints : list of Checkpoint
    windows : list of TraceWindow
    memory : MemoryReport
    """

    env_id: str
    num_envs: int
    vector_steps: int
    env_steps: int
    seed: int
    env_kwargs: dict[str, Any]
    wall_s: float
    checkpoint_s: float
    env_steps_per_s: float
    episodes_ended: int
    terminations: int
    truncations: int
    autoresets: int
    anomalies: dict[str, int]
    digest: str
    checkpoints: list[Checkpoint]
    windows: list[TraceWindow]
    memory: MemoryReport

    @property
    def failures(self) -> list[str]:
        """Every check that failed: memory growth and anomalies."""
        out = list(self.memory.failures)
        out += [f"{name}: {count}" for name, count in self.anomalies.items() if count]
        return out

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict of the result."""
        return asdict(self)


# --- measurements ---------------------------------------------------------------------
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def rss_bytes() -> int:
    """The anonymous resident memory of this process, bytes.

    ``RssAnon`` of ``/proc/self/status``: heap, arrays, anonymous maps -- what a leak
    grows. File-backed pages (the shared libraries, numba's cached kernels) are left out:
    the kernel may drop them while the process runs (DAMON-based reclaim on the machine
    of docs/reliability.md took the total RSS from 257 to 111 MiB mid-run). Without
    ``RssAnon``, the total RSS (``/proc/self/statm``); without ``/proc``, the peak
    (``resource.getrusage``).
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("RssAnon:"):
                    return int(line.split()[1]) * 1024  # kB
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        return peak_rss_bytes()


def peak_rss_bytes() -> int:
    """The peak resident set size of this process, bytes (``ru_maxrss``, KiB on Linux)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if sys.platform == "darwin" else int(peak) * 1024


def fitted_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of ``y`` over ``x`` (0 for fewer than two points)."""
    if len(x) < 2:
        return 0.0
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    xc = xa - xa.mean()
    denom = float(xc @ xc)
    return float(xc @ (ya - ya.mean()) / denom) if denom > 0 else 0.0


def check_memory(checkpoints: Sequence[Checkpoint], windows: Sequence[TraceWindow],
                 steps: int, limits: Limits, rss_peak: int | None = None) -> MemoryReport:
    """Judge a run's memory: the growth after the warm-up against ``limits``.

    Parameters
    ----------
    checkpoints : sequence of Checkpoint
        In step order, the first at step 0.
    windows : sequence of TraceWindow
        The tracemalloc windows (those starting before the warm-up's end are ignored).
    steps : int
        Env steps of the run.
    limits : Limits
    rss_peak : int or None
        The process's peak RSS, bytes (None: the largest checkpoint).

    Returns
    -------
    MemoryReport
        ``failures`` names each limit exceeded, with the figure and the limit.

    Raises
    ------
    ValueError
        No checkpoint.
    """
    if not checkpoints:
        raise ValueError("check_memory needs at least one checkpoint")
    warm = math.ceil(limits.warmup_fraction * steps)
    judged = [c for c in checkpoints if c.step >= warm] or [checkpoints[-1]]
    warm = judged[0].step
    span = judged[-1].step - warm
    xs = [c.step / SLOPE_UNIT for c in judged]
    rss_slope = fitted_slope(xs, [c.rss for c in judged])
    blocks_slope = fitted_slope(xs, [c.blocks for c in judged])
    rss_growth = rss_slope * span / SLOPE_UNIT
    blocks_growth = blocks_slope * span / SLOPE_UNIT
    rates = [w.bytes_per_step for w in windows if w.start >= warm]
    py_rate = statistics.median(rates) if rates else None
    py_growth = None if py_rate is None else py_rate * span
    failures = []
    if rss_growth > limits.max_rss_growth:
        failures.append(f"RSS grew {rss_growth / MiB:.1f} MiB after warm-up "
                        f"({rss_slope:.0f} bytes per {SLOPE_UNIT} steps), "
                        f"limit {limits.max_rss_growth / MiB:.1f} MiB")
    if blocks_growth > limits.max_blocks_growth:
        failures.append(f"Python blocks grew by {blocks_growth:.0f} after warm-up, "
                        f"limit {limits.max_blocks_growth:.0f}")
    if py_growth is not None and py_growth > limits.max_py_growth:
        failures.append(f"tracemalloc: {py_rate:.1f} bytes kept per step, "
                        f"{py_growth / MiB:.1f} MiB after warm-up, "
                        f"limit {limits.max_py_growth / MiB:.1f} MiB")
    peak = max(c.rss for c in checkpoints) if rss_peak is None else rss_peak
    return MemoryReport(warmup_step=warm, rss_warmup=judged[0].rss,
                        rss_end=checkpoints[-1].rss, rss_peak=peak,
                        rss_slope=rss_slope, rss_growth=rss_growth,
                        blocks_slope=blocks_slope, blocks_growth=blocks_growth,
                        py_bytes_per_step=py_rate, py_growth=py_growth, failures=failures)


# --- the run --------------------------------------------------------------------------
def make_env(env_id: str, num_envs: int) -> gym.vector.VectorEnv:
    """The native vector env of ``env_id`` with its :data:`ENV_KWARGS`.

    Raises
    ------
    ValueError
        An unknown env id (naming the valid ones) or ``num_envs`` < 1.
    """
    if env_id not in ENV_KWARGS:
        raise ValueError(f"env {env_id!r} is not one of {', '.join(ENV_IDS)}")
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **ENV_KWARGS[env_id])


def checkpoint_steps(vector_steps: int, n: int) -> list[int]:
    """The vector steps (0 .. ``vector_steps``, increasing, no repeats) of ``n`` + 1
    evenly spaced checkpoints."""
    return sorted({round(k * vector_steps / n) for k in range(n + 1)})


def _whole(name: str, value: object, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} = {value!r} must be a whole number >= {lo}")
    return int(value)


def run_soak(env_steps: int, num_envs: int = 64, env_id: str = DEFAULT_ENV, seed: int = 0,
             limits: Limits | None = None, checkpoints: int = CHECKPOINTS,
             trace_window: int = TRACE_WINDOW, threads: int | None = None,
             progress: bool = False) -> SoakResult:
    """Step the native vector env with seeded random actions for ``env_steps`` env steps.

    Parameters
    ----------
    env_steps : int
        Env transitions, >= 1: ``ceil(env_steps / num_envs)`` vector steps.
    num_envs : int
        Sub-environments, >= 1.
    env_id : str
        One of :data:`~pneuma_gym.envs.registration.ENV_IDS`.
    seed : int
        >= 0: ``reset(seed=seed)`` and the first word of the actions' seed.
    limits : Limits or None
        The memory limits (None: the defaults).
    checkpoints : int
        Checkpoints after the one at step 0, >= 1 (fewer if they would come closer than
        :data:`MIN_INTERVAL` vector steps; at least one, at the end).
    trace_window : int
        Vector steps of each tracemalloc window, at most (0: none); at most a quarter of
        a checkpoint interval, and none shorter than 5 steps.
    threads : int or None
        numba worker threads (None: numba's default, the cores).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    SoakResult

    Raises
    ------
    ValueError
        A bad argument, naming it and its valid range.
    """
    env_steps = _whole("env_steps", env_steps, 1)
    num_envs = _whole("num_envs", num_envs, 1)
    checkpoints = _whole("checkpoints", checkpoints, 1)
    trace_window = _whole("trace_window", trace_window, 0)
    seed = _whole("seed", seed, 0)
    if threads is not None:
        threads = _whole("threads", threads, 1)
    limits = Limits() if limits is None else limits
    vector_steps = -(-env_steps // num_envs)
    env = make_env(env_id, num_envs)
    try:
        with numba_threads(threads):
            return _run(env, env_id, vector_steps, num_envs, seed, limits,
                        checkpoint_steps(vector_steps, max(1, min(
                            checkpoints, vector_steps // MIN_INTERVAL))),
                        trace_window, progress)
    finally:
        env.close()


def _run(env: gym.vector.VectorEnv, env_id: str, vector_steps: int, num_envs: int,
         seed: int, limits: Limits, marks: list[int], trace_window: int,
         progress: bool) -> SoakResult:
    from tqdm import tqdm

    n = num_envs
    space, a_space = env.single_observation_space, env.single_action_space
    lo, hi = space.low, space.high
    a_shape = (n, *a_space.shape)
    rng = np.random.default_rng([seed, ACTION_STREAM])
    h = hashlib.blake2b(digest_size=16)
    obs, _ = env.reset(seed=seed)
    h.update(np.ascontiguousarray(obs))
    anomalies = dict.fromkeys(ANOMALIES, 0)
    _check_obs(obs, lo, hi, anomalies)
    # the tracemalloc window at the end of each judged checkpoint interval:
    # vector step -> "start" (tracing on) or "read" (the first reading)
    warm = math.ceil(limits.warmup_fraction * vector_steps)
    events: dict[int, str] = {}
    for a, b in itertools.pairwise(marks):
        w = min(trace_window, (b - a) // 4)
        if w >= 5 and b - w >= warm:
            events[b - w], events[b - w + w // 5] = "start", "read"
    traced_before = tracemalloc.is_tracing()  # e.g. PYTHONTRACEMALLOC: leave it on
    # the readings go into arrays allocated up front, so that recording them makes no
    # Python objects that the blocks count would see grow
    cp = np.zeros((len(marks), 3), dtype=np.int64)  # env step, RSS, blocks
    cp_digest = np.zeros((len(marks), h.digest_size), dtype=np.uint8)
    win = np.zeros((len(marks), 4))  # start, read, end (env steps), bytes per env step
    n_cp, n_win = 1, 0
    gc.collect()
    cp[0] = 0, rss_bytes(), sys.getallocatedblocks()
    cp_digest[0] = np.frombuffer(h.digest(), dtype=np.uint8)
    mark_set = set(marks[1:])
    ended = terms = truncs = resets = 0
    prev_done = np.zeros(n, dtype=bool)
    all_reset = np.ones(n, dtype=bool)
    window_start = read_at = first_read = 0
    bookkeeping = 0.0
    bar = tqdm(total=vector_steps * n, unit="env step", unit_scale=True,
               disable=not progress, mininterval=1.0, smoothing=0.05)
    t0 = time.perf_counter()
    for k in range(1, vector_steps + 1):
        actions = rng.uniform(a_space.low, a_space.high, a_shape).astype(a_space.dtype)
        obs, rew, term, trunc, info = env.step(actions)
        # the arrays' bytes, read in place (no copy per step)
        for part in (obs, rew.astype(np.float64, copy=False), term, trunc):
            h.update(np.ascontiguousarray(part))
        stepped = info.get("_cost")  # absent when every row was reset
        reset_mask = all_reset if stepped is None else ~stepped
        if not np.array_equal(reset_mask, prev_done):
            anomalies["autoreset_mismatch"] += 1
        resets += int(reset_mask.sum())
        prev_done = term | trunc
        ended += int(prev_done.sum())
        terms += int(term.sum())
        truncs += int(trunc.sum())
        _check_obs(obs, lo, hi, anomalies)
        if not np.isfinite(rew).all():
            anomalies["nonfinite_reward"] += 1
        event = events.get(k)
        if event is not None or k in mark_set:
            tb = time.perf_counter()
            # the step's outputs die before a reading, so that every reading sees the env's
            # state alone (GainTuning-v0's info differs in size between a step and a reset)
            obs = rew = term = trunc = info = stepped = reset_mask = actions = None
            if event == "start":
                window_start = k
                if not traced_before:
                    tracemalloc.start()
            elif event == "read":
                gc.collect()  # cyclic garbage waiting for the collector is not a leak
                read_at, first_read = k, tracemalloc.get_traced_memory()[0]
            if k in mark_set:
                gc.collect()
                if read_at:
                    kept = tracemalloc.get_traced_memory()[0] - first_read
                    win[n_win] = (window_start * n, read_at * n, k * n,
                                  kept / ((k - read_at) * n))
                    n_win += 1
                    if not traced_before:
                        tracemalloc.stop()
                    read_at = 0
                cp[n_cp] = k * n, rss_bytes(), sys.getallocatedblocks()
                cp_digest[n_cp] = np.frombuffer(h.digest(), dtype=np.uint8)
                bar.update(k * n - bar.n)
                bar.set_postfix(rss=f"{cp[n_cp, 1] / MiB:.0f}MiB", resets=resets,
                                refresh=False)
                n_cp += 1
            bookkeeping += time.perf_counter() - tb
    wall = time.perf_counter() - t0
    bar.close()
    cps = [Checkpoint(int(step), int(rss), int(blocks), d.tobytes().hex())
           for (step, rss, blocks), d in zip(cp[:n_cp], cp_digest[:n_cp], strict=True)]
    windows = [TraceWindow(int(a), int(r), int(e), float(rate))
               for a, r, e, rate in win[:n_win]]
    # the kernel updates the high-water mark lazily: a checkpoint may have read more
    peak = max(peak_rss_bytes(), max(c.rss for c in cps))  # (anonymous <= total)
    memory = check_memory(cps, windows, vector_steps * n, limits, peak)
    stepping = wall - bookkeeping
    return SoakResult(env_id=env_id, num_envs=n, vector_steps=vector_steps,
                      env_steps=vector_steps * n, seed=seed,
                      env_kwargs=dict(ENV_KWARGS[env_id]), wall_s=wall,
                      checkpoint_s=bookkeeping,
                      env_steps_per_s=vector_steps * n / stepping if stepping > 0 else 0.0,
                      episodes_ended=ended, terminations=terms, truncations=truncs,
                      autoresets=resets, anomalies=anomalies, digest=h.hexdigest(),
                      checkpoints=cps, windows=windows, memory=memory)


def _check_obs(obs: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               anomalies: dict[str, int]) -> None:
    if not np.isfinite(obs).all():
        anomalies["nonfinite_obs"] += 1
    elif ((obs < lo) | (obs > hi)).any():
        anomalies["obs_outside_space"] += 1


# --- comparing runs -------------------------------------------------------------------
def compare_runs(a: dict[str, Any], b: dict[str, Any]) -> str | None:
    """Why two runs' results (:meth:`SoakResult.to_json` dicts) differ, or None.

    Compares what ran (env, num_envs, env steps, seed, env arguments), then the digests
    checkpoint by checkpoint, naming the first interval whose digest differs.
    """
    for key in ("env_id", "num_envs", "env_steps", "seed", "env_kwargs"):
        if a[key] != b[key]:
            return f"the runs differ in {key}: {a[key]!r} vs {b[key]!r}; not comparable"
    prev = 0
    for ca, cb in zip(a["checkpoints"], b["checkpoints"], strict=False):
        if ca["step"] != cb["step"]:
            return f"checkpoints at different steps ({ca['step']} vs {cb['step']})"
        if ca["digest"] != cb["digest"]:
            return (f"the runs diverge between env steps {prev} and {ca['step']} "
                    f"(digest {ca['digest']} vs {cb['digest']})")
        prev = ca["step"]
    if a["digest"] != b["digest"]:
        return f"final digests differ: {a['digest']} vs {b['digest']}"
    return None


# --- command line ---------------------------------------------------------------------
def _number(kind: type, lo: float, hi: float = math.inf) -> Callable[[str], Any]:
    """An argparse type: ``kind`` (int or float) of the text, finite and in [lo, hi]."""
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            what = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            bound = f">= {lo:g}" if hi == math.inf else f"in [{lo:g}, {hi:g}]"
            finite = "" if math.isfinite(value) else "a finite number "
            raise argparse.ArgumentTypeError(f"{value} must be {finite}{bound}")
        return value
    return parse


_positive_int = _number(int, 1)
_seed = _number(int, 0)
_fraction = _number(float, 0.0, 0.9)
_mib = _number(float, 0.0)


def build_parser() -> argparse.ArgumentParser:
    """The command line of the soak test."""
    p = argparse.ArgumentParser(
        prog="python reliability/soak.py",
        description="Soak test: step the native vector env many times with seeded random "
                    "actions and autoresets; check that memory stays flat and that the "
                    "run's hash is reproducible. Exit status 0: all checks held; 1: a "
                    "check failed; 2: bad input.")
    p.add_argument("--steps", type=_positive_int, default=1_000_000,
                   help="env steps (transitions; default 1000000), run as "
                        "ceil(steps / num-envs) vector steps")
    p.add_argument("--num-envs", type=_positive_int, default=64,
                   help="sub-environments (default 64)")
    p.add_argument("--env", default=DEFAULT_ENV, choices=ENV_IDS,
                   help=f"env id (default {DEFAULT_ENV}), with the arguments "
                        "agents/hyperparams/ppo.yml trains it with")
    p.add_argument("--seed", type=_seed, default=0, help="seed, >= 0 (default 0)")
    p.add_argument("--checkpoints", type=_positive_int, default=CHECKPOINTS,
                   help=f"memory and hash checkpoints (default {CHECKPOINTS})")
    p.add_argument("--warmup", type=_fraction, default=Limits.warmup_fraction,
                   help="fraction of the run not judged, in [0, 0.9] (default 0.1)")
    p.add_argument("--max-rss-growth-mib", type=_mib, default=Limits.max_rss_growth / MiB,
                   help="fitted RSS growth allowed after warm-up, MiB (default 16)")
    p.add_argument("--max-py-growth-mib", type=_mib, default=Limits.max_py_growth / MiB,
                   help="tracemalloc growth allowed after warm-up, MiB (default 4)")
    p.add_argument("--trace-window", type=_seed, default=TRACE_WINDOW, metavar="N",
                   help=f"vector steps of each tracemalloc window, at most (default "
                        f"{TRACE_WINDOW}; 0: no tracemalloc)")
    p.add_argument("--threads", type=_positive_int, default=None,
                   help="numba worker threads (default: one per core)")
    p.add_argument("--json", type=Path, metavar="F",
                   help="write the result as JSON to F (a new file; never overwritten)")
    p.add_argument("--check-repeat", action="store_true",
                   help="run twice in this process; fail unless the hashes agree")
    p.add_argument("--compare", type=Path, metavar="F",
                   help="the JSON of an earlier run with the same settings (--json); fail "
                        "unless this run's hashes agree with it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def summary(res: SoakResult) -> str:
    """Readable lines of a result's figures."""
    m = res.memory
    py = ("-" if m.py_bytes_per_step is None or m.py_growth is None
          else f"{m.py_bytes_per_step:.3f} bytes kept per env step "
               f"({m.py_growth / MiB:.2f} MiB after warm-up)")
    lines = [
        f"{res.env_id} x {res.num_envs} {res.env_kwargs}, seed {res.seed}: "
        f"{res.vector_steps} vector steps = {res.env_steps} env steps",
        f"wall {res.wall_s:.1f} s ({res.checkpoint_s:.1f} s at checkpoints), "
        f"{res.env_steps_per_s:.0f} env steps/s",
        f"episodes ended {res.episodes_ended} (terminated {res.terminations}, truncated "
        f"{res.truncations}), autoresets {res.autoresets}",
        f"anonymous RSS at warm-up (env step {m.warmup_step}) {m.rss_warmup / MiB:.1f} MiB, "
        f"end {m.rss_end / MiB:.1f} MiB; peak RSS {m.rss_peak / MiB:.1f} MiB",
        f"RSS slope {m.rss_slope / 1024:+.1f} KiB per {SLOPE_UNIT} env steps, fitted "
        f"growth {m.rss_growth / MiB:+.2f} MiB; Python blocks {m.blocks_growth:+.0f}",
        f"tracemalloc {py}",
        f"anomalies {res.anomalies}",
        f"digest {res.digest}",
    ]
    return "\n".join(lines)


def _user_errors(parser: argparse.ArgumentParser, args: argparse.Namespace
                 ) -> dict[str, Any] | None:
    """Check the files before a long run (exit 2 on a problem); the earlier run, if any."""
    if args.json is not None:
        if args.json.exists():
            parser.error(f"--json {args.json} exists; not overwritten (choose a new file)")
        if args.json.parent.exists() and not args.json.parent.is_dir():
            parser.error(f"--json {args.json}: {args.json.parent} is not a directory")
    if args.compare is None:
        return None
    try:
        earlier = json.loads(args.compare.read_text())
        settings = {k: earlier[k] for k in ("env_id", "num_envs", "env_steps", "seed")}
        if not (isinstance(earlier["digest"], str) and isinstance(earlier["checkpoints"], list)):
            raise ValueError("no digest and checkpoints")
    except (OSError, ValueError, KeyError, TypeError) as err:
        parser.error(f"--compare {args.compare}: not a soak result JSON ({err!r})")
    vector_steps = -(-args.steps // args.num_envs)
    wanted = {"env_id": args.env, "num_envs": args.num_envs,
              "env_steps": vector_steps * args.num_envs, "seed": args.seed}
    if settings != wanted:
        parser.error(f"--compare {args.compare} ran {settings}, this run would be {wanted}; "
                     "use the same --env, --num-envs, --steps and --seed")
    return earlier


def main(argv: Sequence[str] | None = None) -> int:
    """Run the soak from the command line; returns the exit status (0, 1 or 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    earlier = _user_errors(parser, args)
    limits = Limits(warmup_fraction=args.warmup,
                    max_rss_growth=args.max_rss_growth_mib * MiB,
                    max_py_growth=args.max_py_growth_mib * MiB)
    kw: dict[str, Any] = dict(env_steps=args.steps, num_envs=args.num_envs, env_id=args.env,
                              seed=args.seed, limits=limits, checkpoints=args.checkpoints,
                              trace_window=args.trace_window, threads=args.threads,
                              progress=not args.no_progress)
    res = run_soak(**kw)
    print(summary(res))
    failures = res.failures
    out = res.to_json()
    if args.check_repeat:
        again = run_soak(**kw)
        print("repeat:\n" + summary(again))
        why = compare_runs(out, again.to_json())
        out["repeat"] = again.to_json()
        failures += [f"repeat: {f}" for f in again.failures]
        failures += [f"repeat: {why}"] if why else []
        print("repeat: identical hashes" if why is None else f"repeat: {why}")
    if earlier is not None:
        why = compare_runs(earlier, out)
        failures += [f"--compare {args.compare}: {why}"] if why else []
        print(f"--compare {args.compare}: " + ("identical hashes" if why is None else why))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        try:
            with open(args.json, "x") as f:
                json.dump(out, f, indent=1)
        except FileExistsError:
            print(f"--json {args.json} appeared during the run; not overwritten", file=sys.stderr)
            failures.append(f"result not written to {args.json}")
    for f in failures:
        print(f"FAIL: {f}", file=sys.stderr)
    print("soak: " + ("FAILED" if failures else "passed"))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
