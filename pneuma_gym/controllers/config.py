"""Controller options and the packed configuration vector of the compiled controllers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.controllers.gains import GainLayout, GainSet
from pneuma_gym.errors import ParameterError, unknown_choice

COMBINATIONS = ("mean", "pinv")
DIFFERENCE_FORMS = ("difference", "ratio")


@dataclass(frozen=True)
class PIDOptions:
    """Practical-PID options (see :mod:`pneuma_gym.controllers.kernel`)."""

    deriv_filter_s: float = 0.005
    derivative_on_measurement: bool = True
    anti_windup: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.deriv_filter_s <= 1.0:
            raise ParameterError(
                f"PIDOptions.deriv_filter_s = {self.deriv_filter_s} must be in [0, 1] s"
            )


@dataclass(frozen=True)
class CooperativeOptions:
    """Cooperative-controller options (see :mod:`pneuma_gym.controllers.kernel`)."""

    combination: str = "mean"
    difference: str = "difference"
    ratio_offset_m: float = 0.05
    anti_windup: bool = True

    def __post_init__(self) -> None:
        if self.combination not in COMBINATIONS:
            raise ParameterError(unknown_choice("combination", self.combination, COMBINATIONS))
        if self.difference not in DIFFERENCE_FORMS:
            raise ParameterError(
                unknown_choice("difference form", self.difference, DIFFERENCE_FORMS))
        if not 0.0 < self.ratio_offset_m <= 1.0:
            raise ParameterError(
                f"CooperativeOptions.ratio_offset_m = {self.ratio_offset_m} must be in (0, 1] m"
            )


Options = PIDOptions | CooperativeOptions


def default_options(controller: str) -> Options:
    return PIDOptions() if controller == "pid" else CooperativeOptions()


def _options_config(controller: str, options: Options | None, control_period: float
                    ) -> np.ndarray:
    """(N_CFG,) configuration vector with the options part filled and the gains zero."""
    options = options or default_options(controller)
    want = PIDOptions if controller == "pid" else CooperativeOptions
    if not isinstance(options, want):
        raise ParameterError(
            f"{controller} controller takes {want.__name__}, got {type(options).__name__}"
        )
    cfg = np.zeros(controller_kernel.N_CFG)
    cfg[controller_kernel.K_DT] = control_period
    if isinstance(options, PIDOptions):
        cfg[controller_kernel.K_KIND] = controller_kernel.KIND_PID
        cfg[controller_kernel.K_DFILT] = options.deriv_filter_s
        cfg[controller_kernel.K_D_ON_MEAS] = float(options.derivative_on_measurement)
        cfg[controller_kernel.K_ANTIWINDUP] = float(options.anti_windup)
    else:
        cfg[controller_kernel.K_KIND] = controller_kernel.KIND_COOPERATIVE
        cfg[controller_kernel.K_COMBINE] = float(COMBINATIONS.index(options.combination))
        cfg[controller_kernel.K_DIFF_FORM] = float(DIFFERENCE_FORMS.index(options.difference))
        cfg[controller_kernel.K_OFFSET] = options.ratio_offset_m
        cfg[controller_kernel.K_ANTIWINDUP] = float(options.anti_windup)
    return cfg


def pack_controller(gains: GainSet, options: Options | None, control_period: float
                    ) -> np.ndarray:
    """(N_CFG,) configuration vector for the compiled controllers.

    Parameters
    ----------
    gains
        Physical gains with their controller and layout.
    options
        :class:`PIDOptions` or :class:`CooperativeOptions` matching the controller (None:
        the defaults).
    control_period
        Control period, s.

    Raises
    ------
    ParameterError
        Options of the other controller.
    """
    cfg = _options_config(gains.controller, options, control_period)
    cfg[controller_kernel.K_GAINS:] = gains.gain_layout.expand(gains.values)
    return cfg


def pack_controllers(gain_layout: GainLayout, gains: np.ndarray, options: Options | None,
                     control_period: float) -> np.ndarray:
    """Configuration vectors of M gain vectors at once; row j equals
    :func:`pack_controller` of ``GainSet(controller, layout, gains[j])`` bit for bit.

    Parameters
    ----------
    gain_layout
        Controller and gain layout of the gains.
    gains
        (M, G) physical gains, M >= 1, G = ``gain_layout.size``.
    options, control_period
        As for :func:`pack_controller` (s).

    Returns
    -------
    np.ndarray
        (M, N_CFG) configurations.

    Raises
    ------
    ParameterError
        Gains of the wrong shape, negative or not finite; options of the other controller.
    """
    values = gain_layout.check(gains)
    if values.ndim != 2 or values.shape[0] == 0:
        raise ParameterError(f"pack_controllers needs gains of shape (M >= 1, "
                             f"{gain_layout.size}), got shape {values.shape}")
    template = _options_config(gain_layout.controller, options, control_period)
    cfg = np.empty((values.shape[0], controller_kernel.N_CFG))
    cfg[:] = template
    cfg[:, controller_kernel.K_GAINS:] = gain_layout.expand(values)
    return cfg


def check_demand(options: Options | None, demand: np.ndarray, control_period: float) -> None:
    """Reject demands the controller cannot run: the ratio difference form divides by
    (demand + ratio_offset_m), so a leg demand within 1 um of -ratio_offset_m is singular.
    """
    if not isinstance(options, CooperativeOptions) or options.difference != "ratio":
        return
    shifted = np.abs(np.asarray(demand) + options.ratio_offset_m)
    if shifted.min() < 1e-6:
        k, c = np.unravel_index(np.argmin(shifted), shifted.shape)
        raise ParameterError(
            f"the ratio difference form is singular: leg {c + 1} demand "
            f"{np.asarray(demand)[k, c]:.6g} m at t = {k * control_period:.3f} s is at "
            f"-ratio_offset_m = {-options.ratio_offset_m} m; raise ratio_offset_m above "
            "the largest retraction or use difference='difference'"
        )
