"""The failure code of a run: which control tick failed and why, in one integer.

The compiled loops return -1 for a run that stayed in bounds, or
:func:`encode_failure` (tick, status) for the first control tick after which the state
left them (``status`` one of ``layout.STATUS_*``, never ``STATUS_OK``). Python code reads
the code back with :func:`decode_failure`, :func:`failure_time` and :func:`raise_failure`;
nothing else multiplies or divides by :data:`STATUS_CODES`. (This file defines a numba
kernel, so it is hashed with the kernel sources, see :mod:`pneuma_gym.kernel_cache`.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.errors import SimulationError
from pneuma_gym.plant import layout as plant_layout

#: The code of a run that did not fail.
NO_FAILURE = -1
#: Room for status codes in a failure code: status = code mod STATUS_CODES.
STATUS_CODES = 16

STATUS_TEXT = {
    plant_layout.STATUS_NONFINITE: "a state became NaN or infinite",
    plant_layout.STATUS_PRESSURE: f"a pressure left (0, {plant_layout.P_MAX_FACTOR:g} p_supply)",
    plant_layout.STATUS_POSITION: "a piston left its stroke",
}


@njit(cache=True, error_model="numpy", inline="always")
def encode_failure(tick: int, status: int) -> int:
    """Failure code of control tick ``tick`` (>= 0, counted from the start of the call)
    ending with ``status`` (1..STATUS_CODES - 1, a ``layout.STATUS_*`` code)."""
    return tick * STATUS_CODES + status


def decode_failure(code: int) -> tuple[int, int]:
    """(tick, status) of a failure code from :func:`encode_failure`.

    Raises
    ------
    ValueError
        For a negative code (:data:`NO_FAILURE` or another: there is nothing to decode).
    """
    code = int(code)
    if code < 0:
        raise ValueError(f"failure code {code} is not a failure (codes are >= 0; "
                         f"{NO_FAILURE} means the run did not fail)")
    return divmod(code, STATUS_CODES)


def failure_time(code: int, control_period: float) -> float:
    """Time (s) at the end of the failed control tick of ``code``: (tick + 1) dt."""
    tick, _ = decode_failure(code)
    return (tick + 1) * control_period


def failure_message(code: int, platform: int, y: np.ndarray, control_period: float) -> str:
    """What failed, when, and the state ``y`` (N_STATE,) at that point, as one sentence."""
    _, status = decode_failure(code)
    cyl = y[: 3 * plant_layout.N_CYL_STATE].reshape(3, plant_layout.N_CYL_STATE)
    return (
        f"platform {platform}: {STATUS_TEXT.get(status, 'unknown failure')} at "
        f"t = {failure_time(code, control_period):.4f} s; "
        f"state x = {np.array2string(cyl[:, plant_layout.S_X], precision=5)} m, "
        f"v = {np.array2string(cyl[:, plant_layout.S_V], precision=4)} m/s, "
        f"p_cap = {np.array2string(cyl[:, plant_layout.S_P_CAP], precision=0)} Pa, "
        f"p_rod = {np.array2string(cyl[:, plant_layout.S_P_ROD], precision=0)} Pa"
    )


def raise_failure(code: int, platform: int, y: np.ndarray, control_period: float) -> None:
    """Raise :class:`SimulationError` naming the time and state of a failed platform.

    Parameters
    ----------
    code
        Failure code (>= 0) of the platform.
    platform
        Its index in the batch (0 for a single run).
    y
        (N_STATE,) its state where it stopped.
    control_period
        Control period, s.

    Raises
    ------
    SimulationError
        Always.
    """
    raise SimulationError(failure_message(code, platform, y, control_period))
