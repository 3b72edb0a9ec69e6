"""Controller configuration vectors of the envs: the one place the envs pack them."""

from __future__ import annotations

import numpy as np

from pneuma_gym.controllers.config import Options, pack_controllers
from pneuma_gym.controllers.gains import GainLayout


class ConfigPacker:
    """Configuration vectors for physical gains of one layout, options and period.

    A wrong options type raises at construction, not at the first step.

    Parameters
    ----------
    gain_layout : GainLayout
    options : PIDOptions, CooperativeOptions or None
        None for the controller's defaults.
    control_period : float
        s.

    Raises
    ------
    ParameterError
        ``options`` of the other controller.
    """

    def __init__(self, gain_layout: GainLayout, options: Options | None,
                 control_period: float) -> None:
        self.gain_layout = gain_layout
        self.options = options
        self.control_period = control_period
        self.pack(gain_layout.from_normalized(np.zeros((1, gain_layout.size))))  # checks

    def pack(self, gains: np.ndarray) -> np.ndarray:
        """Configuration vectors (M, N_CFG) for physical gains (M, G):
        :func:`~pneuma_gym.controllers.config.pack_controllers`."""
        return pack_controllers(self.gain_layout, gains, self.options, self.control_period)
