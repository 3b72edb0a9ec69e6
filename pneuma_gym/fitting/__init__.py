"""Fitting the plant to measured logs (parameter identification, ``pneuma-tune fit``).

:mod:`pneuma_gym.fitting.logs`: the measured runs (:class:`RigLog`), read from CSV files
(:func:`read_log`, format in ``docs/fit-logs.md``) or arrays (:func:`log_from_arrays`),
and written back (:func:`write_log`).
"""

from __future__ import annotations

from pneuma_gym.errors import LogError
from pneuma_gym.fitting.logs import RigLog, log_from_arrays, read_log, write_log

__all__ = ["LogError", "RigLog", "log_from_arrays", "read_log", "write_log"]
