"""Waveform generators and the constructors of the built-in scenario types.

The constructors :func:`square_wave`, :func:`sine`, :func:`steps`, :func:`multisine` and
:func:`random_smooth` build a :class:`~pneuma_gym.scenarios.core.Scenario` around one of the
private generator functions here (``_*_gen``: ``generator(t, *, space, radius, **params) ->
(N, 3)``), which also include the roll-pitch tilt, the tilt-plus-heave sines and the
linear interpolation of sampled data used by :mod:`pneuma_gym.scenarios.files`.
:func:`seed_split` tells the training seeds of ``random-smooth`` from the held-out ones.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal

import numpy as np

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.kinematics import DEFAULT_HALF_STROKE
from pneuma_gym.scenarios.core import (
    _UNITS,
    EVAL_SEED_START,
    Scenario,
    Space,
    _channel_list,
    _columns,
    _fmt,
    _number,
)

_EDGE_TOL = 1e-9  # in periods/steps: a sample at a nominal switching time takes the new value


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


def _tilt_heave_gen(
    t: np.ndarray, *, space: str, radius: float, tilt_channel: str, tilt_amplitude_rad: float,
    tilt_frequency_hz: float, h_amplitude_m: float, h_frequency_hz: float,
) -> np.ndarray:
    """Tilt about one axis plus heave, two zero-phase sines.

    Parameters
    ----------
    t
        Sample times, s, shape ``(N,)``.
    space
        Must be ``"pose"``.
    radius
        Platform radius, m (unused: the demand is a pose).
    tilt_channel
        ``"alpha"`` (roll) or ``"beta"`` (pitch).
    tilt_amplitude_rad, tilt_frequency_hz
        ``tilt = tilt_amplitude_rad sin(2 pi tilt_frequency_hz t)``, rad and Hz (> 0).
    h_amplitude_m, h_frequency_hz
        ``h = h_amplitude_m sin(2 pi h_frequency_hz t)``, m and Hz (> 0).

    Returns
    -------
    numpy.ndarray
        ``(N, 3)`` pose ``(alpha rad, beta rad, h m)``; the other tilt channel is 0.

    Raises
    ------
    ScenarioError
        Leg space, an unknown tilt channel, or a non-finite or non-positive parameter.
    """
    del radius
    if space != "pose":
        raise ScenarioError("the tilt-heave generator works in pose space")
    if tilt_channel not in ("alpha", "beta"):
        raise ScenarioError(unknown_choice("tilt_channel", str(tilt_channel), ("alpha", "beta")))
    a = _number("tilt_amplitude_rad", tilt_amplitude_rad)
    fa = _number("tilt_frequency_hz", tilt_frequency_hz, positive=True)
    ah = _number("h_amplitude_m", h_amplitude_m)
    fh = _number("h_frequency_hz", h_frequency_hz, positive=True)
    out = np.zeros((t.shape[0], 3))
    out[:, 0 if tilt_channel == "alpha" else 1] = a * np.sin(2.0 * np.pi * fa * t)
    out[:, 2] = ah * np.sin(2.0 * np.pi * fh * t)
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
    t: np.ndarray, *, space: str, radius: float, t_data: np.ndarray, values_data: np.ndarray,
    data_lines: np.ndarray | None = None,
) -> np.ndarray:
    """Linear interpolation of the rows ``(t_data, values_data)``; ``data_lines`` (the
    file line of each row, for the messages of the stroke check) is not used here."""
    del space, radius, data_lines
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

    Parameters
    ----------
    amplitude : float
        rad for alpha/beta, m for h and legs.
    frequency_hz : float
        Hz (> 0).
    duration_s : float
        s.
    space : Space
        ``"pose"`` or ``"legs"``.
    channels : str | Sequence[str] | None
        driven channel(s); default ``"h"`` in pose space, all legs in leg space.
        The other channels stay at 0.
    offset : float
        added to the driven channels, same unit as ``amplitude``.
    name, description, source
        metadata.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.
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

    Parameters
    ----------
    amplitude : float
        rad for alpha/beta, m for h and legs.
    frequency_hz : float
        Hz (> 0).
    duration_s : float
        s.
    space, channels, offset
        as :func:`square_wave`.
    phase_rad : float
        phase at ``t = 0``, rad.
    name, description, source
        metadata.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.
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

    Parameters
    ----------
    levels : Sequence[float]
        values (rad for alpha/beta, m for h and legs); the last is held beyond
        ``len(levels) * step_s``.
    step_s : float
        time per level, s.
    duration_s : float | None
        s; default ``len(levels) * step_s`` (overriding ``levels`` later does
        not change the duration).
    space, channels
        as :func:`square_wave`.
    name, description, source
        metadata.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.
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

    Parameters
    ----------
    components : Sequence[Sequence[Any] | Mapping[str, Any]]
        ``(channel, amplitude, frequency_hz[, phase_rad])`` tuples, or tables
        with those keys (TOML). Amplitude in rad for alpha/beta, m for h and legs.
    duration_s : float
        s.
    space : Space
        ``"pose"`` or ``"legs"``.
    name, description, source
        metadata.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.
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

    Parameters
    ----------
    seed : int
        integer >= 0.
    duration_s : float
        s.
    n_components : int
        sines per channel.
    min_frequency_hz, cutoff_hz : float
        frequency band, Hz.
    h_amplitude_m : float
        bound on |h|, m.
    tilt_amplitude_rad : float
        bound on |alpha| and |beta|, rad.
    ramp_s : float
        fade-in time, s (0 = none).
    leg_bound_m : float
        legs stay within this, m.
    name, description, source
        metadata.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.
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
    """``"train"`` for ``random-smooth`` seeds below :data:`EVAL_SEED_START`, else ``"eval"``.

    Parameters
    ----------
    seed : int
        A ``random-smooth`` seed, >= 0.

    Returns
    -------
    {"train", "eval"}
        ``"train"`` below :data:`EVAL_SEED_START` (1000), ``"eval"`` from there on.

    Raises
    ------
    ScenarioError
        If ``seed`` is not an integer >= 0.
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ScenarioError(f"seed must be an integer >= 0, got {seed!r}")
    return "train" if seed < EVAL_SEED_START else "eval"
