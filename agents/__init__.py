"""Stable-baselines3 training and evaluation for the PneumaGym environments.

The only place where torch is imported. Install with ``pip install -e ".[rl]"``.

Importing the package sets ``OMP_WAIT_POLICY=PASSIVE`` (unless it is set already): numba's
parallel kernels (its OpenMP threading layer) and torch each keep a GNU OpenMP thread
pool, and with the default policy their idle threads spin after every parallel region, so
an env step and a gradient step, alternating, starve each other on two cores. Measured
with another job on the machine: PPO on GainScheduling-v0 (16 envs) 360 env steps/s
instead of 4500, torch layers ~40 times slower right after an env step. libgomp reads the
variable when it loads, so ``agents`` must be imported before torch and before the first
parallel kernel runs (:data:`OMP_POLICY_LATE` tells whether it was too late).

:mod:`agents.oracle` (hindsight bounds on what a gain scheduler can win) needs only the
default install (gymnasium, ``cma``).
"""

import os as _os
import sys as _sys

#: True when ``OMP_WAIT_POLICY`` was not set before ``agents`` was imported and torch or
#: numba's OpenMP pool had already loaded (then the setting came too late)
OMP_POLICY_LATE = "OMP_WAIT_POLICY" not in _os.environ and any(
    name in _sys.modules for name in ("torch", "numba.np.ufunc.omppool"))
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
