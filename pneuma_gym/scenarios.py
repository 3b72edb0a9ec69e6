"""Demand trajectories for closed-loop rollouts: the paper's cases, test signals, files.

Conventions
-----------
Spaces
    A :class:`Scenario` is defined either in ``"pose"`` space, channels
    ``(alpha, beta, h)`` = (rad, rad, m), or in ``"legs"`` space, channels ``(x1, x2, x3)``
    in m. Leg positions are measured from mid-stroke (0 = mid-stroke, + = rod extends), as
    in :mod:`pneuma_gym.kinematics`. Pose scenarios are mapped to leg demands with
    :func:`~pneuma_gym.kinematics.inverse` (Eq. 11), leg scenarios to poses with
    :func:`~pneuma_gym.kinematics.forward` (Eq. 10), using the platform radius passed to
    :meth:`Scenario.sample`.
Time grid
    ``Scenario.sample(dt)`` returns ``N = round(duration_s / dt)`` samples at ``t_k = k dt``,
    ``k = 0 .. N-1``: the demand at the *start* of each control tick, held during the tick.
    The pistons start at mid-stroke, so a demand that is non-zero at ``t = 0`` is a step at
    ``t = 0`` (as in the paper's square waves).
Channels not driven by a generator
    are held at 0 (level plate at mid-height, or leg at mid-stroke).
Amplitudes
    The built-in deterministic scenarios keep every leg within +-30 mm, the range the
    paper used "to mitigate the influence of friction" (Sec. 5.2); ``random-smooth`` keeps
    the legs within +-45 mm by construction (parameter ``leg_bound_m``).
Validation
    Every sample is checked: a non-finite demand, or a leg demand beyond
    ``stroke_limit_m - margin_m`` (default: half-stroke 0.05 m, margin 0), raises
    :class:`~pneuma_gym.errors.ScenarioError` naming the leg, the time, the value and the
    excess.
Named scenarios
    :data:`SCENARIOS` (see :func:`list_scenarios`); :func:`get_scenario` takes overrides of
    ``duration_s`` and of the generator parameters (``Scenario.params``), e.g.
    ``get_scenario("paper-heave", duration_s=40)``, ``get_scenario("random-smooth", seed=3)``.
    ``random-smooth`` seeds ``0 .. 999`` are for training, seeds ``>= 1000`` for held-out
    evaluation (:data:`EVAL_SEED_START`, :func:`seed_split`).
User scenarios
    :func:`square_wave`, :func:`sine`, :func:`steps`, :func:`multisine`,
    :func:`random_smooth`, :func:`from_arrays`, :func:`from_csv`, :func:`from_toml`, and
    :func:`resolve` (a name, a ``.toml``/``.csv`` path or a :class:`Scenario`).
"""

from __future__ import annotations

import csv
import inspect
import math
import numbers
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.kinematics import DEFAULT_HALF_STROKE, DEFAULT_RADIUS, forward, inverse

__all__ = [
    "CHANNELS",
    "EVAL_SEED_START",
    "SCENARIOS",
    "SPACES",
    "Demand",
    "Scenario",
    "from_arrays",
    "from_csv",
    "from_toml",
    "get_scenario",
    "list_scenarios",
    "multisine",
    "random_smooth",
    "resolve",
    "seed_split",
    "sine",
    "square_wave",
    "steps",
]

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
_EDGE_TOL = 1e-9  # in periods/steps: a sample at a nominal switching time takes the new value


# =========================================================================== containers


@dataclass(frozen=True, eq=False)
class Demand:
    """A sampled demand, ready for a rollout. Arrays are read-only.

    Attributes:
        t: sample times ``k dt``, s, shape ``(N,)``.
        legs: leg demands from mid-stroke, m, shape ``(N, 3)``.
        pose: pose demands ``(alpha rad, beta rad, h m)``, shape ``(N, 3)``; for leg-space
            scenarios computed with forward kinematics.
        dt: sample interval, s.
        radius: platform radius used for the kinematics, m.
        scenario: name of the scenario that produced it.
        space: the scenario's own space (``"pose"`` or ``"legs"``).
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

    Attributes:
        name: registry or user name.
        description: one line on what it is (units included).
        source: where it comes from, e.g. ``"Huang et al. 2024, Sec. 5.2"``.
        duration_s: length, s.
        space: ``"pose"`` (alpha rad, beta rad, h m) or ``"legs"`` (x1, x2, x3 in m).
        generator: ``generator(t, *, space, radius, **params) -> (N, 3)`` in ``space``.
        params: the generator's keyword parameters (read-only); each key can be overridden
            with :meth:`with_overrides`.

    The generator is evaluated once at ``t = 0`` on construction, so bad parameters fail
    early. Equality is identity (parameters may hold arrays).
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

        Raises:
            ScenarioError: for an unknown key (listing the valid ones) or an invalid value.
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

        Args:
            dt: control interval, s. ``N = round(duration_s / dt)`` samples at ``k dt``.
            radius: platform radius for the kinematics, m (default ``Geometry().radius``).
            margin_m: keep every leg demand within ``stroke_limit_m - margin_m``, m.
            stroke_limit_m: leg limit ``|x_i|`` from mid-stroke, m (default half-stroke).

        Returns:
            A :class:`Demand` with ``t`` (N,), ``legs`` (N, 3) and ``pose`` (N, 3).

        Raises:
            ScenarioError: non-finite demand, or a leg demand beyond the limit (the message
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


def _channel_list(space: str, channels: str | Iterable[str] | None) -> tuple[str, ...]:
    if space not in SPACES:
        raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
    valid = CHANNELS[space]
    if channels is None:
        return ("h",) if space == "pose" else valid
    names = (channels,) if isinstance(channels, str) else tuple(channels)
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


# =========================================================================== generators


def _square_gen(
    t: np.ndarray, *, space: str, radius: float, channels: Sequence[str], amplitude: float,
    frequency_hz: float, offset: float,
) -> np.ndarray:
    del radius
    a = _number("amplitude", amplitude)
    f = _number("frequency_hz", frequency_hz, positive=True)
    off = _number("offset", offset)
    cols = _columns(space, _channel_list(space, channels))
    half_periods = np.floor(2.0 * f * t + _EDGE_TOL)
    wave = off + a * np.where(half_periods % 2.0 == 0.0, 1.0, -1.0)
    out = np.zeros((t.shape[0], 3))
    out[:, cols] = wave[:, None]
    return out


def _sine_gen(
    t: np.ndarray, *, space: str, radius: float, channels: Sequence[str], amplitude: float,
    frequency_hz: float, phase_rad: float, offset: float,
) -> np.ndarray:
    del radius
    a = _number("amplitude", amplitude)
    f = _number("frequency_hz", frequency_hz, positive=True)
    ph = _number("phase_rad", phase_rad)
    off = _number("offset", offset)
    cols = _columns(space, _channel_list(space, channels))
    out = np.zeros((t.shape[0], 3))
    out[:, cols] = (off + a * np.sin(2.0 * np.pi * f * t + ph))[:, None]
    return out


def _levels(levels: Any) -> tuple[float, ...]:
    if isinstance(levels, (str, Mapping)) or not isinstance(levels, Iterable):
        raise ScenarioError(f"levels must be a sequence of numbers, got {levels!r}")
    lv = tuple(_number("levels[]", v) for v in levels)
    if not lv:
        raise ScenarioError("levels must hold at least one value")
    return lv


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else repr(value)


def _steps_gen(
    t: np.ndarray, *, space: str, radius: float, channels: Sequence[str],
    levels: Sequence[float], step_s: float,
) -> np.ndarray:
    del radius
    lv = np.array(_levels(levels))
    dur = _number("step_s", step_s, positive=True)
    cols = _columns(space, _channel_list(space, channels))
    idx = np.clip(np.floor(t / dur + _EDGE_TOL).astype(np.int64), 0, lv.size - 1)
    out = np.zeros((t.shape[0], 3))
    out[:, cols] = lv[idx][:, None]
    return out


def _components(components: Any) -> list[tuple[str, float, float, float]]:
    if isinstance(components, (str, Mapping)) or not isinstance(components, Iterable):
        raise ScenarioError(
            "components must be a sequence of (channel, amplitude, frequency_hz[, phase_rad]) "
            f"or of tables with those keys, got {components!r}"
        )
    out = []
    for comp in components:
        if isinstance(comp, Mapping):
            keys = ("channel", "amplitude", "frequency_hz", "phase_rad")
            for key in comp:
                if key not in keys:
                    raise ScenarioError(unknown_choice("multisine component key", key, keys))
            try:
                ch, a, f = comp["channel"], comp["amplitude"], comp["frequency_hz"]
            except KeyError as exc:
                raise ScenarioError(f"multisine component {comp!r} lacks {exc}") from None
            ph = comp.get("phase_rad", 0.0)
        else:
            comp = tuple(comp)
            if len(comp) not in (3, 4):
                raise ScenarioError(
                    "a multisine component is (channel, amplitude, frequency_hz[, phase_rad]), "
                    f"got {comp!r}"
                )
            ch, a, f = comp[:3]
            ph = comp[3] if len(comp) == 4 else 0.0
        out.append((
            str(ch), _number("amplitude", a), _number("frequency_hz", f, positive=True),
            _number("phase_rad", ph),
        ))
    return out


def _multisine_gen(
    t: np.ndarray, *, space: str, radius: float, components: Any
) -> np.ndarray:
    del radius
    out = np.zeros((t.shape[0], 3))
    for ch, a, f, ph in _components(components):
        (col,) = _columns(space, _channel_list(space, ch))
        out[:, col] += a * np.sin(2.0 * np.pi * f * t + ph)
    return out


def _tilt_gen(
    t: np.ndarray, *, space: str, radius: float, amplitude_rad: float,
    frequency_alpha_hz: float, frequency_beta_hz: float, h_m: float,
) -> np.ndarray:
    del radius
    if space != "pose":
        raise ScenarioError("the roll-pitch generator works in pose space")
    a = _number("amplitude_rad", amplitude_rad)
    fa = _number("frequency_alpha_hz", frequency_alpha_hz, positive=True)
    fb = _number("frequency_beta_hz", frequency_beta_hz, positive=True)
    h = _number("h_m", h_m)
    out = np.empty((t.shape[0], 3))
    out[:, 0] = a * np.sin(2.0 * np.pi * fa * t)
    out[:, 1] = a * np.sin(2.0 * np.pi * fb * t)
    out[:, 2] = h
    return out


def _leg_bound(ah: float, aa: float, ab: float, radius: float) -> float:
    """Largest |leg| over all poses with |alpha| <= aa, |beta| <= ab, |h| <= ah (m)."""
    q1 = math.tan(ab) / math.cos(aa)
    q2 = math.tan(aa)
    return ah + radius * max(q1, 0.5 * q1 + 0.5 * math.sqrt(3.0) * q2)


def _random_smooth_gen(
    t: np.ndarray, *, space: str, radius: float, seed: int, n_components: int,
    min_frequency_hz: float, cutoff_hz: float, h_amplitude_m: float,
    tilt_amplitude_rad: float, ramp_s: float, leg_bound_m: float,
) -> np.ndarray:
    if space != "pose":
        raise ScenarioError("the random-smooth generator works in pose space")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ScenarioError(f"seed must be an integer >= 0, got {seed!r}")
    if (
        isinstance(n_components, bool) or not isinstance(n_components, numbers.Integral)
        or n_components < 1
    ):
        raise ScenarioError(f"n_components must be an integer >= 1, got {n_components!r}")
    f_lo = _number("min_frequency_hz", min_frequency_hz, positive=True)
    f_hi = _number("cutoff_hz", cutoff_hz, positive=True)
    if f_hi < f_lo:
        raise ScenarioError(f"cutoff_hz = {f_hi} must be >= min_frequency_hz = {f_lo}")
    ah = _number("h_amplitude_m", h_amplitude_m, nonneg=True)
    at = _number("tilt_amplitude_rad", tilt_amplitude_rad, nonneg=True)
    if at >= 0.5 * math.pi:
        raise ScenarioError(f"tilt_amplitude_rad must be < pi/2, got {at}")
    ramp = _number("ramp_s", ramp_s, nonneg=True)
    bound = _number("leg_bound_m", leg_bound_m, positive=True)

    # Draws, in a fixed order: channel (alpha, beta, h) x (frequency, weight, phase) x k.
    u = np.random.default_rng(int(seed)).random((3, 3, int(n_components)))
    freq = f_lo + (f_hi - f_lo) * u[:, 0]
    weight = 0.2 + 0.8 * u[:, 1]
    phase = 2.0 * np.pi * u[:, 2]
    # Shrink all amplitudes by one factor if the worst-case leg would exceed the bound.
    scale = 1.0
    if _leg_bound(ah, at, at, radius) > bound:
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _leg_bound(mid * ah, mid * at, mid * at, radius) <= bound else (
                lo, mid
            )
        scale = lo
    amp = scale * np.array([at, at, ah])
    waves = np.sin(2.0 * np.pi * freq[None] * t[:, None, None] + phase[None])  # (N, 3, K)
    out = amp * (waves * weight[None]).sum(axis=-1) / weight.sum(axis=-1)
    if ramp > 0.0:
        x = np.clip(t / ramp, 0.0, 1.0)
        out *= (x * x * (3.0 - 2.0 * x))[:, None]
    return out


def _interp_gen(
    t: np.ndarray, *, space: str, radius: float, t_data: np.ndarray, values_data: np.ndarray
) -> np.ndarray:
    del space, radius
    td = np.asarray(t_data, dtype=float)
    vd = np.asarray(values_data, dtype=float)
    return np.column_stack([np.interp(t, td, vd[:, i]) for i in range(3)])


# =========================================================================== constructors


def _describe_channels(space: str, channels: Sequence[str]) -> str:
    units = {_UNITS[c] for c in channels}
    unit = units.pop() if len(units) == 1 else "SI"
    return f"{', '.join(channels)} ({unit})"


def square_wave(
    amplitude: float,
    frequency_hz: float,
    duration_s: float,
    *,
    space: Space = "pose",
    channels: str | Sequence[str] | None = None,
    offset: float = 0.0,
    name: str = "square",
    description: str | None = None,
    source: str = "user",
) -> Scenario:
    """Square wave ``offset +- amplitude`` that starts high at ``t = 0``.

    The value is ``offset + amplitude`` on ``[0, 1/(2f))``, ``offset - amplitude`` on
    ``[1/(2f), 1/f)``, and so on; a negative amplitude starts low.

    Args:
        amplitude: rad for alpha/beta, m for h and legs.
        frequency_hz: Hz (> 0).
        duration_s: s.
        space: ``"pose"`` or ``"legs"``.
        channels: driven channel(s); default ``"h"`` in pose space, all legs in leg space.
            The other channels stay at 0.
        offset: added to the driven channels, same unit as ``amplitude``.
        name, description, source: metadata.
    """
    ch = _channel_list(space, channels)
    return Scenario(
        name=name,
        description=description
        or f"square wave +-{_fmt(amplitude)} at {_fmt(frequency_hz)} Hz on "
        f"{_describe_channels(space, ch)}",
        source=source,
        duration_s=duration_s,
        space=space,
        generator=_square_gen,
        params={"channels": ch, "amplitude": amplitude, "frequency_hz": frequency_hz,
                "offset": offset},
    )


def sine(
    amplitude: float,
    frequency_hz: float,
    duration_s: float,
    *,
    space: Space = "pose",
    channels: str | Sequence[str] | None = None,
    offset: float = 0.0,
    phase_rad: float = 0.0,
    name: str = "sine",
    description: str | None = None,
    source: str = "user",
) -> Scenario:
    """Sine ``offset + amplitude sin(2 pi f t + phase_rad)`` on the given channel(s).

    Args:
        amplitude: rad for alpha/beta, m for h and legs.
        frequency_hz: Hz (> 0).
        duration_s: s.
        space, channels, offset: as :func:`square_wave`.
        phase_rad: phase at ``t = 0``, rad.
        name, description, source: metadata.
    """
    ch = _channel_list(space, channels)
    return Scenario(
        name=name,
        description=description
        or f"sine {_fmt(amplitude)} at {_fmt(frequency_hz)} Hz on {_describe_channels(space, ch)}",
        source=source,
        duration_s=duration_s,
        space=space,
        generator=_sine_gen,
        params={"channels": ch, "amplitude": amplitude, "frequency_hz": frequency_hz,
                "phase_rad": phase_rad, "offset": offset},
    )


def steps(
    levels: Sequence[float],
    step_s: float,
    *,
    duration_s: float | None = None,
    space: Space = "pose",
    channels: str | Sequence[str] | None = None,
    name: str = "steps",
    description: str | None = None,
    source: str = "user",
) -> Scenario:
    """Piecewise-constant demand: ``levels[j]`` on ``[j step_s, (j+1) step_s)``.

    Args:
        levels: values (rad for alpha/beta, m for h and legs); the last is held beyond
            ``len(levels) * step_s``.
        step_s: time per level, s.
        duration_s: s; default ``len(levels) * step_s`` (overriding ``levels`` later does
            not change the duration).
        space, channels: as :func:`square_wave`.
        name, description, source: metadata.
    """
    ch = _channel_list(space, channels)
    lv = _levels(levels)
    if duration_s is None:
        duration_s = len(lv) * _number("step_s", step_s, positive=True)
    return Scenario(
        name=name,
        description=description
        or f"steps {', '.join(f'{v:g}' for v in lv)} every {_fmt(step_s)} s on "
        f"{_describe_channels(space, ch)}",
        source=source,
        duration_s=duration_s,
        space=space,
        generator=_steps_gen,
        params={"channels": ch, "levels": lv, "step_s": step_s},
    )


def multisine(
    components: Sequence[Sequence[Any] | Mapping[str, Any]],
    duration_s: float,
    *,
    space: Space = "pose",
    name: str = "multisine",
    description: str | None = None,
    source: str = "user",
) -> Scenario:
    """Sum of sines: each component adds ``amplitude sin(2 pi f t + phase_rad)`` to a channel.

    Args:
        components: ``(channel, amplitude, frequency_hz[, phase_rad])`` tuples, or tables
            with those keys (TOML). Amplitude in rad for alpha/beta, m for h and legs.
        duration_s: s.
        space: ``"pose"`` or ``"legs"``.
        name, description, source: metadata.
    """
    comps = tuple(_components(components))
    for ch, *_ in comps:
        _channel_list(space, ch)
    return Scenario(
        name=name,
        description=description
        or "multisine " + "; ".join(f"{c}: {a:g} at {f:g} Hz" for c, a, f, _ in comps),
        source=source,
        duration_s=duration_s,
        space=space,
        generator=_multisine_gen,
        params={"components": comps},
    )


def random_smooth(
    seed: int = 0,
    duration_s: float = 20.0,
    *,
    n_components: int = 5,
    min_frequency_hz: float = 0.05,
    cutoff_hz: float = 0.5,
    h_amplitude_m: float = 0.02,
    tilt_amplitude_rad: float = math.radians(10.0),
    ramp_s: float = 1.0,
    leg_bound_m: float = round(DEFAULT_HALF_STROKE - 0.005, 9),
    name: str = "random-smooth",
    description: str | None = None,
    source: str = "pneuma-gym",
) -> Scenario:
    """Random smooth pose trajectory, reproducible from ``seed``.

    Distribution: each pose channel (alpha, beta, h) is
    ``A_c * sum_k w_k sin(2 pi f_k t + phi_k) / sum_k w_k`` with ``n_components`` terms,
    ``f_k ~ U[min_frequency_hz, cutoff_hz]``, ``w_k ~ U[0.2, 1]``, ``phi_k ~ U[0, 2 pi)``,
    drawn independently per channel from ``numpy.random.default_rng(seed)``. So
    ``|alpha|, |beta| <= tilt_amplitude_rad`` and ``|h| <= h_amplitude_m`` at all times.
    The trajectory is multiplied by a smoothstep fade-in over ``ramp_s`` so it starts at the
    level mid-stroke pose with zero velocity. If the worst case of those bounds could put a
    leg beyond ``+-leg_bound_m`` (for the radius given to ``sample``), all three amplitudes
    are scaled down by one common factor, so the legs stay inside by construction (defaults:
    worst case 40.1 mm, bound 45 mm: no scaling).

    The signal is an analytic function of t: the same seed and parameters give identical
    samples for any ``dt``, and a longer ``duration_s`` extends rather than changes it.
    Seeds ``0 .. 999`` are the training set, seeds ``>= 1000`` (:data:`EVAL_SEED_START`)
    are held out for evaluation.

    Args:
        seed: integer >= 0.
        duration_s: s.
        n_components: sines per channel.
        min_frequency_hz, cutoff_hz: frequency band, Hz.
        h_amplitude_m: bound on |h|, m.
        tilt_amplitude_rad: bound on |alpha| and |beta|, rad.
        ramp_s: fade-in time, s (0 = none).
        leg_bound_m: legs stay within this, m.
        name, description, source: metadata.
    """
    return Scenario(
        name=name,
        description=description
        or (
            f"random smooth pose: {_fmt(n_components)} random-phase sines "
            f"per channel in [{_fmt(min_frequency_hz)}, {_fmt(cutoff_hz)}] Hz, "
            f"|h| <= {_fmt(h_amplitude_m)} m, |alpha|, |beta| <= {_fmt(tilt_amplitude_rad)} rad, "
            f"legs within +-{_fmt(leg_bound_m)} m; smoothstep fade-in over {_fmt(ramp_s)} s; "
            f"seeds < {EVAL_SEED_START} train, >= {EVAL_SEED_START} evaluation"
        ),
        source=source,
        duration_s=duration_s,
        space="pose",
        generator=_random_smooth_gen,
        params={
            "seed": seed, "n_components": n_components, "min_frequency_hz": min_frequency_hz,
            "cutoff_hz": cutoff_hz, "h_amplitude_m": h_amplitude_m,
            "tilt_amplitude_rad": tilt_amplitude_rad, "ramp_s": ramp_s,
            "leg_bound_m": leg_bound_m,
        },
    )


def seed_split(seed: int) -> Literal["train", "eval"]:
    """``"train"`` for ``random-smooth`` seeds below :data:`EVAL_SEED_START`, else ``"eval"``."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ScenarioError(f"seed must be an integer >= 0, got {seed!r}")
    return "train" if seed < EVAL_SEED_START else "eval"


def _check_time(t: np.ndarray, where: Callable[[int], str]) -> None:
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        raise ScenarioError(f"time is not finite at {where(i)}: {t[i]}")
    if abs(t[0]) > 1e-9:
        raise ScenarioError(
            f"time must start at 0 s, got {t[0]} s at {where(0)}; shift it (t - t[0])"
        )
    step = np.diff(t)
    if (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        raise ScenarioError(
            f"time must be strictly increasing: t = {t[i]} s at {where(i)} follows "
            f"t = {t[i - 1]} s at {where(i - 1)}"
        )


def from_arrays(
    t: ArrayLike,
    values: ArrayLike,
    space: Space,
    *,
    duration_s: float | None = None,
    name: str = "arrays",
    description: str | None = None,
    source: str = "user arrays",
) -> Scenario:
    """A scenario from samples, linearly interpolated onto the control grid.

    Args:
        t: sample times, s, shape ``(M,)``, ``M >= 2``, starting at 0, strictly increasing.
        values: shape ``(M, 3)``: ``(alpha rad, beta rad, h m)`` for ``space="pose"``,
            ``(x1, x2, x3)`` in m for ``"legs"``.
        space: ``"pose"`` or ``"legs"``.
        duration_s: s; default ``t[-1]``. Beyond ``t[-1]`` the last value is held.
        name, description, source: metadata.
    """
    return _from_arrays(t, values, space, duration_s, name, description, source,
                        where=lambda i: f"index {i}")


def _from_arrays(
    t: ArrayLike, values: ArrayLike, space: str, duration_s: float | None, name: str,
    description: str | None, source: str, where: Callable[[int], str],
) -> Scenario:
    if space not in SPACES:
        raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
    t = np.array(t, dtype=float)
    values = np.array(values, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ScenarioError(f"t must have shape (M,) with M >= 2, got shape {t.shape}")
    if values.shape != (t.shape[0], 3):
        raise ScenarioError(
            f"values must have shape ({t.shape[0]}, 3) ({', '.join(CHANNELS[space])}), "
            f"got {values.shape}"
        )
    _check_time(t, where)
    bad = ~np.isfinite(values)
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise ScenarioError(
            f"{CHANNELS[space][i]} is not finite at {where(int(k))}: {values[k, i]}"
        )
    t.setflags(write=False)
    values.setflags(write=False)
    return Scenario(
        name=name,
        description=description
        or f"{t.shape[0]} samples of {', '.join(CHANNELS[space])}, linear interpolation",
        source=source,
        duration_s=float(t[-1]) if duration_s is None else duration_s,
        space=space,  # type: ignore[arg-type]
        generator=_interp_gen,
        params={"t_data": t, "values_data": values},
    )


_CSV_HEADERS = {("t", *CHANNELS["pose"]): "pose", ("t", *CHANNELS["legs"]): "legs"}


def from_csv(
    path: str | Path,
    space: Space | None = None,
    *,
    duration_s: float | None = None,
    name: str | None = None,
    description: str | None = None,
    source: str | None = None,
) -> Scenario:
    """A scenario from a CSV file, linearly interpolated onto the control grid.

    The header is ``t,alpha,beta,h`` (pose: s, rad, rad, m) or ``t,x1,x2,x3`` (legs: s, m);
    blank lines and lines starting with ``#`` are skipped. Time starts at 0 and strictly
    increases; the scenario lasts until the last time (``duration_s`` overrides; beyond
    the data the last value is held). :meth:`Demand.to_csv` writes this format.

    Args:
        path: CSV file.
        space: ``"pose"`` or ``"legs"``; default taken from the header; if given it must
            match the header.
        duration_s: s; default the last time in the file.
        name: default the file stem. description, source: metadata (source defaults to
            the path).

    Raises:
        ScenarioError: missing file, wrong header, wrong column count, a non-number,
            non-finite values, time not starting at 0 or not strictly increasing (the
            message gives the line number).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"demand file {str(path)!r} does not exist") from None
    rows: list[tuple[int, list[str]]] = [
        (n, [cell.strip() for cell in row])
        for n, row in enumerate(csv.reader(text.splitlines()), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    expected = " or ".join(f"'{','.join(h)}' ({s})" for h, s in _CSV_HEADERS.items())
    if not rows:
        raise ScenarioError(f"{path}: empty file; the header must be {expected}")
    header_line, header = rows[0]
    file_space = _CSV_HEADERS.get(tuple(header))
    if file_space is None:
        raise ScenarioError(
            f"{path}, line {header_line}: header {','.join(header)!r} is not {expected}"
        )
    if space is not None and space != file_space:
        if space not in SPACES:
            raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
        raise ScenarioError(
            f"{path}: space={space!r} was requested but the header "
            f"{','.join(header)!r} is {file_space!r} space"
        )
    lines = []
    data = np.empty((len(rows) - 1, 4))
    for j, (n, row) in enumerate(rows[1:]):
        if len(row) != 4:
            raise ScenarioError(f"{path}, line {n}: expected 4 values, got {len(row)}")
        for col, cell in enumerate(row):
            try:
                data[j, col] = float(cell)
            except ValueError:
                raise ScenarioError(
                    f"{path}, line {n}, column {header[col]!r}: {cell!r} is not a number"
                ) from None
        lines.append(n)
    if data.shape[0] < 2:
        raise ScenarioError(f"{path}: needs at least 2 data rows, got {data.shape[0]}")
    return _from_arrays(
        data[:, 0], data[:, 1:], file_space, duration_s, name or path.stem,
        description, source or str(path), where=lambda i: f"{path}, line {lines[i]}",
    )


# =========================================================================== TOML

_ANGLES = {"alpha", "beta"}
_UNIT_ALIASED = ("amplitude", "offset", "levels")


def _apply_unit_aliases(table: dict[str, Any], where: str) -> None:
    """``amplitude_m`` / ``amplitude_rad`` / ``amplitude_deg`` (and offset, levels) -> SI."""
    space = table.get("space", "pose")
    try:
        channels = _channel_list(space, table.get("channels"))
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    angles = set(channels) <= _ANGLES
    lengths = not set(channels) & _ANGLES
    for base in _UNIT_ALIASED:
        for suffix, ok, factor in (("_m", lengths, 1.0), ("_rad", angles, 1.0),
                                   ("_deg", angles, math.pi / 180.0)):
            key = base + suffix
            if key not in table:
                continue
            if not ok:
                hint = (
                    "angle channels: use _rad or _deg" if angles
                    else "length channels: use _m" if lengths
                    else f"mixed units: use {base} in SI units"
                )
                raise ScenarioError(
                    f"{where}: {key} does not fit channels {', '.join(channels)} ({hint})"
                )
            if base in table:
                raise ScenarioError(f"{where}: give either {base} or {key}, not both")
            value = table.pop(key)
            if base == "levels" and isinstance(value, list):
                table[base] = [v * factor if isinstance(v, (int, float)) else v for v in value]
            else:
                table[base] = value * factor if isinstance(value, (int, float)) else value


_TOML_TYPES: dict[str, Callable[..., Scenario]] = {
    "square": square_wave,
    "sine": sine,
    "steps": steps,
    "multisine": multisine,
    "random-smooth": random_smooth,
    "csv": from_csv,
}


def from_toml(path: str | Path) -> Scenario:
    """A scenario described by a TOML table.

    ``type`` selects the generator; the other keys are the keyword arguments of the
    matching constructor::

        type = "square"            # square | sine | steps | multisine | random-smooth
                                   # | csv | named
        space = "pose"             # optional
        channels = ["h"]           # optional
        amplitude_m = 0.03         # or amplitude (SI), amplitude_rad, amplitude_deg
        frequency_hz = 0.1
        duration_s = 20.0

    ``amplitude``, ``offset`` and ``levels`` accept the unit suffixes ``_m`` (length
    channels), ``_rad`` and ``_deg`` (angle channels). ``type = "csv"`` takes ``path``
    (relative to the TOML file) and the keys of :func:`from_csv`; ``type = "named"`` takes
    ``scenario = "<registry name>"`` plus overrides.

    Raises:
        ScenarioError: missing file, invalid TOML, unknown type or key (with the valid
            choices), missing keys or invalid values.
    """
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from None
    types = (*_TOML_TYPES, "named")
    kind = table.pop("type", None)
    if kind is None:
        raise ScenarioError(f"{path}: missing key 'type'; valid types: {', '.join(types)}")
    if kind not in types:
        raise ScenarioError(f"{path}: " + unknown_choice("scenario type", str(kind), types))
    if kind == "named":
        if "scenario" not in table:
            raise ScenarioError(f"{path}: type 'named' needs key 'scenario' (a registry name)")
        return get_scenario(table.pop("scenario"), **table)
    if kind == "csv":
        if "path" not in table:
            raise ScenarioError(f"{path}: type 'csv' needs key 'path'")
        csv_path = Path(table.pop("path"))
        table["path"] = csv_path if csv_path.is_absolute() else path.parent / csv_path
    if kind in ("square", "sine", "steps"):
        _apply_unit_aliases(table, str(path))
    func = _TOML_TYPES[kind]
    sig = inspect.signature(func)
    valid = list(sig.parameters)
    for key in table:
        if key not in valid:
            raise ScenarioError(f"{path}: " + unknown_choice(f"key for type {kind!r}", key, valid))
    missing = [
        p.name for p in sig.parameters.values()
        if p.default is inspect.Parameter.empty and p.name not in table
    ]
    if missing:
        raise ScenarioError(f"{path}: type {kind!r} needs key(s) {', '.join(missing)}")
    table.setdefault("name", path.stem)
    if kind != "csv":
        table.setdefault("source", str(path))
    return func(**table)


# =========================================================================== registry

_DEG = math.pi / 180.0
_PAPER_51 = "Huang et al. 2024, Sec. 5.1, Fig. 6"


def _paper_single(freq: float, duration: float) -> Scenario:
    periods = freq * duration
    return square_wave(
        0.03, freq, duration, space="legs", channels="x1", name=f"paper-single-{freq:g}",
        description=(
            f"cylinder 1 square +-30 mm at {freq:g} Hz starting at +30 mm, cylinders 2-3 held "
            f"at mid-stroke; {duration:g} s = {periods:g} periods"
        ),
        source=_PAPER_51,
    )


def _registry() -> dict[str, Scenario]:
    items = [
        square_wave(
            0.03, 0.1, 20.0, space="pose", channels="h", name="paper-heave",
            description=(
                "alpha = beta = 0, h square +-30 mm at 0.1 Hz: 0 -> +30 mm at t = 0, -30 mm "
                "at 5 s, +30 at 10 s, -30 at 15 s; 20 s = 2 periods; all legs equal h"
            ),
            source="Huang et al. 2024, Sec. 5.2, Fig. 7",
        ),
        _paper_single(0.1, 20.0),
        _paper_single(0.3, 10.0),
        _paper_single(0.5, 10.0),
        sine(
            0.03, 0.2, 10.0, space="pose", channels="h", name="heave-sine",
            description="alpha = beta = 0, h = 30 mm sin(2 pi 0.2 t); 10 s = 2 periods",
            source="pneuma-gym",
        ),
        Scenario(
            name="roll-pitch",
            description=(
                "differential motion, Lissajous tilt: alpha = 12 deg sin(2 pi 0.2 t), "
                "beta = 12 deg sin(2 pi 0.3 t), h = 0; legs within +-25 mm; 10 s"
            ),
            source=(
                "pneuma-gym; the paper's rig is 2R1T (Sec. 2) but its experiments only use "
                "heave (Sec. 5.2), so differential motion is untested there"
            ),
            duration_s=10.0,
            space="pose",
            generator=_tilt_gen,
            params={"amplitude_rad": 12.0 * _DEG, "frequency_alpha_hz": 0.2,
                    "frequency_beta_hz": 0.3, "h_m": 0.0},
        ),
        steps(
            (0.0, 0.02, -0.01, 0.03, 0.0), 2.0, space="pose", channels="h", name="steps",
            description="alpha = beta = 0, h steps 0 -> 20 -> -10 -> 30 -> 0 mm, 2 s each; 10 s",
            source="pneuma-gym",
        ),
        multisine(
            (
                ("h", 0.010, 0.10), ("h", 0.005, 0.35), ("h", 0.0025, 0.85),
                ("alpha", 6 * _DEG, 0.15), ("alpha", 3 * _DEG, 0.55),
                ("beta", 6 * _DEG, 0.25), ("beta", 3 * _DEG, 0.65),
            ),
            20.0, space="pose", name="multisine",
            description=(
                "zero-phase sines: h 10 mm @ 0.10 Hz + 5 mm @ 0.35 + 2.5 mm @ 0.85; alpha "
                "6 deg @ 0.15 + 3 deg @ 0.55; beta 6 deg @ 0.25 + 3 deg @ 0.65. Frequencies "
                "are distinct prime multiples of 0.05 Hz (no one is a harmonic of another) and "
                "20 s holds whole periods of all; starts at the level pose"
            ),
            source="pneuma-gym",
        ),
        random_smooth(seed=0, duration_s=20.0),
    ]
    return {s.name: s for s in items}


SCENARIOS: Mapping[str, Scenario] = MappingProxyType(_registry())
"""The named scenarios (read-only); see :func:`list_scenarios`."""


def list_scenarios() -> list[str]:
    """Names of the registered scenarios, in registry order."""
    return list(SCENARIOS)


def get_scenario(name: str, **overrides: Any) -> Scenario:
    """A named scenario, optionally with overrides of ``duration_s`` or its parameters.

    Example: ``get_scenario("random-smooth", seed=1003, duration_s=30)``.

    Raises:
        ScenarioError: unknown name or override key (with a suggestion and the valid
            choices), or an invalid override value.
    """
    try:
        base = SCENARIOS[name]
    except (KeyError, TypeError):
        raise ScenarioError(unknown_choice("scenario", str(name), SCENARIOS)) from None
    return base.with_overrides(**overrides) if overrides else base


def resolve(spec: str | Path | Scenario, **overrides: Any) -> Scenario:
    """Accept a :class:`Scenario`, a registry name, or a ``.toml`` / ``.csv`` path."""
    if isinstance(spec, Scenario):
        scenario = spec
    elif isinstance(spec, Path) or (isinstance(spec, str) and spec.endswith((".toml", ".csv"))):
        p = Path(spec)
        scenario = from_toml(p) if p.suffix == ".toml" else from_csv(p)
    elif isinstance(spec, str):
        return get_scenario(spec, **overrides)
    else:
        raise ScenarioError(
            f"scenario must be a name, a .toml/.csv path or a Scenario, got {spec!r}"
        )
    return scenario.with_overrides(**overrides) if overrides else scenario
