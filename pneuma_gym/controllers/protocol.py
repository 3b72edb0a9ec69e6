"""The plug-in controller protocol: bring your own control method to the test bench.

A plug-in controller is any object with these two methods (plain Python, no base class
needed)::

    class MyController:
        def reset(self, control_period: float) -> None:
            '''Called once before a rollout; control_period in s.'''

        def __call__(self, t: float, demand: np.ndarray, measured: np.ndarray,
                     pressures: np.ndarray) -> np.ndarray:
            '''t: s; demand, measured: (3,) leg positions from mid-stroke, m (the position
            sensors); pressures: (3,) cap-chamber pressures, Pa abs (the pressure sensors).
            Returns (3,) valve commands in [-1, 1] (values outside saturate).'''

Pass it to :func:`pneuma_gym.simulate` as ``controller=MyController()``: it runs on the same
plant, scenarios, sensors, metrics and cost as the built-in controllers, through a slower
Python loop (~10 us of overhead per 1 ms tick) instead of the compiled one.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """Protocol of a plug-in controller (see the module docstring)."""

    def reset(self, control_period: float) -> None: ...

    def __call__(self, t: float, demand: np.ndarray, measured: np.ndarray,
                 pressures: np.ndarray) -> np.ndarray: ...


class PythonPID:
    """A reference plug-in: the same PID as the compiled one (shared gains, derivative on
    measurement through a first-order filter, conditional-integration anti-windup).

    Written in plain Python; the test suite checks that it gives the compiled PID's
    rollout, which shows that plug-ins run on exactly the same bench.
    """

    def __init__(self, kp: float, ki: float, kd: float, deriv_filter_s: float = 0.005) -> None:
        self.kp, self.ki, self.kd, self.tau = kp, ki, kd, deriv_filter_s

    def reset(self, control_period: float) -> None:
        self.dt = control_period
        self.integ = np.zeros(3)
        self.dfilt = np.zeros(3)
        self.prev: np.ndarray | None = None

    def __call__(self, t: float, demand: np.ndarray, measured: np.ndarray,
                 pressures: np.ndarray) -> np.ndarray:
        e = demand - measured
        sig = -measured
        if self.prev is None:
            self.prev = sig.copy()
        a = self.dt / (self.tau + self.dt) if self.tau > 0 else 1.0
        self.dfilt += a * ((sig - self.prev) / self.dt - self.dfilt)
        self.prev = sig.copy()
        integ = self.integ + self.ki * e * self.dt
        v = self.kp * e + integ + self.kd * self.dfilt
        hold = ((v > 1.0) & (e > 0.0)) | ((v < -1.0) & (e < 0.0))
        integ = np.where(hold, self.integ, integ)
        v = self.kp * e + integ + self.kd * self.dfilt
        self.integ = integ
        return np.clip(v, -1.0, 1.0)
