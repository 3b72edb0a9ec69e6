"""Compile every numba kernel of the package once, ahead of use, into numba's on-disk cache.

A kernel compiles on its first call (the closed-loop rollout kernel takes about a minute
on one core) and loads from the cache in ``__pycache__`` afterwards, in milliseconds.
Processes that start cold at the same time (parallel test workers, Dask workers, the
replicas of a cluster image) each compile the same kernels side by side. Running this
first compiles each kernel once, the groups in parallel processes::

    python -m pneuma_gym.precompile            # both groups at once, one process each
    python -m pneuma_gym.precompile --jobs 1   # one after the other, in this process

Each group is a few tiny calls of the public API that reach the kernels and signatures
the library uses: single rollouts, the Python-stepped loop and the environments
(closed-loop kernel, interval stepping, observations); batch evaluation and log replays
(the batch kernels, open-loop replay, recorded closed-loop replay). Where the caches are
already current this costs the load of each kernel, a few seconds. ``make test`` runs it
before the workers start.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np


def _rollouts_and_envs() -> None:
    """Single closed-loop rollouts of both controllers, a few ticks of the Python-stepped
    loop (:mod:`pneuma_gym.stepping`) and a few steps of each env."""
    from pneuma_gym.params import preset
    from pneuma_gym.plant.integrator import Solver
    from pneuma_gym.plant.pack import pack
    from pneuma_gym.rollout import simulate
    from pneuma_gym.scenarios import get_scenario
    from pneuma_gym.stepping import BaseController, PlantStepper

    for controller in ("cooperative", "pid"):
        simulate(controller, scenario=get_scenario("paper-heave", duration_s=0.2))
        stepper = PlantStepper(pack(preset("paper-rig")), noise_seed=1, solver=Solver())
        step = BaseController(controller)
        demand = np.full(3, 0.01)
        for _ in range(3):
            stepper.advance(step.step(demand, stepper.read_positions()), demand)
    # the env classes themselves (what gym.make builds), not gymnasium's registry
    from pneuma_gym.envs.registration import ENTRY_POINTS, VECTOR_ENTRY_POINTS

    for env_id, entry in ENTRY_POINTS.items():
        for env in (_load(entry)(), _load(VECTOR_ENTRY_POINTS[env_id])(num_envs=2)):
            env.reset(seed=0)
            env.step(env.action_space.sample())
            env.close()


def _load(entry: str) -> Any:
    """The class of an entry point ``module:Name``."""
    module, name = entry.split(":")
    return getattr(importlib.import_module(module), name)


def _batches_and_replays() -> None:
    """A batch evaluation of gain vectors, an open-loop simulation, and an open-loop and a
    closed-loop replay of a short log (the fitting kernels)."""
    from pneuma_gym.controllers.defaults import hand_tuned
    from pneuma_gym.evaluation import evaluate
    from pneuma_gym.fitting.logs import log_from_arrays
    from pneuma_gym.fitting.parameters import parameter_space
    from pneuma_gym.fitting.replay import FitProblem, ReplaySettings, prepare_log
    from pneuma_gym.params import preset
    from pneuma_gym.plant.openloop import simulate_open_loop
    from pneuma_gym.rollout import simulate
    from pneuma_gym.scenarios import get_scenario

    short = get_scenario("paper-heave", duration_s=0.2)
    gains = hand_tuned("cooperative")
    evaluate("cooperative", np.stack([gains.values, gains.values]), scenario=short)
    simulate_open_loop(np.zeros((20, 3)), "paper-rig")
    ro = simulate("cooperative", scenario=short, seed=1)
    log = log_from_arrays(ro.t, ro.x_meas, u=ro.command, demand=ro.demand, name="warm-up")
    plant = preset("paper-rig")
    space = parameter_space(plant, "valve.effective_area")
    for settings in (ReplaySettings(), ReplaySettings(mode="closed-loop", gains=gains)):
        problem = FitProblem(space, (prepare_log(log, settings, plant),), settings)
        problem.simulate(space.z(space.base_values())[None])


#: the groups, each run in a process of its own with ``--jobs 2`` (about equal compile time)
GROUPS: dict[str, Callable[[], None]] = {
    "rollouts-and-envs": _rollouts_and_envs,
    "batches-and-replays": _batches_and_replays,
}


def _run_group(name: str) -> tuple[str, float]:
    start = time.perf_counter()
    GROUPS[name]()
    return name, time.perf_counter() - start


def precompile(jobs: int = 2, notify: Callable[[str], None] | None = None) -> float:
    """Compile (or load from the cache) every kernel group.

    Parameters
    ----------
    jobs : int
        Processes to compile in (1: all groups in this process, in turn; at most one per
        group is used).
    notify : callable or None
        Called with one line per finished group (its name and seconds).

    Returns
    -------
    float
        Wall time, s.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    start = time.perf_counter()
    if jobs == 1:
        done = [_run_group(name) for name in GROUPS]
    else:
        # spawn: a fresh interpreter per group, not a fork of one that may hold threads
        import multiprocessing

        with ProcessPoolExecutor(min(jobs, len(GROUPS)),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            done = list(pool.map(_run_group, GROUPS))
    for name, seconds in done:
        if notify is not None:
            notify(f"{name}: {seconds:.1f} s")
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    """``python -m pneuma_gym.precompile [--jobs N] [--quiet]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m pneuma_gym.precompile",
        description="Compile the simulator's numba kernels into their on-disk cache once, "
                    "before parallel processes would each compile them.")
    parser.add_argument("--jobs", type=int, default=2,
                        help="processes to compile in, one kernel group each (default 2)")
    parser.add_argument("--quiet", action="store_true", help="print nothing")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs: {args.jobs} must be >= 1")
    notify = None if args.quiet else print
    seconds = precompile(args.jobs, notify)
    if notify is not None:
        notify(f"kernels compiled or loaded in {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
