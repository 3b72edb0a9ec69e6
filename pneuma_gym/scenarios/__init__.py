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
    excess; a data row (CSV or arrays) beyond it is named by its line and column. A
    scenario lasts at most :data:`MAX_DURATION_S` (one hour) and is sampled into at most
    :data:`MAX_SAMPLES` samples; CSV values outside the range of every valid plant (a
    unit slip: millimetres in metres, degrees in radians, ms in s) are refused on loading.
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
Modules
    :mod:`~pneuma_gym.scenarios.core` (:class:`Demand`, :class:`Scenario`, spaces, channels
    and the checks), :mod:`~pneuma_gym.scenarios.generators` (waveforms and their
    constructors, :func:`seed_split`), :mod:`~pneuma_gym.scenarios.files` (arrays and CSV),
    :mod:`~pneuma_gym.scenarios.registry` (the named scenarios) and
    :mod:`~pneuma_gym.scenarios.specs` (TOML and :func:`resolve`). Everything public is
    re-exported here: import from :mod:`pneuma_gym.scenarios`.

Example
-------
>>> from pneuma_gym import scenarios
>>> demand = scenarios.get_scenario("paper-heave").sample(1e-3)   # 20 s at 1 kHz
>>> demand.legs.shape, demand.legs[0].tolist()                    # +30 mm at t = 0
((20000, 3), [0.03, 0.03, 0.03])
>>> demand.pose[5000].round(6).tolist()                          # (alpha, beta, h) at 5 s
[0.0, 0.0, -0.03]
"""

from pneuma_gym.scenarios.core import (
    CHANNELS,
    EVAL_SEED_START,
    MAX_DURATION_S,
    MAX_SAMPLES,
    SPACES,
    Demand,
    Generator,
    Scenario,
    Space,
)
from pneuma_gym.scenarios.files import from_arrays, from_csv
from pneuma_gym.scenarios.generators import (
    multisine,
    random_smooth,
    seed_split,
    sine,
    square_wave,
    steps,
)
from pneuma_gym.scenarios.registry import SCENARIOS, get_scenario, list_scenarios
from pneuma_gym.scenarios.specs import from_toml, resolve

__all__ = [
    "CHANNELS",
    "EVAL_SEED_START",
    "MAX_DURATION_S",
    "MAX_SAMPLES",
    "SCENARIOS",
    "SPACES",
    "Demand",
    "Generator",
    "Scenario",
    "Space",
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
