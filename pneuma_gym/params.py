"""Physical parameters of the pneumatic 2R1T platform, as frozen dataclasses in SI units.

Every default has one source of truth: the field default below. Derived quantities
(areas, masses, volumes) are properties, never stored fields, so they cannot go stale when
a user overrides a base value. Each float field carries its unit and valid range in its
metadata; the range is checked on construction and an out-of-range value raises a
:class:`~pneuma_gym.errors.ParameterError` naming the field and the range.

Where a default is an estimate (the paper does not state it), the field's ``note`` says so.
Sources: docs/model.md section 8 (datasheets of the SMC MDBB40-100Z cylinder, Festo
MPYE-5-M5-010-B valve, SMC D-MP100 sensor) and Huang et al. 2024, Table 1.

Presets
-------
``ideal``
    Three identical branches.
``paper-rig``
    Three branches that differ as real actuators do (the paper's reason for cooperative
    control): Coulomb/static friction x(1.00, 1.25, 0.80), viscous friction
    x(1.00, 1.15, 0.90), valve null offsets (+0.010, -0.015, +0.005) of full spool travel,
    dead volumes x(1.00, 1.30, 0.85) (tubing lengths differ). These spreads are estimates of
    typical unit-to-unit scatter, not measurements of the paper's rig.

Example
-------
>>> from pneuma_gym.params import preset
>>> plant = preset("paper-rig").replace(friction={"coulomb": 20.0})
>>> plant.friction.coulomb, plant.friction.static, round(plant.cylinder.area_cap, 7)
(20.0, 42.0, 0.0012566)
>>> round(plant.gas.critical_ratio, 4)             # P_cr of the Sanville flow law
0.5283
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from pneuma_gym.errors import ParameterError, did_you_mean, unknown_choice
from pneuma_gym.toml_files import read_toml

STANDARD_GRAVITY = 9.80665  # m/s^2


def critical_pressure_ratio(k: float) -> float:
    """Critical pressure ratio P_cr = (2/(k+1))^(k/(k-1)) of a gas with heat-capacity ratio
    ``k`` (> 1): below it the valve flow is choked (~0.528 for air, k = 1.4; the paper
    rounds it to 0.528, the code uses this exact value everywhere)."""
    return (2.0 / (k + 1.0)) ** (k / (k - 1.0))


def _f(default: float, unit: str, lo: float, hi: float, note: str = "") -> Any:
    """A float field with unit, inclusive valid range [lo, hi] and an optional note."""
    return field(default=default, metadata={"unit": unit, "range": (lo, hi), "note": note})


def _check_ranges(obj: Any) -> None:
    for f in fields(obj):
        rng = f.metadata.get("range")
        if rng is None:
            continue
        value = getattr(obj, f.name)
        lo, hi = rng
        name = f"{type(obj).__name__}.{f.name}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{name} must be a number, got {_short(value)}")
        try:
            number = float(value)
        except OverflowError:  # an int beyond the float range (e.g. from a TOML file)
            number = math.inf
        if not math.isfinite(number) or not lo <= number <= hi:
            raise ParameterError(
                f"{name} = {_short(value)} is outside its valid range [{lo}, {hi}] "
                f"{f.metadata.get('unit', '')}".rstrip()
            )
        object.__setattr__(obj, f.name, number)


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a 400-digit number from a file)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


class _Checked:
    """Mixin: range-check every float field after construction."""

    def __post_init__(self) -> None:
        _check_ranges(self)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; subclasses override."""


@dataclass(frozen=True)
class Gas(_Checked):
    """Air and the polytropic exponents of the Richer-Hurmuzlu chamber model.

    Attributes
    ----------
    gas_constant : float
        Specific gas constant R, J/(kg K).
    heat_capacity_ratio : float
        k = c_p/c_v, dimensionless.
    temperature : float
        Gas temperature T (supply and chambers), K.
    alpha_in, alpha_out, alpha_volume : float
        Exponents of the charging, discharging and volume-change terms of the chamber
        equation (docs/model.md section 3), dimensionless, between 1 (isothermal) and
        ``heat_capacity_ratio`` (adiabatic).
    """

    gas_constant: float = _f(287.0, "J/(kg K)", 50.0, 4200.0,
                              "from SF6 (57) to hydrogen (4124)")
    heat_capacity_ratio: float = _f(1.4, "-", 1.01, 2.0)
    temperature: float = _f(293.15, "K", 150.0, 500.0)
    alpha_in: float = _f(1.4, "-", 1.0, 2.0, "charging exponent (Richer & Hurmuzlu 2000)")
    alpha_out: float = _f(1.0, "-", 1.0, 2.0, "discharging exponent")
    alpha_volume: float = _f(1.2, "-", 1.0, 2.0, "exponent of the volume-change term")

    def _check(self) -> None:
        # polytropic exponents lie between isothermal (1) and adiabatic (k) processes
        for name in ("alpha_in", "alpha_out", "alpha_volume"):
            value = getattr(self, name)
            if value > self.heat_capacity_ratio * (1.0 + 1e-12):
                raise ParameterError(
                    f"Gas.{name} = {value} must not exceed Gas.heat_capacity_ratio = "
                    f"{self.heat_capacity_ratio}: a polytropic exponent lies between the "
                    "isothermal 1 and the adiabatic k"
                )

    @property
    def critical_ratio(self) -> float:
        """Critical pressure ratio P_cr = (2/(k+1))^(k/(k-1)) (~0.528 for air), see
        :func:`critical_pressure_ratio`."""
        return critical_pressure_ratio(self.heat_capacity_ratio)


@dataclass(frozen=True)
class Supply(_Checked):
    """Air supply. Absolute pressures.

    ``line_volume`` > 0 enables a shared supply line: one volume feeding the three valves
    through the regulator orifice ``feed_area``, so its pressure sags when the valves draw
    together. ``line_volume`` = 0 is an ideal, stiff supply at ``pressure``.

    Attributes
    ----------
    atmospheric_pressure : float
        Exhaust and ambient pressure, Pa absolute.
    pressure : float
        Supply (regulator) pressure p_s, Pa absolute; must exceed the atmospheric one.
    line_volume : float
        Volume of the shared supply line, m^3 (0: no line model).
    feed_area : float
        Effective area of the regulator orifice feeding the line, m^2.
    """

    atmospheric_pressure: float = _f(101_325.0, "Pa", 5e4, 1.2e5)
    pressure: float = _f(7.013e5, "Pa", 1.2e5, 2e6, "6 bar gauge; paper does not state it")
    line_volume: float = _f(0.0, "m^3", 0.0, 1.0, "0 disables the supply-line model")
    feed_area: float = _f(8e-6, "m^2", 1e-8, 1e-3, "regulator orifice, estimate")

    def _check(self) -> None:
        if self.pressure <= self.atmospheric_pressure:
            raise ParameterError(
                f"Supply.pressure = {self.pressure} Pa must exceed "
                f"Supply.atmospheric_pressure = {self.atmospheric_pressure} Pa (absolute)"
            )


@dataclass(frozen=True)
class Valve(_Checked):
    """5/3 proportional valve (Festo MPYE-5-M5-010-B).

    The command u in [-1, 1] maps 0-10 V with 5 V = centre (u = (V - 5)/5). u > 0 connects
    supply -> lower (cap) chamber and upper (rod) chamber -> exhaust. Each of the four
    metering edges opens as ``clip((s + underlap)/(1 + underlap), 0, 1)`` of its maximum
    area, with s the spool position (+s for P->A and B->R, -s for P->B and A->R), so the
    centred spool leaks through all four edges (symmetric underlap).

    Attributes
    ----------
    flow_model : str
        ``"sanville"`` (corrected Eq. 13) or ``"iso6358"``.
    effective_area : float
        C_f A_v of one fully open metering edge, m^2.
    underlap : float
        Edge underlap w, fraction of spool travel.
    laminar_ratio : float
        Pressure ratio above which the flow is continued linearly to zero at r = 1.
    sonic_conductance : float
        ISO 6358 sonic conductance C of a fully open edge, m^3/(s Pa) (0: derived from
        ``effective_area`` so that both laws agree when choked).
    iso_critical_ratio : float
        ISO 6358 critical ratio b, dimensionless.
    natural_frequency : float
        Spool natural frequency, Hz.
    damping_ratio : float
        Spool damping ratio, dimensionless.
    """

    flow_model: str = field(default="sanville", metadata={"choices": ("sanville", "iso6358")})
    effective_area: float = _f(1.66e-6, "m^2", 0.0, 1e-3, "C_f A_v; ~100 l/min ANR 6->5 bar")
    underlap: float = _f(0.01, "-", 0.0, 0.5, "centre leakage as a fraction of travel")
    laminar_ratio: float = _f(
        0.999, "-", 0.9, 0.99999, "r above which flow is linearised (ISO 6358 style)"
    )
    sonic_conductance: float = _f(
        0.0, "m^3/(s Pa)", 0.0, 1e-6, "ISO 6358 C; 0 derives it from effective_area"
    )
    iso_critical_ratio: float = _f(0.3, "-", 0.0, 0.99, "ISO 6358 b")
    natural_frequency: float = _f(100.0, "Hz", 1.0, 2000.0, "spool bandwidth (MPYE ~100 Hz)")
    damping_ratio: float = _f(0.7, "-", 0.05, 5.0)

    def _check(self) -> None:
        if not isinstance(self.flow_model, str) or self.flow_model not in ("sanville",
                                                                           "iso6358"):
            raise ParameterError(unknown_choice("Valve.flow_model", self.flow_model,
                                                ("sanville", "iso6358")))


@dataclass(frozen=True)
class Cylinder(_Checked):
    """Double-acting cylinder SMC MDBB40-100Z, mounted vertically, rod up.

    Attributes
    ----------
    bore, rod_diameter, stroke : float
        Piston diameter, rod diameter (smaller than the bore) and full stroke L, m.
    dead_volume_cap, dead_volume_rod : float
        Volume of each chamber at its end of the stroke (cylinder end, fittings,
        tubing), m^3.
    piston_mass : float
        Piston and rod mass M_P, kg.
    gravity : float
        Gravitational acceleration along the rod, m/s^2.
    """

    bore: float = _f(0.040, "m", 1e-3, 0.5)
    rod_diameter: float = _f(0.016, "m", 0.0, 0.5)
    stroke: float = _f(0.100, "m", 1e-3, 5.0)
    dead_volume_cap: float = _f(7.5e-6, "m^3", 1e-7, 1e-2, "cylinder + tubing, estimate")
    dead_volume_rod: float = _f(7.5e-6, "m^3", 1e-7, 1e-2, "cylinder + tubing, estimate")
    piston_mass: float = _f(0.4, "kg", 1e-3, 1e3, "piston + rod, estimate")
    gravity: float = _f(STANDARD_GRAVITY, "m/s^2", 0.0, 100.0, "0 for a horizontal rig")

    def _check(self) -> None:
        if self.rod_diameter >= self.bore:
            raise ParameterError(
                f"Cylinder.rod_diameter = {self.rod_diameter} m must be smaller than "
                f"Cylinder.bore = {self.bore} m"
            )

    @property
    def area_cap(self) -> float:
        """A_d, piston area on the cap (lower) side, m^2."""
        return math.pi * self.bore**2 / 4.0

    @property
    def area_rod_side(self) -> float:
        """A_u = A_d - A_r, annulus area on the rod (upper) side, m^2."""
        return self.area_cap - self.area_rod

    @property
    def area_rod(self) -> float:
        """A_r, rod cross-section, m^2."""
        return math.pi * self.rod_diameter**2 / 4.0

    @property
    def half_stroke(self) -> float:
        """Position limit |x| <= stroke/2, m (x = 0 at mid-stroke)."""
        return self.stroke / 2.0


@dataclass(frozen=True)
class Friction(_Checked):
    """Seal friction: Coulomb + static (Stribeck decay) + viscous, with a stick phase.

    F(v) = sign(v) (F_c + (F_s - F_c) exp(-(v/v_s)^2)) + c v while sliding. A piston
    whose velocity reaches zero sticks while the other forces stay within F_s, and slides
    again once they exceed it (Karnopp-type stick, exact v = 0 while stuck).

    Attributes
    ----------
    coulomb, static : float
        Coulomb friction F_c and static friction F_s >= F_c, N.
    stribeck_velocity : float
        Stribeck velocity v_s, m/s.
    viscous : float
        Viscous coefficient c, N s/m.
    """

    coulomb: float = _f(30.0, "N", 0.0, 1e5, "estimate for a 40 mm bore")
    static: float = _f(42.0, "N", 0.0, 1e5, "1.4 x Coulomb, estimate")
    stribeck_velocity: float = _f(0.01, "m/s", 1e-5, 10.0, "estimate")
    viscous: float = _f(150.0, "N s/m", 0.0, 1e5, "estimate")

    def _check(self) -> None:
        if self.static < self.coulomb:
            raise ParameterError(
                f"Friction.static = {self.static} N must be >= Friction.coulomb = "
                f"{self.coulomb} N"
            )


@dataclass(frozen=True)
class Sensors(_Checked):
    """Position sensor (SMC D-MP100) and piston-side (cap) pressure sensor.

    Attributes
    ----------
    position_noise, position_resolution : float
        Standard deviation of the position noise and quantisation step, m.
    position_rate : float
        Position sample rate, Hz: at least the control rate, or dividing it.
    pressure_noise, pressure_resolution : float
        Standard deviation of the pressure noise and quantisation step, Pa.
    """

    position_noise: float = _f(2e-5, "m", 0.0, 1e-2, "standard deviation, estimate")
    position_resolution: float = _f(1e-5, "m", 0.0, 1e-2, "quantisation step, 0 = none")
    position_rate: float = _f(1000.0, "Hz", 0.1, 1e6, "sample rate; held between samples")
    pressure_noise: float = _f(500.0, "Pa", 0.0, 1e5, "standard deviation, estimate")
    pressure_resolution: float = _f(100.0, "Pa", 0.0, 1e5)


@dataclass(frozen=True)
class Geometry(_Checked):
    """Platform geometry: the three cylinders stand on a circle of this radius.

    The default 83.10 mm (triangle side 143.9 mm) reproduces the paper's stated
    +-22.63 deg tilt for +-30 mm strokes: alpha = arctan(sqrt(3)*60 mm / (3 r)).

    Attributes
    ----------
    radius : float
        Radius r of the circle the cylinders stand on, m.
    """

    radius: float = _f(0.08310, "m", 1e-3, 10.0)


@dataclass(frozen=True)
class Plate(_Checked):
    """Optional rigid plate carried by the three rods (the paper's rig had none yet).

    Its mass and inertia are mapped to leg space through the kinematics: the leg mass
    matrix gains A^T diag(I_yy, I_xx, m) A, with A the Eq. 9 matrix (small-angle map;
    velocity-product terms are neglected, tilt stays below ~25 deg).

    Attributes
    ----------
    enabled : bool
        Whether the plate is modelled.
    mass : float
        Plate mass m, kg (a third of its weight rests on each rod).
    inertia_xx, inertia_yy : float
        Moments of inertia about the x and y axes through the centroid, kg m^2.
    """

    enabled: bool = False
    mass: float = _f(1.5, "kg", 0.0, 1e4)
    inertia_xx: float = _f(1.3e-3, "kg m^2", 0.0, 1e3, "uniform triangle, side 144 mm")
    inertia_yy: float = _f(1.3e-3, "kg m^2", 0.0, 1e3, "uniform triangle, side 144 mm")

    def _check(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ParameterError(
                f"Plate.enabled must be true or false, got {_short(self.enabled)}")


@dataclass(frozen=True)
class Branch(_Checked):
    """How one branch (valve + cylinder + tubing) differs from the nominal one.

    Attributes
    ----------
    friction_scale, viscous_scale : float
        Factors on the Coulomb and static friction, and on the viscous coefficient.
    null_offset : float
        Valve null offset, fraction of spool travel (added to the spool position).
    dead_volume_scale, valve_area_scale : float
        Factors on both dead volumes and on the valve's effective area.
    payload : float
        External mass M_L carried by this rod, kg.
    """

    friction_scale: float = _f(1.0, "-", 0.0, 100.0, "scales Coulomb and static friction")
    viscous_scale: float = _f(1.0, "-", 0.0, 100.0)
    null_offset: float = _f(0.0, "-", -0.5, 0.5, "valve null offset, fraction of travel")
    dead_volume_scale: float = _f(1.0, "-", 0.1, 10.0, "branch-to-branch scatter")
    valve_area_scale: float = _f(1.0, "-", 0.0, 10.0)
    payload: float = _f(0.0, "kg", 0.0, 1e4, "external mass M_L on this rod")


@dataclass(frozen=True)
class PlantParams:
    """All physical parameters of one platform.

    Attributes
    ----------
    gas, supply, valve, cylinder, friction, sensors, geometry, plate
        The sections (:class:`Gas`, :class:`Supply`, ...), shared by the three branches.
    branches : tuple of Branch
        How each of the three branches differs from the nominal one.
    """

    gas: Gas = field(default_factory=Gas)
    supply: Supply = field(default_factory=Supply)
    valve: Valve = field(default_factory=Valve)
    cylinder: Cylinder = field(default_factory=Cylinder)
    friction: Friction = field(default_factory=Friction)
    sensors: Sensors = field(default_factory=Sensors)
    geometry: Geometry = field(default_factory=Geometry)
    plate: Plate = field(default_factory=Plate)
    branches: tuple[Branch, Branch, Branch] = field(
        default_factory=lambda: (Branch(), Branch(), Branch())
    )

    def __post_init__(self) -> None:
        if len(self.branches) != 3 or not all(isinstance(b, Branch) for b in self.branches):
            raise ParameterError(
                f"PlantParams.branches must be three Branch objects, got {self.branches!r}"
            )
        self._check_loads()
        self._check_plate()

    #: Largest radius of gyration of the plate, in units of ``geometry.radius``.
    PLATE_GYRATION_LIMIT = 10.0

    def _check_plate(self) -> None:
        """An enabled plate's inertia must belong to a body of its mass that rests on the
        legs: a radius of gyration sqrt(I/m) beyond PLATE_GYRATION_LIMIT leg radii (the
        default plate's is 0.35) would be a plate overhanging its legs tenfold, or inertia
        without mass."""
        plate = self.plate
        if not plate.enabled:
            return
        reach = self.PLATE_GYRATION_LIMIT * self.geometry.radius
        for name in ("inertia_xx", "inertia_yy"):
            inertia = getattr(plate, name)
            if inertia > plate.mass * reach * reach:
                raise ParameterError(
                    f"Plate.{name} = {inertia:g} kg m^2 needs a radius of gyration "
                    f"sqrt(I / Plate.mass) above {self.PLATE_GYRATION_LIMIT:g} x "
                    f"Geometry.radius = {reach:g} m (Plate.mass = {plate.mass:g} kg): "
                    f"at most {plate.mass * reach * reach:.4g} kg m^2 for this mass"
                )

    def _check_loads(self) -> None:
        """Every leg must be able to hold its weight at supply pressure: a load heavier
        than (p_s - p_atm) A_cap only ever rests on its lower stop, where its fall would
        compress the cap chamber far beyond anything the model is meant for."""
        cyl, sup = self.cylinder, self.supply
        lift = (sup.pressure - sup.atmospheric_pressure) * cyl.area_cap
        plate_share = self.plate.mass / 3.0 if self.plate.enabled else 0.0
        for i, b in enumerate(self.branches):
            mass = cyl.piston_mass + b.payload + plate_share
            weight = mass * cyl.gravity
            if weight >= lift:
                raise ParameterError(
                    f"branch {i} weighs {mass:.4g} kg x {cyl.gravity:.4g} m/s^2 = "
                    f"{weight:.4g} N (piston, branches[{i}].payload and a third of the plate), "
                    f"more than its cylinder lifts at supply pressure, (supply.pressure - "
                    f"supply.atmospheric_pressure) x bore area = {lift:.4g} N: lower the "
                    "load or raise supply.pressure or cylinder.bore"
                )

    def replace(self, **changes: Any) -> PlantParams:
        """Copy with nested overrides: ``p.replace(friction={"coulomb": 20.0})``.

        ``branches`` takes a list of three tables, each merged into that branch (so
        ``branches=[{"payload": 1.0}] * 3`` keeps a preset's friction and offset scatter).

        Parameters
        ----------
        **changes
            Section name (``gas``, ``supply``, ``valve``, ``cylinder``, ``friction``,
            ``sensors``, ``geometry``, ``plate``) -> table of field overrides, or
            ``branches`` -> list of three tables.

        Returns
        -------
        PlantParams
            A new, range-checked parameter set; this one is unchanged.

        Raises
        ------
        ParameterError
            For an unknown section or field (with the valid ones) or a value outside its range.
        """
        return from_dict(_merge_params(to_dict(self), changes))


_SECTIONS: dict[str, type] = {
    "gas": Gas,
    "supply": Supply,
    "valve": Valve,
    "cylinder": Cylinder,
    "friction": Friction,
    "sensors": Sensors,
    "geometry": Geometry,
    "plate": Plate,
}


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _merge_params(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Merge overrides into a :func:`to_dict` tree; branch tables merge one by one."""
    over = dict(over)
    branches = over.get("branches")
    if isinstance(branches, (list, tuple)):
        over["branches"] = [
            _merge(b0, b) if isinstance(b, dict) else b
            for b0, b in zip(base["branches"], branches, strict=False)
        ] + list(branches[3:])
    return _merge(base, over)


def to_dict(params: PlantParams) -> dict[str, Any]:
    """Nested plain dict (TOML-ready); branches as a list of three tables.

    Parameters
    ----------
    params : PlantParams
        The parameter set.

    Returns
    -------
    dict[str, Any]
        Section name -> {field: value} in SI units, ``branches`` -> list of three tables.
    """
    d: dict[str, Any] = {name: dataclasses.asdict(getattr(params, name)) for name in _SECTIONS}
    d["branches"] = [dataclasses.asdict(b) for b in params.branches]
    return d


def _build(cls: type, values: Any, where: str) -> Any:
    if not isinstance(values, dict):
        raise ParameterError(f"[{where}] must be a table of fields, got {_short(values)}")
    valid = [f.name for f in fields(cls)]
    for key in values:
        if key not in valid:
            raise ParameterError(unknown_choice(f"key in [{where}]", key, valid))
    return cls(**values)


def from_dict(data: dict[str, Any]) -> PlantParams:
    """Inverse of :func:`to_dict`; missing keys take their defaults, unknown keys raise.

    Parameters
    ----------
    data : dict[str, Any]
        A tree as written by :func:`to_dict`, possibly partial.

    Returns
    -------
    PlantParams
        The range-checked parameter set.

    Raises
    ------
    ParameterError
        For an unknown section or key (with the valid ones), a branch list that is not
        three tables, or a value outside its range.
    """
    valid = [*_SECTIONS, "branches"]
    for key in data:
        if key not in valid:
            raise ParameterError(unknown_choice("parameter section", key, valid))
    kwargs: dict[str, Any] = {
        name: _build(cls, data[name], name) for name, cls in _SECTIONS.items() if name in data
    }
    if "branches" in data:
        branches = data["branches"]
        if not isinstance(branches, list) or len(branches) != 3:
            raise ParameterError(
                f"[branches] must be a list of exactly 3 tables, got {_short(branches)}"
            )
        kwargs["branches"] = tuple(
            _build(Branch, b, f"branches[{i}]") for i, b in enumerate(branches)
        )
    return PlantParams(**kwargs)


def _paper_rig() -> PlantParams:
    return PlantParams(
        branches=(
            Branch(friction_scale=1.00, viscous_scale=1.00, null_offset=+0.010,
                   dead_volume_scale=1.00),
            Branch(friction_scale=1.25, viscous_scale=1.15, null_offset=-0.015,
                   dead_volume_scale=1.30),
            Branch(friction_scale=0.80, viscous_scale=0.90, null_offset=+0.005,
                   dead_volume_scale=0.85),
        )
    )


PRESETS = {"ideal": PlantParams, "paper-rig": _paper_rig}

#: one line per preset (``pneuma-tune list plants``)
PRESET_DESCRIPTIONS: dict[str, str] = {
    "ideal": "three identical branches at the default parameters (no scatter)",
    "paper-rig": "the paper's rig with estimated branch scatter: friction x1.00/1.25/0.80, "
                 "null offsets, dead volumes (the default plant)",
}


def preset(name: str) -> PlantParams:
    """A named parameter set: one of :data:`PRESETS` (``ideal``, ``paper-rig``).

    Parameters
    ----------
    name : str
        ``"ideal"`` (three identical branches) or ``"paper-rig"`` (branches that differ, see
        the module docstring).

    Returns
    -------
    PlantParams
        A fresh parameter set.

    Raises
    ------
    ParameterError
        For an unknown name (with a suggestion and the valid choices).
    """
    try:
        return PRESETS[name]()
    except KeyError:
        raise ParameterError(unknown_choice("plant preset", name, PRESETS)) from None


#: the preset a plant file without a ``base`` key starts from (the default plant of the
#: envs and of ``pneuma-tune``)
DEFAULT_PRESET = "paper-rig"
#: the keys of a gains file (``best_gains.json``, ``pneuma-tune export``): a document
#: holding them is named as one when it is given as a plant
_GAIN_FILE_KEYS = frozenset({"controller", "gains"})


def _what_a_plant_is() -> str:
    return (f"a plant is a preset name ({', '.join(PRESETS)}) or a plant TOML file "
            "(docs/model.md, 'Plant files')")


def _gains_file(path: str | Path) -> ParameterError:
    return ParameterError(f"plant {str(path)!r} is a gains file (best_gains.json format); "
                          f"{_what_a_plant_is()}")


def load(path: str | Path) -> PlantParams:
    """Load parameters from a plant TOML file: a base preset with the file's tables
    merged in.

    The base is the preset named by a top-level ``base = "name"`` (one of
    :data:`PRESETS`; ``preset = "name"``, the older spelling, means the same), else
    :data:`DEFAULT_PRESET` (``paper-rig``, the default plant), so a file that changes a
    few fields changes the default plant in those fields only. A file written by
    :func:`save` holds every field, so its base does not matter.

    Parameters
    ----------
    path : str or pathlib.Path
        TOML file with the tables of :func:`to_dict` (any subset) and optionally
        ``base = "name"``.

    Returns
    -------
    PlantParams
        The base preset with the file's values merged in.

    Raises
    ------
    ParameterError
        If the file cannot be read or parsed, is empty (no base and no table), is a
        gains file, names an unknown base preset (or both ``base`` and ``preset``), an
        unknown section or key, or holds a value outside its range.
    """
    data = read_toml(path, "plant file", ParameterError)
    name = repr(str(path))
    if not data:
        raise ParameterError(
            f"plant file {name} is empty: give the tables to change (they overlay "
            f"the {DEFAULT_PRESET!r} preset) or base = \"<preset>\" ({', '.join(PRESETS)})")
    if set(data) >= _GAIN_FILE_KEYS:
        raise _gains_file(path)
    if "base" in data and "preset" in data:
        raise ParameterError(f"plant file {name} gives both 'base' and 'preset' (the older "
                             "name of 'base'): keep one")
    key = "base" if "base" in data else "preset"
    base_name = data.pop(key, DEFAULT_PRESET)
    if not isinstance(base_name, str) or base_name not in PRESETS:
        raise ParameterError(f"{key} = {_short(base_name)} in plant file {name} must be a "
                             f"preset name, one of {', '.join(PRESETS)}"
                             f"{did_you_mean(str(base_name), PRESETS)}")
    return from_dict(_merge_params(to_dict(preset(base_name)), data))


def save(params: PlantParams, path: str | Path) -> None:
    """Write every parameter (fully resolved, no preset reference) to TOML.

    Parameters
    ----------
    params : PlantParams
        The parameter set.
    path : str or pathlib.Path
        TOML file to write; :func:`load` reads it back to an equal parameter set.
    """
    import tomli_w

    Path(path).write_text(tomli_w.dumps(to_dict(params)))


def resolve(plant: str | Path | PlantParams) -> PlantParams:
    """Accept a preset name, a TOML path or a :class:`PlantParams`.

    Parameters
    ----------
    plant : str, pathlib.Path or PlantParams
        A preset name, a ``.toml`` path (see :func:`load`) or a parameter set (returned
        as is). A string that looks like a path (it holds a ``/`` or a ``.``, or names an
        existing file) is taken as one.

    Returns
    -------
    PlantParams
        The parameter set.

    Raises
    ------
    ParameterError
        For an unknown preset (with a suggestion), a path that does not exist, a folder,
        a gains file (``best_gains.json``) or another file that is not a plant TOML, an
        unreadable or invalid file, or any other type.
    """
    if isinstance(plant, PlantParams):
        return plant
    if isinstance(plant, str) and plant in PRESETS:
        return preset(plant)
    if isinstance(plant, Path) or (isinstance(plant, str) and plant.endswith(".toml")):
        return load(plant)
    if isinstance(plant, str):
        if _looks_like_path(plant):
            _not_a_plant_file(Path(plant))
        return preset(plant)
    raise ParameterError(
        f"plant must be a preset name, a .toml path or PlantParams, got {plant!r}"
    )


def _looks_like_path(text: str) -> bool:
    """A preset name holds neither a path separator nor a dot; a path usually does."""
    if "\x00" in text:
        return False
    return any(c in text for c in "/\\.") or (text != "" and os.path.exists(text))


def _not_a_plant_file(path: Path) -> None:
    """Raise the error for ``path`` given as a plant, not being a ``.toml`` file."""
    name = repr(str(path))
    try:
        if not path.exists():
            raise ParameterError(f"plant {name}: no such file; {_what_a_plant_is()}")
        if path.is_dir():
            raise ParameterError(f"plant {name} is a folder; {_what_a_plant_is()}")
        with path.open("rb") as f:
            head = f.read(1 << 20)
    except OSError as exc:
        raise ParameterError(f"plant {name} cannot be read ({exc.strerror or exc}); "
                             f"{_what_a_plant_is()}") from None
    import json

    try:
        doc = json.loads(head.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        doc = None
    if isinstance(doc, dict) and set(doc) >= _GAIN_FILE_KEYS:
        raise _gains_file(path)
    raise ParameterError(f"plant {name} is not a plant TOML file (its name does not end in "
                         f".toml); {_what_a_plant_is()}")


def plant_label(plant: str | Path | PlantParams) -> str:
    """A short name of a plant as a user gave it (for titles and tables).

    Parameters
    ----------
    plant : str, pathlib.Path or PlantParams
        As :func:`resolve` takes it.

    Returns
    -------
    str
        The preset name, the file name without ``.toml`` for a TOML path, or
        ``"custom"`` for a parameter set.

    Examples
    --------
    >>> plant_label("paper-rig"), plant_label("rigs/mine.toml"), plant_label(PlantParams())
    ('paper-rig', 'mine', 'custom')
    """
    if isinstance(plant, PlantParams):
        return "custom"
    return Path(plant).stem if str(plant).endswith(".toml") else str(plant)
