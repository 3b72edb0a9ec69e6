"""The failure code of a run (pneuma_gym.plant.status): encoding in compiled code,
decoding, the time it names and the error raised from it."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from pneuma_gym.errors import SimulationError
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.status import (
    NO_FAILURE,
    STATUS_CODES,
    STATUS_TEXT,
    decode_failure,
    encode_failure,
    failure_message,
    failure_time,
    raise_failure,
)

FAILURES = (plant_layout.STATUS_NONFINITE, plant_layout.STATUS_PRESSURE,
            plant_layout.STATUS_POSITION)


@njit(cache=False)
def _encode_in_kernel(tick: int, status: int) -> int:
    return encode_failure(tick, status)


@pytest.mark.parametrize("tick", [0, 1, 7, 19_999, 10**9])
@pytest.mark.parametrize("status", FAILURES)
def test_encode_decode_round_trip(tick: int, status: int) -> None:
    code = _encode_in_kernel(tick, status)
    assert code == encode_failure(tick, status) >= 0
    assert decode_failure(code) == (tick, status)
    assert decode_failure(np.int64(code)) == (tick, status)


def test_codes_order_by_tick_and_stay_apart_from_no_failure() -> None:
    codes = [encode_failure(t, s) for t in range(3) for s in FAILURES]
    assert codes == sorted(codes) and len(set(codes)) == len(codes)
    assert NO_FAILURE < 0 and max(FAILURES) < STATUS_CODES
    assert plant_layout.STATUS_OK not in FAILURES


def test_no_failure_does_not_decode() -> None:
    with pytest.raises(ValueError, match="-1 means the run did not fail"):
        decode_failure(NO_FAILURE)


def test_failure_time_is_the_end_of_the_failed_tick() -> None:
    assert failure_time(encode_failure(0, plant_layout.STATUS_PRESSURE), 1e-3) == 1e-3
    assert failure_time(encode_failure(79, plant_layout.STATUS_POSITION), 0.02) == 80 * 0.02


@pytest.mark.parametrize("status", FAILURES)
def test_raise_failure_names_platform_cause_time_and_state(status: int) -> None:
    y = np.arange(plant_layout.N_STATE, dtype=float)
    code = encode_failure(41, status)
    with pytest.raises(SimulationError) as info:
        raise_failure(code, 2, y, 1e-3)
    msg = str(info.value)
    assert msg == failure_message(code, 2, y, 1e-3)
    assert msg.startswith(f"platform 2: {STATUS_TEXT[status]} at t = 0.0420 s; state x = ")
    for part in ("v = ", "p_cap = ", "p_rod = "):
        assert part in msg
