"""Environment speed. Run with ``make bench``; prints, as its last lines::

    sched_steps_per_s=<GainScheduling-v0 env steps per second, one env, 50 ms interval>
    vec64_steps_per_s=<native vector env, 64 envs, env steps per second in total>

Default solver (best of 3 runs each); the halved solver's figures are printed for
reference.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import pneuma_gym  # noqa: F401  (registers the environments)
from pneuma_gym.plant import Solver

ENV = "PneumaGym/GainScheduling-v0"


def single_rate(**kw) -> float:
    env = gym.make(ENV, **kw)
    env.reset(seed=0)
    env.step(np.zeros(4))  # compile / load the cache
    env.reset(seed=1)
    n, t0, done = 0, time.perf_counter(), False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(4))
        n += 1
        done = term or trunc
    return n / (time.perf_counter() - t0)


def vector_rate(num_envs: int, steps: int, repeats: int = 3, **kw) -> float:
    """Env steps per second of the native vector env: best of ``repeats`` runs of
    ``steps`` vector steps (one run is a few hundred ms, too short to trust alone on a
    shared machine)."""
    venv = gym.make_vec(ENV, num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)
    venv.reset(seed=0)
    a = np.zeros((num_envs, 4))
    venv.step(a)  # compile / load the cache
    best = float("inf")
    for _ in range(repeats):
        venv.reset(seed=1)
        t0 = time.perf_counter()
        for _ in range(steps):
            venv.step(a)
        best = min(best, time.perf_counter() - t0)
    return num_envs * steps / best


def main() -> None:
    halved = Solver().halved()
    sched = max(single_rate() for _ in range(3))
    vec = vector_rate(64, 60)
    print(f"{ENV}, paper-heave, paper-rig, 50 ms decisions")
    print(f"halved solver: single {single_rate(solver=halved):.0f} steps/s, "
          f"vector(64) {vector_rate(64, 60, solver=halved):.0f} steps/s")
    print(f"sched_steps_per_s={sched:.0f}")
    print(f"vec64_steps_per_s={vec:.0f}")


if __name__ == "__main__":
    main()
