"""Initial states of the platform."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pneuma_gym.errors import ParameterError
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.pack import PackedPlant, centred_equilibrium_pressure


@dataclass(frozen=True)
class InitialState:
    """Where a simulation starts: pistons at rest at ``positions`` (m from mid-stroke).

    ``pressures``:
    * ``"balanced"`` (default): the rod chamber at the centred-spool equilibrium pressure
      and the cap chamber at the pressure that balances it, the rod's atmospheric load and
      the weight, so the platform is pressurised and at rest, as a rig is before a test
      (a load too heavy to hold at supply pressure: the cap chamber at supply pressure, the
      rod chamber lowered as far as the atmosphere, and the leg sinks to its lower stop);
    * ``"atmospheric"``: both chambers at atmospheric pressure (a rig at power-on);
    * a pair ``(p_cap, p_rod)`` in Pa abs, applied to all three cylinders.

    Pistons start held (stuck, or on a stop at +-stroke/2); the first physics step releases
    a piston whose forces exceed static friction.
    """

    positions: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pressures: str | tuple[float, float] = "balanced"


def initial_state(packed: PackedPlant, initial: InitialState | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """State vector (N_STATE,) and modes (3,) int64 for ``initial``."""
    initial = initial or InitialState()
    cp, gp = packed.cyl, packed.glob
    pos = np.asarray(initial.positions, dtype=float)
    if pos.shape != (3,) or not np.all(np.isfinite(pos)):
        raise ParameterError(f"InitialState.positions must be 3 finite numbers in m, got {pos}")
    y = np.zeros(plant_layout.N_STATE)
    mode = np.full(3, plant_layout.MODE_STUCK, dtype=np.int64)
    for c in range(3):
        hs = cp[c, plant_layout.C_HALF_STROKE]
        if abs(pos[c]) > hs:
            raise ParameterError(
                f"InitialState.positions[{c}] = {pos[c]} m is outside the stroke [-{hs}, {hs}] m"
            )
        b = c * plant_layout.N_CYL_STATE
        y[b + plant_layout.S_X] = pos[c]
        if pos[c] >= hs:
            mode[c] = plant_layout.MODE_UPPER_STOP
        elif pos[c] <= -hs:
            mode[c] = plant_layout.MODE_LOWER_STOP
        y[b + plant_layout.S_P_CAP], y[b + plant_layout.S_P_ROD] = _pressures(packed, c,
                                                                              initial.pressures)
    y[plant_layout.S_P_LINE] = gp[plant_layout.G_P_SUPPLY]
    return y, mode


def _balanced(packed: PackedPlant, c: int) -> tuple[float, float]:
    """(p_cap, p_rod), Pa abs: the rod chamber at the centred-spool equilibrium and the cap
    chamber balancing it, the rod's atmospheric load and the weight; for a load the supply
    cannot lift so, the cap chamber at supply pressure and the rod chamber as low as the
    balance needs, down to the atmosphere (the leg then sinks to its lower stop)."""
    cp, gp = packed.cyl, packed.glob
    p_atm, p_s = gp[plant_layout.G_P_ATM], gp[plant_layout.G_P_SUPPLY]
    a_cap, a_rod_side = cp[c, plant_layout.C_AREA_CAP], cp[c, plant_layout.C_AREA_ROD_SIDE]
    load = cp[c, plant_layout.C_P_ATM_FORCE] + cp[c, plant_layout.C_WEIGHT]
    p_rod = centred_equilibrium_pressure(packed, c)
    p_cap = (p_rod * a_rod_side + load) / a_cap
    if p_cap <= p_s:
        return p_cap, p_rod
    return p_s, max(p_atm, min(p_rod, (p_s * a_cap - load) / max(a_rod_side, 1e-300)))


def _pressures(packed: PackedPlant, c: int, spec: str | Sequence[float]) -> tuple[float, float]:
    gp = packed.glob
    p_atm, p_s = gp[plant_layout.G_P_ATM], gp[plant_layout.G_P_SUPPLY]
    if isinstance(spec, str):
        if spec == "atmospheric":
            return p_atm, p_atm
        if spec == "balanced":
            return _balanced(packed, c)
        raise ParameterError(
            f"InitialState.pressures = {spec!r}: use 'balanced', 'atmospheric' or "
            "a pair (p_cap, p_rod) in Pa abs"
        )
    p_cap, p_rod = (float(v) for v in spec)
    for name, p in (("p_cap", p_cap), ("p_rod", p_rod)):
        if not 0.0 < p < plant_layout.P_MAX_FACTOR * p_s:
            raise ParameterError(
                f"InitialState.pressures {name} = {p} Pa is outside "
                f"(0, {plant_layout.P_MAX_FACTOR * p_s:g}) Pa abs"
            )
    return p_cap, p_rod
