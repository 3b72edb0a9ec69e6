"""Observation features and the names of the observation channels.

Channel names follow one scheme, ``<quantity>[_<where>][_<unit>][/<scale>]``: the value in
the observation is the quantity in that unit divided by the scale (then clipped to
[-10, 10]), e.g. ``"err_leg1_mm/30"`` is the tracking error of leg 1 in mm divided by 30.
``<where>`` is a leg ``leg1`` .. ``leg3``, a leg pair of the cooperative controller ``A``
(legs 1-2), ``B`` (2-3) or ``C`` (3-1), a plant branch ``branch1`` .. ``branch3`` or a
valve ``valve1`` .. ``valve3``. Dimensionless channels have no unit: ``_rel`` is a
pressure relative to the supply span, ``_norm`` a normalised gain, ``log_`` a log-ratio.
"""

from __future__ import annotations

import numpy as np

from pneuma_gym.envs.interval_math import PREVIEW_SCALE_M
from pneuma_gym.params import PlantParams
from pneuma_gym.plant import layout as plant_layout

LEGS = ("leg1", "leg2", "leg3")
PAIRS = ("A", "B", "C")

#: the 14 channels of :func:`plant_features`
PLANT_FEATURE_NAMES: tuple[str, ...] = (
    *(name for b in range(1, 4) for name in (
        f"log_friction_ratio_branch{b}/0.3", f"null_offset_change_branch{b}/0.02",
        f"log_dead_volume_ratio_branch{b}/0.25", f"payload_change_branch{b}_kg/0.5")),
    "supply_pressure_change_bar/0.5", "log_position_noise_ratio",
)

#: the 6 channels of :func:`scenario_features`
SCENARIO_FEATURE_NAMES: tuple[str, ...] = (
    "rms_demand_h_mm/30", "rms_demand_alpha_rad/0.2", "rms_demand_beta_rad/0.2",
    "max_leg_demand_mm/50", "mean_leg_demand_speed_m_s/0.1", "duration_s/20",
)

#: the first 27 channels of the interval envs (see :mod:`pneuma_gym.envs.interval_math`)
INTERVAL_BASE_NAMES: tuple[str, ...] = (
    *(f"err_{leg}_mm/30" for leg in LEGS),
    *(f"pair_mean_err_{p}_mm/10" for p in PAIRS),
    *(f"pair_diff_err_{p}_mm/10" for p in PAIRS),
    *(f"err_integral_{leg}_mm_s/30" for leg in LEGS),
    *(f"demand_{leg}_mm/50" for leg in LEGS),
    *(f"velocity_{leg}_m_s/0.3" for leg in LEGS),
    *(f"p_cap_{leg}_rel" for leg in LEGS),
    *(f"p_rod_{leg}_rel" for leg in LEGS),
    *(f"demand_step_{leg}_mm/30" for leg in LEGS),
)



def preview_names(intervals: int) -> tuple[str, ...]:
    """Names of the demand-preview channels of the interval envs: for each of the next
    ``intervals`` decision intervals j = 1..k, the leg demands at its end minus the current
    ones, ``"preview{j}_leg{c}_mm/30"``."""
    return tuple(f"preview{j}_{leg}_mm/30" for j in range(1, intervals + 1) for leg in LEGS)


_X = np.array([c * plant_layout.N_CYL_STATE + plant_layout.S_X for c in range(3)])


def plant_features(params: PlantParams, base: PlantParams) -> np.ndarray:
    """Plant descriptors, ~0 at ``base`` and O(1) over the default randomisation ranges.

    Parameters
    ----------
    params, base : PlantParams
        The episode's plant and the nominal one.

    Returns
    -------
    ndarray, shape (14,), float32
        Per branch: friction log-ratio, null-offset change, dead-volume log-ratio, payload
        change; then supply-pressure change and position-noise log-ratio
        (:data:`PLANT_FEATURE_NAMES`), clipped to [-10, 10].
    """
    f = []
    for b, b0 in zip(params.branches, base.branches, strict=True):
        f.append(np.log(b.friction_scale / b0.friction_scale) / 0.3)
        f.append((b.null_offset - b0.null_offset) / 0.02)
        f.append(np.log(b.dead_volume_scale / b0.dead_volume_scale) / 0.25)
        f.append((b.payload - b0.payload) / 0.5)
    f.append((params.supply.pressure - base.supply.pressure) / 5e4)
    noise0 = max(base.sensors.position_noise, 1e-12)
    f.append(np.log(max(params.sensors.position_noise, 1e-12) / noise0))
    return np.clip(np.array(f, dtype=np.float32), -10.0, 10.0)


def scenario_features(demand: np.ndarray, pose: np.ndarray, dt: float) -> np.ndarray:
    """Scenario descriptors.

    Parameters
    ----------
    demand : ndarray, shape (N, 3)
        Leg demands, m.
    pose : ndarray, shape (N, 3)
        Pose demands (alpha rad, beta rad, h m).
    dt : float
        Control period, s.

    Returns
    -------
    ndarray, shape (6,), float32
        RMS of h (/30 mm), alpha and beta (/0.2 rad), largest leg demand (/50 mm), mean
        leg-demand speed (/0.1 m/s), duration (/20 s) (:data:`SCENARIO_FEATURE_NAMES`),
        clipped to [-10, 10].
    """
    rate = np.abs(np.diff(demand, axis=0)).mean() / dt if len(demand) > 1 else 0.0
    return np.clip(np.array([
        np.sqrt(np.mean(pose[:, 2] ** 2)) / 0.03,
        np.sqrt(np.mean(pose[:, 0] ** 2)) / 0.2,
        np.sqrt(np.mean(pose[:, 1] ** 2)) / 0.2,
        np.abs(demand).max() / 0.05,
        rate / 0.1,
        len(demand) * dt / 20.0,
    ], dtype=np.float32), -10.0, 10.0)


def positions(y: np.ndarray) -> np.ndarray:
    """Piston positions, m.

    Parameters
    ----------
    y : ndarray, shape (..., N_STATE)
        Packed plant states.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    return y[..., _X]


# --------------------------------------------------------------------------- the contract

_LEG_PAIRS = {"A": (1, 2), "B": (2, 3), "C": (3, 1)}

#: name pattern -> (quantity, unit, how to compute it on a rig); ``{c}`` is the leg or
#: valve number, ``{p}`` the pair, ``{i}``/``{j}`` the pair's legs, ``{k}`` the preview index
_CHANNELS: tuple[tuple[str, str, str, str], ...] = (
    (r"err_leg(?P<c>[1-3])_mm/30", "tracking error of leg {c}", "mm",
     "demand of leg {c} at the current control tick minus its piston position "
     "(m, from mid-stroke, extending > 0)"),
    (r"pair_mean_err_(?P<p>[ABC])_mm/10", "average error of pair {p} (legs {i}, {j})", "mm",
     "(e{i} + e{j}) / 2, e the leg tracking errors above"),
    (r"pair_diff_err_(?P<p>[ABC])_mm/10", "difference error of pair {p} (legs {i}, {j})",
     "mm", "e{i} - e{j}, e the leg tracking errors above"),
    (r"err_integral_leg(?P<c>[1-3])_mm_s/30", "integral of the tracking error of leg {c}",
     "mm s", "0 at the start; after every decision interval add (demand of leg {c} at the "
     "interval's last tick minus its position at the interval's end) times the "
     "interval's duration (the sum of its control periods)"),
    (r"demand_leg(?P<c>[1-3])_mm/50", "demand of leg {c}", "mm",
     "the planned leg demand at the current control tick"),
    (r"velocity_leg(?P<c>[1-3])_m_s/0\.3", "piston velocity of leg {c}", "m/s",
     "dx/dt of leg {c} (extending > 0); the simulator gives the true velocity"),
    (r"p_cap_leg(?P<c>[1-3])_rel", "cap-chamber pressure of leg {c}", "-",
     "(p_cap - p_atm) / (p_supply - p_atm), absolute pressures in Pa"),
    (r"p_rod_leg(?P<c>[1-3])_rel", "rod-chamber pressure of leg {c}", "-",
     "(p_rod - p_atm) / (p_supply - p_atm), absolute pressures in Pa"),
    (r"demand_step_leg(?P<c>[1-3])_mm/30", "demand change of leg {c} over the next tick",
     "mm", "demand at the next control tick (the last one at the end) minus the current"),
    (r"preview(?P<k>\d+)_leg(?P<c>[1-3])_mm/30",
     "demand preview {k} decision intervals ahead, leg {c}", "mm",
     "demand of leg {c} {k} decision intervals ahead (capped at the trajectory's last "
     "tick) minus the current demand"),
    (r"gain_(?P<g>\w+)_norm", "current normalised gain {g}", "-",
     "the gain in force (set by the last action) on the log scale of its bounds: "
     "2 (ln g - ln lo) / (ln hi - ln lo) - 1 (controllers.gains)"),
    (r"action_valve(?P<c>[1-3])", "last action, valve {c}", "-",
     "the previous decision's action (clipped to [-1, 1]); 0 at the start"),
    (r"log_friction_ratio_branch(?P<c>[1-3])/0\.3", "friction of branch {c}", "-",
     "ln(friction scale / nominal), from a plant fit to the rig's logs"),
    (r"null_offset_change_branch(?P<c>[1-3])/0\.02", "valve null offset of branch {c}", "-",
     "null offset minus nominal (command units), from a plant fit"),
    (r"log_dead_volume_ratio_branch(?P<c>[1-3])/0\.25", "dead volume of branch {c}", "-",
     "ln(dead-volume scale / nominal), from a plant fit"),
    (r"payload_change_branch(?P<c>[1-3])_kg/0\.5", "payload on branch {c}", "kg",
     "payload minus nominal"),
    (r"supply_pressure_change_bar/0\.5", "supply pressure", "bar",
     "supply pressure minus nominal"),
    (r"log_position_noise_ratio", "position-sensor noise", "-",
     "ln(noise std / nominal std)"),
    (r"rms_demand_h_mm/30", "RMS heave demand", "mm", "RMS of h over the trajectory"),
    (r"rms_demand_alpha_rad/0\.2", "RMS roll demand", "rad",
     "RMS of alpha over the trajectory"),
    (r"rms_demand_beta_rad/0\.2", "RMS pitch demand", "rad",
     "RMS of beta over the trajectory"),
    (r"max_leg_demand_mm/50", "largest leg demand", "mm",
     "max |leg demand| over the trajectory"),
    (r"mean_leg_demand_speed_m_s/0\.1", "mean leg-demand speed", "m/s",
     "mean |change of leg demand per tick| / control period over the trajectory"),
    (r"duration_s/20", "duration", "s", "length of the trajectory"),
)


def describe_channel(name: str) -> dict[str, object]:
    """What an observation channel holds and how a rig computes it.

    Parameters
    ----------
    name : str
        A channel name of an env's ``observation_names`` (scheme in the module doc).

    Returns
    -------
    dict
        ``name``; ``quantity`` (words); ``unit`` of the quantity (``"-"``: none);
        ``scale``: the observation is the quantity in ``unit`` divided by it (1 if the
        name has none); ``compute``: how to get the quantity from a rig's signals. Every
        channel is then clipped to [-10, 10] (NaN reads 0).

    Raises
    ------
    ValueError
        A name outside the scheme.

    >>> describe_channel("err_leg2_mm/30")["scale"]
    30.0
    >>> describe_channel("pair_diff_err_C_mm/10")["compute"]
    'e3 - e1, e the leg tracking errors above'
    """
    import re

    for pattern, quantity, unit, compute in _CHANNELS:
        match = re.fullmatch(pattern, name)
        if match is None:
            continue
        fields = {k: v for k, v in match.groupdict().items() if v is not None}
        if "p" in fields:
            fields["i"], fields["j"] = (str(v) for v in _LEG_PAIRS[fields["p"]])
        scale = float(name.rpartition("/")[2]) if "/" in name else 1.0
        return {"name": name, "quantity": quantity.format(**fields), "unit": unit,
                "scale": scale, "compute": compute.format(**fields)}
    raise ValueError(f"observation channel {name!r} is not one of the PneumaGym channels")


def _clip_obs(v: np.ndarray) -> np.ndarray:
    """Clipped to [-10, 10] with NaN read as 0, as the compiled observation does."""
    return np.where(np.isnan(v), 0.0, np.clip(v, -10.0, 10.0))


def interval_observation(x: np.ndarray, v: np.ndarray, p_cap: np.ndarray,
                         p_rod: np.ndarray, p_atm: float, p_supply: float,
                         demand: np.ndarray, tick: int, err_integral: np.ndarray,
                         features: np.ndarray, preview: int, ticks: int) -> np.ndarray:
    """The observation of an interval env (GainScheduling-v0, ValveControl-v0) from the
    signals a rig has, in plain numpy: the same formulas, in the same order, as the
    compiled observation of the envs, so that it is bit for bit theirs.

    Parameters
    ----------
    x, v : ndarray, shape (3,)
        Piston positions, m, and velocities, m/s, legs 1-3.
    p_cap, p_rod : ndarray, shape (3,)
        Absolute chamber pressures, Pa.
    p_atm, p_supply : float
        Atmospheric and supply pressure, Pa (absolute).
    demand : ndarray, shape (N, 3)
        The planned leg demands, m, one row per control tick.
    tick : int
        Control ticks done (0 at the start).
    err_integral : ndarray, shape (3,)
        Error integrals, m s (see :func:`describe_channel`).
    features : ndarray, shape (F,)
        The action features that end the observation (current normalised gains, or the
        last action).
    preview : int
        Preview intervals P of the env.
    ticks : int
        Control ticks per decision interval.

    Returns
    -------
    ndarray, shape (27 + 3 P + F,), float32
        In the order of the env's ``observation_names``.
    """
    last = demand.shape[0] - 1
    k, k_next = min(tick, last), min(tick + 1, last)
    r = demand[k]
    e = r - x
    e_next = e[[1, 2, 0]]
    span = p_supply - p_atm
    parts = [e / 0.03, 0.5 * (e + e_next) / 0.01, (e - e_next) / 0.01, err_integral / 0.03,
             r / 0.05, v / 0.3, (p_cap - p_atm) / span, (p_rod - p_atm) / span,
             (demand[k_next] - r) / 0.03]
    parts += [(demand[min(tick + (j + 1) * ticks, last)] - demand[k]) / PREVIEW_SCALE_M
              for j in range(preview)]
    parts.append(np.asarray(features, dtype=float))
    return _clip_obs(np.concatenate(parts)).astype(np.float32)

