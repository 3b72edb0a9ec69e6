"""Controller configuration vectors of the envs (the one place the envs pack them) and the
envs' base gains."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pneuma_gym.controllers.config import Options, pack_controllers
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainLayout, GainSet
from pneuma_gym.errors import ParameterError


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


GainsLike = Sequence[float] | np.ndarray | str | Path


def resolve_base_gains(base_gains: GainsLike | None, gain_layout: GainLayout) -> np.ndarray:
    """The physical base gains (G,) of an env from its ``base_gains`` argument.

    Parameters
    ----------
    base_gains : sequence of float, str, Path or None
        Gains in the order of ``gain_layout.names``; the path of a ``best_gains.json``
        (as ``pneuma-tune`` writes it; a shared-layout file is repeated for a per-loop
        layout); None for the hand-tuned gains.
    gain_layout : GainLayout

    Raises
    ------
    ParameterError
        A missing or malformed file, a file of another controller, not G numbers
        (shape (G,)), gains negative or not finite.
    """
    if base_gains is None:
        gains = hand_tuned(gain_layout.controller)
    elif isinstance(base_gains, str | Path):
        gains = GainSet.load(base_gains)
        if gains.controller != gain_layout.controller:
            raise ParameterError(
                f"base_gains file {str(base_gains)!r} holds {gains.controller} gains; this env "
                f"runs the {gain_layout.controller} controller")
    else:
        try:
            values = np.asarray(base_gains, dtype=float)
        except (TypeError, ValueError, OverflowError):  # OverflowError: a 400-digit int
            values = None
        flags = base_gains if isinstance(base_gains, list | tuple) else ()
        if values is None or values.shape != (gain_layout.size,) or any(
                isinstance(v, bool | np.bool_) for v in flags):
            shown = repr(base_gains)
            shown = shown if len(shown) <= 80 else shown[:77] + "..."
            raise ParameterError(
                f"base_gains must be {gain_layout.size} numbers "
                f"({', '.join(gain_layout.names)}) or the path of a best_gains.json, "
                f"got {shown}")
        return gain_layout.check(values)
    return np.asarray(gains.with_layout(gain_layout.layout).values, dtype=float)
