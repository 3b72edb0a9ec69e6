"""Scenario containers, spaces and channels, and the checks every demand goes through.

Holds :class:`Demand` (a sampled demand) and :class:`Scenario` (metadata plus a generator
evaluated on the control grid), the spaces and channel names (:data:`SPACES`,
:data:`CHANNELS`), :data:`EVAL_SEED_START`, and the private validation and channel helpers
shared by the other modules of :mod:`pneuma_gym.scenarios` (number checks, finiteness and
stroke-limit checks, channel lists). This module imports none of the others.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.kinematics import DEFAULT_HALF_STROKE, DEFAULT_RADIUS, forward, inverse

Space = Literal["pose", "legs"]
SPACES: tuple[str, ...] = ("pose", "legs")
CHANNELS: Mapping[str, tuple[str, str, str]] = MappingProxyType(
    {"pose": ("alpha", "beta", "h"), "legs": ("x1", "x2", "x3")}
)
"""Channel names of each space, in column order."""
_UNITS = {"alpha": "rad", "beta": "rad", "h": "m", "x1": "m", "x2": "m", "x3": "m"}

EVAL_SEED_START = 1000
"""``random-smooth`` seeds below this are for training, seeds from it on for evaluation."""

_LIMIT_TOL = 1e-12  # m, absorbs round-off for demands exactly at the limit

MAX_DURATION_S = 3600.0
"""The longest scenario, s (one hour: 3.6 million control ticks at 1 kHz). Longer ones are
refused, so that a time column in milliseconds, or a mistyped ``duration_s``, gives an
error instead of a demand that fills the memory."""

MAX_SAMPLES = 4_000_000
"""The most samples :meth:`Scenario.sample` makes (``duration_s / dt``; 200 MB of demand
arrays); more raise :class:`~pneuma_gym.errors.ScenarioError`."""


# =========================================================================== containers


@dataclass(frozen=True, eq=False)
class Demand:
    """A sampled demand, ready for a rollout. Arrays are read-only.

    Attributes
    ----------
    t : np.ndarray
        sample times ``k dt``, s, shape ``(N,)``.
    legs : np.ndarray
        leg demands from mid-stroke, m, shape ``(N, 3)``.
    pose : np.ndarray
        pose demands ``(alpha rad, beta rad, h m)``, shape ``(N, 3)``; for leg-space
        scenarios computed with forward kinematics.
    dt : float
        sample interval, s.
    radius : float
        platform radius used for the kinematics, m.
    scenario : str
        name of the scenario that produced it.
    space : str
        the scenario's own space (``"pose"`` or ``"legs"``).
    """

    t: np.ndarray
    legs: np.ndarray
    pose: np.ndarray
    dt: float
    radius: float
    scenario: str = ""
    space: str = "legs"

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float)
        legs = np.array(self.legs, dtype=float)
        pose = np.array(self.pose, dtype=float)
        n = t.shape[0] if t.ndim == 1 else -1
        if t.ndim != 1 or legs.shape != (n, 3) or pose.shape != (n, 3):
            raise ScenarioError(
                f"Demand needs t (N,), legs (N, 3) and pose (N, 3); got {t.shape}, "
                f"{legs.shape}, {pose.shape}"
            )
        for name, arr in (("t", t), ("legs", legs), ("pose", pose)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        """``N dt``, s: the time span covered by the samples (each held for ``dt``)."""
        return len(self) * self.dt

    def to_csv(self, path: str | Path, space: Space = "legs") -> None:
        """Write the demand as CSV readable by :func:`from_csv`.

        Header ``t,x1,x2,x3`` (``space="legs"``) or ``t,alpha,beta,h`` (``"pose"``), SI
        units, full float precision. A closing row at ``t = N dt`` repeats the last value, so
        the file covers ``[0, N dt]`` and ``from_csv(path).sample(dt)`` reproduces the
        samples.

        Parameters
        ----------
        path : str or pathlib.Path
            File to write.
        space : Space
            ``"legs"`` (x1, x2, x3 in m) or ``"pose"`` (alpha rad, beta rad, h m).
        """
        if space not in SPACES:
            raise ScenarioError(unknown_choice("space", str(space), SPACES))
        values = self.legs if space == "legs" else self.pose
        t = np.append(self.t, len(self) * self.dt)
        values = np.vstack([values, values[-1:]])
        np.savetxt(
            Path(path),
            np.column_stack([t, values]),
            fmt="%.17g",
            delimiter=",",
            header=",".join(("t", *CHANNELS[space])),
            comments="",
        )


Generator = Callable[..., np.ndarray]
"""``generator(t, *, space, radius, **params) -> (N, 3)`` values in the scenario's space."""


@dataclass(frozen=True, eq=False)
class Scenario:
    """A demand trajectory: metadata plus a generator evaluated on the control grid.

    The generator is evaluated once at ``t = 0`` on construction, so bad parameters fail
    early. Equality is identity (parameters may hold arrays).

    Attributes
    ----------
    name : str
        registry or user name.
    description : str
        one line on what it is (units included).
    source : str
        where it comes from, e.g. ``"Huang et al. 2024, Sec. 5.2"``.
    duration_s : float
        length, s.
    space : Space
        ``"pose"`` (alpha rad, beta rad, h m) or ``"legs"`` (x1, x2, x3 in m).
    generator : Generator
        ``generator(t, *, space, radius, **params) -> (N, 3)`` in ``space``.
    params : Mapping[str, Any]
        the generator's keyword parameters (read-only); each key can be overridden
        with :meth:`with_overrides`.
    """

    name: str
    description: str
    source: str
    duration_s: float
    space: Space
    generator: Generator = field(repr=False)
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.space not in SPACES:
            raise ScenarioError(unknown_choice("scenario space", str(self.space), SPACES))
        duration = _number("duration_s", self.duration_s, positive=True, where=self.name)
        if duration > MAX_DURATION_S:
            raise ScenarioError(
                f"scenario {self.name!r}: duration_s = {duration:g} s is longer than the "
                f"{MAX_DURATION_S:g} s a scenario may last (a time in milliseconds?)"
            )
        object.__setattr__(self, "duration_s", duration)
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        self._values(np.zeros(1), DEFAULT_RADIUS)  # validate the parameters now

    def __deepcopy__(self, memo: dict[int, Any]) -> Scenario:
        return self  # immutable: Gymnasium deep-copies env kwargs

    def __reduce__(self) -> tuple[Any, ...]:
        # the read-only params view cannot be pickled; rebuild from a plain dict
        return (Scenario, (self.name, self.description, self.source, self.duration_s,
                           self.space, self.generator, dict(self.params)))

    @property
    def override_keys(self) -> tuple[str, ...]:
        """Keys accepted by :meth:`with_overrides` / :func:`get_scenario`."""
        return ("duration_s", *self.params)

    def with_overrides(self, **overrides: Any) -> Scenario:
        """A copy with ``duration_s`` and/or generator parameters replaced.

        Parameters
        ----------
        **overrides
            ``duration_s`` (s) and/or keys of :attr:`params`.

        Returns
        -------
        Scenario
            A new scenario; this one is unchanged.

        Raises
        ------
        ScenarioError
            for an unknown key (listing the valid ones) or an invalid value.
        """
        valid = self.override_keys
        for key in overrides:
            if key not in valid:
                raise ScenarioError(
                    unknown_choice(f"override for scenario {self.name!r}", key, valid)
                )
        if not overrides:
            return self
        note = ", ".join(f"{k}={_fmt(v)}" for k, v in overrides.items())
        duration = overrides.pop("duration_s", self.duration_s)
        return replace(
            self,
            description=f"{self.description} [overridden: {note}]",
            duration_s=duration,
            params={**self.params, **overrides},
        )

    def _values(self, t: np.ndarray, radius: float) -> np.ndarray:
        try:
            values = self.generator(t, space=self.space, radius=radius, **self.params)
        except ScenarioError as exc:
            raise ScenarioError(f"scenario {self.name!r}: {exc}") from None
        values = np.asarray(values, dtype=float)
        if values.shape != (t.shape[0], 3):
            raise ScenarioError(
                f"scenario {self.name!r}: generator returned shape {values.shape}, "
                f"expected ({t.shape[0]}, 3)"
            )
        return values

    def sample(
        self,
        dt: float,
        radius: float = DEFAULT_RADIUS,
        *,
        margin_m: float = 0.0,
        stroke_limit_m: float = DEFAULT_HALF_STROKE,
    ) -> Demand:
        """Sample the demand on the control grid and check it.

        Parameters
        ----------
        dt : float
            control interval, s. ``N = round(duration_s / dt)`` samples at ``k dt``.
        radius : float
            platform radius for the kinematics, m (default ``Geometry().radius``).
        margin_m : float
            keep every leg demand within ``stroke_limit_m - margin_m``, m.
        stroke_limit_m : float
            leg limit ``|x_i|`` from mid-stroke, m (default half-stroke).

        Returns
        -------
        Demand
            A :class:`Demand` with ``t`` (N,), ``legs`` (N, 3) and ``pose`` (N, 3).

        Raises
        ------
        ScenarioError
            non-finite demand, or a leg demand beyond the limit (the message
            names the first offending leg and time, the value and the excess, and the
            worst sample).
        """
        dt = _number("dt", dt, positive=True, where=self.name)
        n = round(self.duration_s / dt)
        if n < 1:
            raise ScenarioError(
                f"scenario {self.name!r}: dt = {dt} s gives no sample in "
                f"duration_s = {self.duration_s} s"
            )
        if n > MAX_SAMPLES:
            raise ScenarioError(
                f"scenario {self.name!r}: dt = {dt:g} s over duration_s = "
                f"{self.duration_s:g} s gives {n} samples, more than the {MAX_SAMPLES} "
                "accepted; use a longer dt or a shorter scenario"
            )
        if "values_data" in self.params:
            _check_data_limits(self, radius, stroke_limit_m, margin_m)
        t = np.arange(n) * dt
        values = self._values(t, radius)
        _check_finite(self.name, t, values, CHANNELS[self.space])
        if self.space == "pose":
            pose = values
            legs = inverse(values[:, 0], values[:, 1], values[:, 2], radius)
        else:
            legs = values
            pose = np.stack(forward(values, radius), axis=-1)
        _check_finite(self.name, t, legs, CHANNELS["legs"])
        _check_limits(self.name, t, legs, stroke_limit_m, margin_m)
        return Demand(
            t=t, legs=legs, pose=pose, dt=dt, radius=float(radius), scenario=self.name,
            space=self.space,
        )


# =========================================================================== validation


def _number(
    name: str, value: Any, *, positive: bool = False, nonneg: bool = False, where: str = ""
) -> float:
    prefix = f"scenario {where!r}: " if where else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScenarioError(f"{prefix}{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ScenarioError(f"{prefix}{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ScenarioError(f"{prefix}{name} must be > 0, got {value!r}")
    if nonneg and v < 0.0:
        raise ScenarioError(f"{prefix}{name} must be >= 0, got {value!r}")
    return v


def _check_finite(name: str, t: np.ndarray, values: np.ndarray, channels: Sequence[str]) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise ScenarioError(
            f"scenario {name!r}: demand is not finite: {channels[i]} = {values[k, i]} at "
            f"t = {t[k]:.6g} s ({int(bad.sum())} non-finite values)"
        )


def _check_limits(
    name: str, t: np.ndarray, legs: np.ndarray, stroke_limit_m: float, margin_m: float
) -> None:
    stroke = _number("stroke_limit_m", stroke_limit_m, positive=True, where=name)
    margin = _number("margin_m", margin_m, nonneg=True, where=name)
    limit = stroke - margin
    if limit <= 0.0:
        raise ScenarioError(
            f"scenario {name!r}: margin_m = {margin} m leaves no stroke "
            f"(stroke_limit_m = {stroke} m)"
        )
    excess = np.abs(legs) - limit
    over = excess > _LIMIT_TOL
    if not over.any():
        return
    k, i = np.argwhere(over)[0]
    kw, iw = np.unravel_index(int(np.argmax(excess)), excess.shape)
    raise ScenarioError(
        f"scenario {name!r} leaves the stroke: leg {i + 1} demand {legs[k, i] * 1e3:+.2f} mm "
        f"at t = {t[k]:.4g} s exceeds the limit +-{limit * 1e3:.2f} mm "
        f"(stroke limit {stroke * 1e3:.2f} mm - margin {margin * 1e3:.2f} mm) by "
        f"{excess[k, i] * 1e3:.2f} mm; {int(over.sum())} leg samples exceed it, the worst "
        f"is leg {iw + 1} at t = {t[kw]:.4g} s by {excess[kw, iw] * 1e3:.2f} mm. "
        "Reduce the amplitude or the margin."
    )


def _check_data_limits(
    scenario: Scenario, radius: float, stroke_limit_m: float, margin_m: float
) -> None:
    """The sample rows of a data scenario (:func:`~pneuma_gym.scenarios.from_csv`,
    :func:`~pneuma_gym.scenarios.from_arrays`) against the leg limit, naming the row.

    Linear interpolation between rows that are all within the limit stays within it on
    leg channels, so for a leg-space file this check finds every excess at its source line
    (with its column); pose rows are checked through the inverse kinematics.
    """
    stroke = _number("stroke_limit_m", stroke_limit_m, positive=True, where=scenario.name)
    margin = _number("margin_m", margin_m, nonneg=True, where=scenario.name)
    limit = stroke - margin
    if limit <= 0.0:
        return  # _check_limits says so
    values = np.asarray(scenario.params["values_data"], dtype=float)
    lines = scenario.params.get("data_lines")
    if scenario.space == "pose":
        with np.errstate(all="ignore"):
            legs = inverse(values[:, 0], values[:, 1], values[:, 2], radius)
    else:
        legs = values
    excess = np.abs(legs) - limit
    over = ~(excess <= _LIMIT_TOL)  # NaN counts as over
    if not over.any():
        return
    k, i = (int(v) for v in np.argwhere(over)[0])
    where = (f"{scenario.source}, line {lines[k]}" if lines is not None
             else f"scenario {scenario.name!r}, row {k}")
    valid = (f"the valid range is [{-limit:g}, {limit:g}] m (this plant's stroke limit "
             f"{stroke:g} m - margin {margin:g} m)")
    if scenario.space == "legs":
        hint = " Millimetres in a metres column?" if abs(legs[k, i]) > 10 * limit else ""
        raise ScenarioError(
            f"{where}, column 'x{i + 1}': {legs[k, i]:g} m is beyond the stroke; {valid} "
            f"({int(over.sum())} values exceed it).{hint}"
        )
    alpha, beta, h = values[k]
    hint = (" Millimetres in the h column (metres)?" if abs(h) > 10 * limit
            else " Degrees in an alpha/beta column (radians)?"
            if max(abs(alpha), abs(beta)) > 0.5 else "")
    raise ScenarioError(
        f"{where}: the pose alpha = {alpha:g} rad, beta = {beta:g} rad, h = {h:g} m puts "
        f"leg {i + 1} at {legs[k, i]:g} m, beyond the stroke; {valid}.{hint}"
    )


def _channel_list(space: str, channels: str | Iterable[str] | None) -> tuple[str, ...]:
    if space not in SPACES:
        raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
    valid = CHANNELS[space]
    if channels is None:
        return ("h",) if space == "pose" else valid
    if isinstance(channels, str):
        names: tuple[str, ...] = (channels,)
    elif isinstance(channels, (list, tuple)) and all(isinstance(c, str) for c in channels):
        names = tuple(channels)
    else:
        raise ScenarioError(
            f"channels must be a name or a list of names of {', '.join(valid)}, got "
            f"{channels!r}"
        )
    if not names:
        raise ScenarioError(f"channels must name at least one of {', '.join(valid)}")
    for ch in names:
        if ch not in valid:
            raise ScenarioError(unknown_choice(f"{space} channel", str(ch), valid))
    if len(set(names)) != len(names):
        raise ScenarioError(f"channels must not repeat, got {names!r}")
    return names


def _columns(space: str, channels: Iterable[str]) -> list[int]:
    return [CHANNELS[space].index(ch) for ch in channels]


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else repr(value)
