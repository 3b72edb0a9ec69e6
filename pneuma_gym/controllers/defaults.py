"""Documented hand-tuned gains: the starting point of tuning and the paper's "manually
adjusted" baseline (Sec. 5.2).

Procedure (on ``paper-heave``, ``paper-rig``, default solver, seed 0), by hand, a handful
of trials as on a real rig: Kp in {20, 25, 30, 40} /m, Ki in {15, 20, 40} /(m s), Kd in
{0.2, 0.3, 0.4, 0.5} s/m; the best J of those trials was Kp 40, Ki 20, Kd 0.3 (overshoot
~2 mm on the 60 mm steps, settled error < 0.5 mm before each demand change). The
cooperative controller's average loop takes the same Kp and Ki; its difference loop
Kp_d in {20, 40, 60, 80}, Ki_d in {10, 20, 30}: best Kp_d 40, Ki_d 10. These are a
baseline, not optima: ``pneuma-tune`` searches properly.
"""

from __future__ import annotations

from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.errors import ParameterError, unknown_choice

HAND_TUNED = {
    "pid": GainSet("pid", "shared", (40.0, 20.0, 0.3)),
    "cooperative": GainSet("cooperative", "shared", (40.0, 20.0, 40.0, 10.0)),
}


def hand_tuned(controller: str) -> GainSet:
    """The hand-tuned :class:`GainSet` (shared layout) of ``pid`` or ``cooperative``."""
    try:
        return HAND_TUNED[controller]
    except KeyError:
        raise ParameterError(unknown_choice("controller", controller, HAND_TUNED)) from None
