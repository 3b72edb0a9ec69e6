"""How an action in [-1, 1]^G becomes physical gains: the one mapping of the gain envs.

``"absolute"``: the action is the normalised gain vector (log scale between the layout's
bounds, :meth:`~pneuma_gym.controllers.gains.GainLayout.from_normalized`). ``"scale"``:
the gains are ``base_gains * max_scale ** action``, clipped to the layout's bounds, so
action 0 plays the base gains (e.g. gains a tuner found) and the agent learns corrections
around them.

>>> import numpy as np
>>> from pneuma_gym.controllers.gains import layout_for
>>> gm = GainActions(layout_for("cooperative"), "scale", np.array([100., 10., 200., 5.]), 2.0)
>>> gm.gains_for(np.array([0.0, 1.0, -1.0, 0.5]))
array([100.        ,  20.        , 100.        ,   7.07106781])
"""

from __future__ import annotations

import numpy as np

from pneuma_gym.controllers.gains import GainLayout
from pneuma_gym.envs.config import check_number
from pneuma_gym.errors import ParameterError, unknown_choice

ACTION_MODES = ("scale", "absolute")


class GainActions:
    """The map from actions (..., G) to physical gains (..., G) of one gain layout.

    Parameters
    ----------
    layout : GainLayout
    mode : {"scale", "absolute"}
    base_gains : ndarray, shape (G,)
        Physical gains of action 0 in scale mode.
    max_scale : float
        > 1: gains range over ``base_gains * max_scale ** [-1, 1]`` in scale mode.

    Raises
    ------
    ValueError
        An unknown mode, ``max_scale`` <= 1 or not finite, base gains outside the
        layout's bounds (ParameterError: action 0 could not play them).
    TypeError
        ``max_scale`` not a number.
    """

    def __init__(self, layout: GainLayout, mode: str, base_gains: np.ndarray,
                 max_scale: float) -> None:
        if mode not in ACTION_MODES:
            raise ValueError(unknown_choice("action_mode", mode, ACTION_MODES))
        self.layout = layout
        self.mode = mode
        self.max_scale = check_number("max_scale", max_scale, 1.0, lo_open=True)
        self.base_gains = check_in_bounds(layout, base_gains)

    def gains_for(self, action: np.ndarray) -> np.ndarray:
        """Physical gains (..., G) for (clipped) actions (..., G)."""
        if self.mode == "scale":
            return np.clip(self.base_gains * self.max_scale ** action, self.layout.lower,
                           self.layout.upper)
        return self.layout.from_normalized(action)

    def base_action(self) -> np.ndarray:
        """The action (G,) that plays the base gains: zeros in scale mode, their
        normalised values in absolute mode."""
        if self.mode == "scale":
            return np.zeros(self.layout.size)
        return self.layout.to_normalized(self.base_gains)


def check_in_bounds(layout: GainLayout, gains: np.ndarray) -> np.ndarray:
    """Physical gains (G,) checked against the layout's bounds (to a relative 1e-9).

    Raises
    ------
    ParameterError
        A gain below its lower or above its upper bound (naming the gain, its value and
        the bounds), or gains that are not G finite numbers >= 0.
    """
    g = layout.check(np.asarray(gains, dtype=float))
    # a relative 1e-9 of slack: GainLayout.from_normalized(1.0) is exp(log(hi)), one ulp
    # above hi, and tuned gains at a bound come back from a best_gains.json that way
    outside = (g < layout.lower * (1 - 1e-9)) | (g > layout.upper * (1 + 1e-9))
    if outside.any():
        i = int(np.argmax(outside))
        raise ParameterError(
            f"base gain {layout.names[i]} = {g[i]:g} is outside its bounds "
            f"[{layout.lower[i]:g}, {layout.upper[i]:g}] (controllers.gains)")
    return g
