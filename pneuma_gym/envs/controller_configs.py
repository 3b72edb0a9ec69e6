"""Controller configuration vectors of the envs: the one place the envs pack them."""

from __future__ import annotations

import numpy as np

from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.controllers.config import Options, pack_controller
from pneuma_gym.controllers.gains import GainLayout, GainSet


class ConfigPacker:
    """Configuration vectors for physical gains of one layout, options and period.

    The options part is packed once, at construction (so a wrong options type raises
    there); :meth:`pack` writes the gains of each row into a copy of it.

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
        mid = gain_layout.from_normalized(np.zeros(gain_layout.size))
        self._template = pack_controller(
            GainSet(gain_layout.controller, gain_layout.layout, tuple(mid)), options,
            control_period)

    def pack(self, gains: np.ndarray) -> np.ndarray:
        """Configuration vectors (M, N_CFG) for physical gains (M, G); row j equals
        :func:`~pneuma_gym.controllers.config.pack_controller` of ``gains[j]``."""
        cfg = np.empty((gains.shape[0], controller_kernel.N_CFG))
        cfg[:] = self._template
        cfg[:, controller_kernel.K_GAINS:] = self.gain_layout.expand(gains)
        return cfg
