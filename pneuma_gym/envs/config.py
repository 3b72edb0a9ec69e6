"""The arguments every PneumaGym environment shares, as one frozen, checked record.

:class:`EnvConfig` holds scenario, plant, randomisation, cost weights, controller
options, solver, decision interval and render mode. The env constructors take their own
arguments (controller, gain layout, action mode, ...) as keywords and pass the shared ones
to :meth:`EnvConfig.from_kwargs`, which rejects unknown names with a suggestion.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import CooperativeOptions, Options, PIDOptions
from pneuma_gym.cost import CostWeights
from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.params import PlantParams
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization

ScenarioLike = str | Path | scenarios.Scenario
RENDER_MODES = ("rgb_array", "human")
#: the longest demand preview of the interval envs, decision intervals
MAX_PREVIEW = 40
#: the longest decision interval, s (a day: longer than any episode needs; an interval
#: longer than the episode makes one decision for all of it)
MAX_DECISION_INTERVAL_S = 86_400.0
#: the arguments only the envs that decide every interval take
INTERVAL_ONLY = ("decision_interval_s", "preview_intervals", "action_rate_penalty")


class SharedArgs(TypedDict, total=False):
    """The shared keyword arguments of the env constructors (see :class:`EnvConfig`)."""

    scenario: ScenarioLike | Sequence[ScenarioLike]
    plant: str | Path | PlantParams
    randomization: DomainRandomization | None
    weights: CostWeights | None
    options: Options | None
    solver: Solver | None
    decision_interval_s: float
    preview_intervals: int
    action_rate_penalty: float
    reward_scale: float
    render_mode: str | None
    suite: str | None


@dataclass(frozen=True)
class EnvConfig:
    """The shared arguments of a PneumaGym environment, checked at construction.

    Parameters
    ----------
    scenario : str, Path, Scenario or a non-empty sequence of them
        The demand trajectory of every episode (a registry name, a ``.toml`` / ``.csv``
        file or a :class:`~pneuma_gym.scenarios.Scenario`); with several, each episode
        draws one. Stored as a tuple when a sequence is given.
    plant : str, Path or PlantParams
        Plant preset name, TOML file or parameters.
    randomization : DomainRandomization or None
        Randomises the plant per episode; None plays the nominal plant.
    weights : CostWeights or None
        Cost weights of the reward; None for the defaults.
    options : PIDOptions, CooperativeOptions or None
        Controller options (None: the controller's defaults).
    solver : Solver or None
        Integrator settings; None for the defaults.
    decision_interval_s : float or None
        Time between decisions, s, a whole number (>= 1) of control periods, at most
        :data:`MAX_DECISION_INTERVAL_S` (a day); None for an env that decides once per
        episode.
    preview_intervals : int
        Interval envs: the observation previews the demand over the next this many
        decision intervals (3 channels each, :func:`~pneuma_gym.envs.features.preview_names`);
        0 (default) for none. The demand is known in advance in every scenario (a planned
        trajectory), so a controller may look ahead.
    action_rate_penalty : float
        Interval envs: >= 0, adds ``action_rate_penalty * mean((a - a_previous)**2)`` to
        the cost of each interval (0, default: none), to discourage gain chatter.
    reward_scale : float
        > 0: the return of an episode is ``-reward_scale * J`` (default 1: minus the
        episode's cost as the tuners score it).
    render_mode : {"rgb_array", "human"} or None
    suite : str or None
        A benchmark suite (:func:`pneuma_gym.protocol.list_suites`, e.g. ``"train-v0"``):
        every episode is one of its cases (scenario, plant and sensor seed as the
        protocol fixes them), drawn uniformly, so training and evaluation envs built on
        different suites never share a seed. A procedural suite (``"train-proc-v0"``)
        draws a new case at every reset (deterministic by the reset seed); its fixed
        sample ``"train-proc-v0@N"`` is a suite of N cases. Replaces ``scenario``,
        ``plant`` and ``randomization``, which must then keep their defaults.

    Raises
    ------
    TypeError
        An argument of the wrong type (a bool or a string where a number belongs too).
    ValueError
        An empty scenario list, an unknown render mode, a number outside its range (the
        message names the value and the range) or a decision interval that is not a
        whole number of control periods.
    """

    scenario: ScenarioLike | tuple[ScenarioLike, ...] = "paper-heave"
    plant: str | Path | PlantParams = "paper-rig"
    randomization: DomainRandomization | None = None
    weights: CostWeights = field(default_factory=CostWeights)
    options: Options | None = None
    solver: Solver = field(default_factory=Solver)
    decision_interval_s: float | None = None
    preview_intervals: int = 0
    action_rate_penalty: float = 0.0
    reward_scale: float = 1.0
    render_mode: str | None = None
    suite: str | None = None

    def __post_init__(self) -> None:
        if self.weights is None:
            object.__setattr__(self, "weights", CostWeights())
        if self.solver is None:
            object.__setattr__(self, "solver", Solver())
        if isinstance(self.scenario, (list, tuple)):
            if not self.scenario:
                raise ParameterError("scenario list is empty")
            object.__setattr__(self, "scenario", tuple(self.scenario))
        for item in self.scenario_list:
            _check_type("scenario", item, (str, Path, scenarios.Scenario))
        _check_type("plant", self.plant, (str, Path, PlantParams))
        _check_type("randomization", self.randomization, (DomainRandomization, type(None)))
        _check_type("weights", self.weights, (CostWeights,))
        _check_type("options", self.options, (PIDOptions, CooperativeOptions, type(None)))
        _check_type("solver", self.solver, (Solver,))
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode {self.render_mode!r} is not one of "
                             f"{list(RENDER_MODES)}")
        if self.decision_interval_s is not None:
            self.decision_ticks  # noqa: B018  (raises for a bad interval)
        if isinstance(self.preview_intervals, bool) or not isinstance(
                self.preview_intervals, int | np.integer) or not (
                0 <= self.preview_intervals <= MAX_PREVIEW):
            raise ValueError(f"preview_intervals = {self.preview_intervals!r} must be a whole "
                             f"number in [0, {MAX_PREVIEW}]")
        object.__setattr__(self, "preview_intervals", int(self.preview_intervals))
        object.__setattr__(self, "action_rate_penalty",
                           check_number("action_rate_penalty", self.action_rate_penalty, 0.0))
        object.__setattr__(self, "reward_scale",
                           check_number("reward_scale", self.reward_scale, 0.0, lo_open=True))
        if self.suite is not None:
            self._check_suite()

    def _check_suite(self) -> None:
        """A registered suite, and no other source of episodes beside it."""
        from pneuma_gym.protocol import resolve_suite

        _check_type("suite", self.suite, (str,))
        resolve_suite(self.suite)  # ParameterError with a suggestion for an unknown name
        given = [name for name, default in (("scenario", "paper-heave"),
                                             ("plant", "paper-rig"), ("randomization", None))
                 if getattr(self, name) != default]
        if given:
            raise ValueError(f"suite={self.suite!r} brings its own scenarios and plants; "
                             f"drop {', '.join(given)}")

    @property
    def scenario_list(self) -> tuple[ScenarioLike, ...]:
        """The scenario argument as a tuple (one item for a single scenario)."""
        return self.scenario if isinstance(self.scenario, tuple) else (self.scenario,)

    @property
    def decision_ticks(self) -> int:
        """Control ticks per decision.

        Raises
        ------
        TypeError
            A decision interval that is not a number (a bool or a string).
        ValueError
            No decision interval, or one that is not a whole number (>= 1) of control
            periods or is longer than :data:`MAX_DECISION_INTERVAL_S`.
        """
        dt = self.decision_interval_s
        if dt is None:
            raise ValueError("this environment has no decision_interval_s")
        if not is_number(dt):
            raise TypeError(f"decision_interval_s must be a number, got {dt!r}")
        period = self.solver.control_period
        ticks = float(dt) / period
        if not (math.isfinite(ticks) and ticks >= 1 - 1e-9
                and abs(ticks - round(ticks)) < 1e-6 and dt <= MAX_DECISION_INTERVAL_S):
            raise ValueError(
                f"decision_interval_s = {dt} must be a whole number (>= 1) "
                f"of control periods of {period} s, at most {MAX_DECISION_INTERVAL_S:g} s"
            )
        return round(ticks)

    @classmethod
    def from_kwargs(cls, owner: str, kwargs: dict[str, Any], own: Collection[str],
                    decision_interval_s: float | None = None) -> EnvConfig:
        """The config of an env constructor's shared keyword arguments.

        Parameters
        ----------
        owner : str
            The env class name, for error messages.
        kwargs : dict
            The shared keyword arguments given to the constructor.
        own : collection of str
            The constructor's own argument names (listed as valid in errors).
        decision_interval_s : float or None
            The env's default decision interval, s; None for an env without one (then
            the arguments of :data:`INTERVAL_ONLY` are unknown).

        Raises
        ------
        TypeError
            An unknown argument: names it, the closest valid name and all valid names.
        """
        valid = {f.name for f in fields(cls)}
        if decision_interval_s is None:
            valid.difference_update(INTERVAL_ONLY)
        for key in kwargs:
            if key not in valid:
                raise TypeError(unknown_choice(f"argument of {owner}", key, [*own, *valid]))
        if decision_interval_s is not None:
            kwargs = {"decision_interval_s": decision_interval_s, **kwargs}
        return cls(**kwargs)


def is_number(value: Any) -> bool:
    """An int or float, numpy scalars included; not a bool."""
    return not isinstance(value, bool | np.bool_) and isinstance(
        value, int | float | np.integer | np.floating)


def check_number(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf, *,
                 lo_open: bool = False, hi_open: bool = False) -> float:
    """``value`` as a float, if it is a finite number in the interval from ``lo`` to ``hi``.

    Parameters
    ----------
    name : str
        The argument's name, for the messages.
    value : Any
        An int or float (numpy scalars too); a bool, a string, None or an array is not
        a number here.
    lo, hi : float
        The bounds (infinite: none on that side).
    lo_open, hi_open : bool
        The bound itself is outside the interval.

    Returns
    -------
    float

    Raises
    ------
    TypeError
        Not a number: names the value.
    ValueError
        NaN, infinite or outside the interval: names the value and the interval.
    """
    if not is_number(value):
        raise TypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    inside = (math.isfinite(v) and (v > lo if lo_open else v >= lo)
              and (v < hi if hi_open else v <= hi))
    if not inside:
        where = _interval(lo, hi, lo_open, hi_open)
        raise ValueError(f"{name} = {v!r} must be a finite number{' ' if where else ''}"
                         f"{where}")
    return v


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    """``"> 1"``, ``">= 0"``, ``"in (0, 2]"``: the interval in words."""
    if math.isinf(hi):
        return f"{'>' if lo_open else '>='} {lo:g}" if math.isfinite(lo) else ""
    if math.isinf(lo):
        return f"{'<' if hi_open else '<='} {hi:g}"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _check_type(name: str, value: Any, types: tuple[type, ...]) -> None:
    if not isinstance(value, types):
        want = " or ".join("None" if t is type(None) else t.__name__ for t in types)
        raise TypeError(f"{name} must be {want}, got {type(value).__name__} {value!r}")
