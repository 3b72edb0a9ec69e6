"""Exceptions of pneuma-gym.

They subclass builtins (as python-control does) so that callers can catch either the
specific class or the plain ``ValueError`` / ``RuntimeError``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class ParameterError(ValueError):
    """A physical or numerical parameter is unknown or outside its valid range."""


class CommandError(ValueError):
    """A valve command or demand array is malformed (NaN/inf, wrong shape)."""


class SimulationError(RuntimeError):
    """The simulated state left its physical bounds (diverged)."""


class ScenarioError(ValueError):
    """A demand trajectory is unknown, malformed or leaves the workspace."""


class StepRefinedWarning(UserWarning):
    """The solver took a finer physics step than asked, because the plant has a time
    scale its step could not follow stably (:func:`pneuma_gym.plant.integrator.solver_for`).
    The run is as accurate as usual and takes longer; ``Solver(adaptive=False)`` refuses
    such a plant instead."""


class LogError(ValueError):
    """A measured log (a rig log CSV file or arrays, :mod:`pneuma_gym.fitting.logs`) is
    unreadable or malformed: a missing or partial column group, a non-number, a NaN or
    inf, time not strictly increasing, or a value outside its physical range (a unit
    slip). The message names the file, line and column (for arrays: the row)."""


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest choice, or ``""`` (also for a
    ``name`` that is not a string, e.g. a number read from a file)."""
    if not isinstance(name, str):
        return ""
    close = difflib.get_close_matches(name, [str(c) for c in choices], n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_choice(kind: str, name: str, choices: Iterable[str]) -> str:
    """Message for an unknown name: the name, a suggestion and the valid choices."""
    choices = sorted(choices)
    return (
        f"unknown {kind} {name!r}{did_you_mean(name, choices)}; "
        f"valid choices: {', '.join(choices)}"
    )
