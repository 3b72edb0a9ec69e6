"""Shared helpers of the benchmark scripts (timing, the standard open-loop command)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def open_loop_commands(duration_s: float, control_period: float = 1e-3) -> np.ndarray:
    """(N, 3) valve commands exercising motion, stick, reversals and end stops."""
    t = np.arange(round(duration_s / control_period)) * control_period
    return np.stack([0.4 * np.sin(2 * np.pi * 1.0 * t),
                     0.3 * np.sin(2 * np.pi * 0.7 * t + 1.0),
                     0.2 * np.sign(np.sin(2 * np.pi * 0.5 * t))], axis=1)


def best_of(fn: Callable[[], object], repeats: int = 3) -> float:
    """Best wall time (s) of ``repeats`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
