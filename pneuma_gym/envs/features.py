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
