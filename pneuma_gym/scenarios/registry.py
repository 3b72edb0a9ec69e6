"""The named scenarios: the paper's cases and the built-in test signals.

:data:`SCENARIOS` maps each name to its :class:`~pneuma_gym.scenarios.core.Scenario`
(read-only, in registry order); :func:`list_scenarios` gives the names and
:func:`get_scenario` a named scenario with overrides of ``duration_s`` and of its generator
parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.scenarios.core import Scenario
from pneuma_gym.scenarios.generators import (
    _tilt_gen,
    _tilt_heave_gen,
    multisine,
    random_smooth,
    sine,
    square_wave,
    steps,
)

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


_DIFFERENTIAL = (
    "pneuma-gym; differential motion (tilt) of the 2R1T platform, which the paper's "
    "experiments (Sec. 5.2, heave only) do not exercise"
)


def _differential() -> list[Scenario]:
    """Single-axis tilts and tilt plus heave; every leg stays within +-30 mm.

    Returns
    -------
    list of Scenario
        ``roll``, ``pitch``, ``pitch-square`` and ``roll-heave``, in that order.
    """
    return [
        sine(
            12.0 * _DEG, 0.2, 10.0, space="pose", channels="alpha", name="roll",
            description=(
                "roll: alpha = 12 deg sin(2 pi 0.2 t), beta = h = 0; legs 2 and 3 move "
                "opposite (+-15.3 mm), leg 1 stays at mid-stroke; 10 s = 2 periods"
            ),
            source=_DIFFERENTIAL,
        ),
        sine(
            10.0 * _DEG, 0.2, 10.0, space="pose", channels="beta", name="pitch",
            description=(
                "pitch: beta = 10 deg sin(2 pi 0.2 t), alpha = h = 0; leg 1 -+14.7 mm against "
                "legs 2 and 3 +-7.3 mm; 10 s = 2 periods"
            ),
            source=_DIFFERENTIAL,
        ),
        square_wave(
            8.0 * _DEG, 0.2, 10.0, space="pose", channels="beta", name="pitch-square",
            description=(
                "pitch squares: beta square +-8 deg at 0.2 Hz starting at +8 deg, alpha = h = "
                "0; leg 1 steps -+11.7 mm, legs 2 and 3 +-5.8 mm; 10 s = 2 periods"
            ),
            source=_DIFFERENTIAL,
        ),
        Scenario(
            name="roll-heave",
            description=(
                "roll plus heave: alpha = 8 deg sin(2 pi 0.25 t), h = 15 mm sin(2 pi 0.1 t), "
                "beta = 0; legs within +-24.6 mm; 10 s (1 heave period, 2.5 roll periods)"
            ),
            source=_DIFFERENTIAL,
            duration_s=10.0,
            space="pose",
            generator=_tilt_heave_gen,
            params={"tilt_channel": "alpha", "tilt_amplitude_rad": 8.0 * _DEG,
                    "tilt_frequency_hz": 0.25, "h_amplitude_m": 0.015, "h_frequency_hz": 0.1},
        ),
    ]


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
        *_differential(),
    ]
    return {s.name: s for s in items}


SCENARIOS: Mapping[str, Scenario] = MappingProxyType(_registry())
"""The named scenarios (read-only); see :func:`list_scenarios`."""


def list_scenarios() -> list[str]:
    """Names of the registered scenarios, in registry order.

    Returns
    -------
    list of str
        The names, e.g. ``"paper-heave"``.
    """
    return list(SCENARIOS)


def get_scenario(name: str, /, **overrides: Any) -> Scenario:
    """A named scenario, optionally with overrides of ``duration_s`` or its parameters.

    Example: ``get_scenario("random-smooth", seed=1003, duration_s=30)``.

    Parameters
    ----------
    name : str
        A name of :data:`SCENARIOS` (:func:`list_scenarios`).
    **overrides
        ``duration_s`` (s) and/or the scenario's generator parameters.

    Returns
    -------
    Scenario
        The registered scenario, or a copy with the overrides.

    Raises
    ------
    ScenarioError
        unknown name or override key (with a suggestion and the valid
        choices), or an invalid override value.
    """
    try:
        base = SCENARIOS[name]
    except (KeyError, TypeError):
        raise ScenarioError(unknown_choice("scenario", str(name), SCENARIOS)) from None
    return base.with_overrides(**overrides) if overrides else base
