"""The plant parameters a fit adjusts: dotted names, bounds and the scaled search space.

A parameter is named as in a plant TOML file, with dots:

* ``section.field`` -- a field shared by the three branches (``friction.coulomb``,
  ``valve.effective_area``, ``supply.pressure``, ``cylinder.dead_volume_cap``, ...);
* ``branches[i].field`` -- one branch's field, i in 0..2 (``branches[1].null_offset``);
* ``branches[*].field`` -- shorthand for the three per-branch parameters;
* ``branches.field`` -- one value that all three branches share.

Only numeric fields with a declared range can be fitted. Each parameter has bounds (given,
or by default a factor :data:`DEFAULT_FACTOR` either side of the base value, or
+-:data:`SIGNED_HALF_WIDTH` of its range for a signed field such as a null offset), within
its declared range. The search works on z in [-1, 1] per parameter: logarithmic where the
bounds span a factor :data:`LOG_RATIO` or more and are positive, linear otherwise.

Coupled fields: fitting ``friction.coulomb`` without ``friction.static`` keeps the base's
static/Coulomb ratio (a friction *level*), so that the static friction never falls below the
Coulomb friction; the other cross-field checks of :mod:`pneuma_gym.params` apply as they
are, and a candidate that fails one is infeasible (:meth:`ParameterSpace.apply` raises).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pneuma_gym.errors import ParameterError, did_you_mean
from pneuma_gym.params import Branch, PlantParams, from_dict, to_dict

#: Default bounds of a positive parameter: [base / DEFAULT_FACTOR, base * DEFAULT_FACTOR].
DEFAULT_FACTOR = 3.0
#: Default bounds of a signed parameter (range below 0): base +- this fraction of its range.
SIGNED_HALF_WIDTH = 0.05
#: Bounds spanning at least this ratio (and positive) are searched logarithmically.
LOG_RATIO = 4.0
#: The parameters fitted when none are named: what differs most between rigs of one
#: design and what the paper-rig preset only guesses (its friction scatter and valve
#: offsets), plus the valve's flow area and the viscous friction they are tied to.
DEFAULT_PARAMETERS = (
    "branches[*].friction_scale",
    "branches[*].null_offset",
    "valve.effective_area",
    "friction.viscous",
)

_NAME = re.compile(r"^(?P<section>[a-z_]+)(?:\[(?P<index>[^\]]*)\])?\.(?P<field>[a-z_]+)$")


@dataclass(frozen=True)
class FitParameter:
    """One fitted scalar.

    Attributes
    ----------
    name : str
        Dotted name (``friction.coulomb``, ``branches[1].null_offset``, ``branches.payload``).
    low, high : float
        Bounds, in the field's unit.
    log : bool
        Whether z maps logarithmically onto [low, high].
    unit : str
        The field's unit (``"N"``, ``"m^2"``, ``"-"``).
    """

    name: str
    low: float
    high: float
    log: bool
    unit: str

    def to_value(self, z: np.ndarray | float) -> np.ndarray:
        """Physical value(s) of z in [-1, 1] (clipped into it)."""
        z = np.clip(np.asarray(z, dtype=float), -1.0, 1.0)
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            return np.exp(lo + (z + 1.0) * 0.5 * (hi - lo))
        return self.low + (z + 1.0) * 0.5 * (self.high - self.low)

    def to_z(self, value: np.ndarray | float) -> np.ndarray:
        """z in [-1, 1] of physical value(s) (clipped into the bounds)."""
        v = np.clip(np.asarray(value, dtype=float), self.low, self.high)
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            return 2.0 * (np.log(v) - lo) / (hi - lo) - 1.0
        return 2.0 * (v - self.low) / (self.high - self.low) - 1.0

    def dvalue_dz(self, value: float) -> float:
        """d value / d z at ``value`` (for confidence intervals in physical units)."""
        if self.log:
            return value * 0.5 * (math.log(self.high) - math.log(self.low))
        return 0.5 * (self.high - self.low)


def _field_meta(section: str, field: str, where: str) -> tuple[Any, str]:
    """(dataclass field, unit) of ``section.field``; ParameterError naming the choices."""
    params = PlantParams()
    sections = [f.name for f in dataclasses.fields(PlantParams)]
    if section not in sections:
        raise ParameterError(f"fit parameter {where!r}: unknown section {section!r}"
                             f"{did_you_mean(section, sections)}; valid: "
                             f"{', '.join(sections)}")
    cls = Branch if section == "branches" else type(getattr(params, section))
    numeric = [f for f in dataclasses.fields(cls) if "range" in f.metadata]
    names = [f.name for f in numeric]
    for f in numeric:
        if f.name == field:
            return f, f.metadata.get("unit", "")
    raise ParameterError(f"fit parameter {where!r}: {field!r} is not a numeric field of "
                         f"[{section}]{did_you_mean(field, names)}; valid: {', '.join(names)}")


def expand_names(names: str | Sequence[str]) -> list[str]:
    """Split a comma-separated list and expand ``branches[*].field`` into three names.

    Raises
    ------
    ParameterError
        A malformed name, a branch index outside 0..2, or a name given twice.
    """
    items = names.split(",") if isinstance(names, str) else list(names)
    out: list[str] = []
    for raw in items:
        name = str(raw).strip()
        if not name:
            continue
        m = _NAME.match(name)
        if m is None:
            raise ParameterError(f"fit parameter {name!r} is not 'section.field', "
                                 "'branches[i].field', 'branches[*].field' or "
                                 "'branches.field' (e.g. friction.coulomb)")
        section, index, field = m["section"], m["index"], m["field"]
        if index is not None and section != "branches":
            raise ParameterError(f"fit parameter {name!r}: only branches take an index")
        if index == "*":
            out.extend(f"branches[{i}].{field}" for i in range(3))
        elif index is not None and index not in ("0", "1", "2"):
            raise ParameterError(f"fit parameter {name!r}: branch index {index!r} must be "
                                 "0, 1, 2 or *")
        else:
            out.append(name)
    for i, name in enumerate(out):
        if name in out[:i]:
            raise ParameterError(f"fit parameter {name!r} is named twice")
        shared = re.sub(r"\[\d\]", "", name)
        if name != shared and shared in out:
            raise ParameterError(f"fit parameters {shared!r} (shared) and {name!r} "
                                 "(one branch) set the same field; choose one")
    if not out:
        raise ParameterError("no fit parameters named")
    return out


def _split(name: str) -> tuple[str, int | None, str]:
    m = _NAME.match(name)
    assert m is not None  # expand_names checked it
    index = m["index"]
    return m["section"], (int(index) if index is not None else None), m["field"]


def base_value(base: PlantParams, name: str) -> float:
    """The value of ``name`` in ``base`` (for ``branches.field``: branch 0's)."""
    section, index, field = _split(name)
    if section == "branches":
        return float(getattr(base.branches[index or 0], field))
    return float(getattr(getattr(base, section), field))


def _default_bounds(value: float, lo: float, hi: float, name: str) -> tuple[float, float]:
    if lo < 0.0:
        half = SIGNED_HALF_WIDTH * (hi - lo)
        return max(lo, value - half), min(hi, value + half)
    if value <= 0.0:
        raise ParameterError(f"fit parameter {name!r} is 0 in the base plant, so it has no "
                             f"default bounds: give them, e.g. --bounds {name}=LO:HI "
                             f"(its valid range is [{lo:g}, {hi:g}])")
    return max(lo, value / DEFAULT_FACTOR), min(hi, value * DEFAULT_FACTOR)


@dataclass(frozen=True)
class ParameterSpace:
    """The fitted parameters of a plant and the map between z in [-1, 1]^P and plants.

    Attributes
    ----------
    base : PlantParams
        The plant every candidate starts from (its other fields stay as they are).
    parameters : tuple of FitParameter
        The P fitted scalars, in order.
    """

    base: PlantParams
    parameters: tuple[FitParameter, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """The P dotted names."""
        return tuple(p.name for p in self.parameters)

    @property
    def size(self) -> int:
        """P, the number of fitted scalars."""
        return len(self.parameters)

    def values(self, z: np.ndarray) -> np.ndarray:
        """Physical values (..., P) of z (..., P) in [-1, 1]."""
        z = np.asarray(z, dtype=float)
        return np.stack([p.to_value(z[..., i]) for i, p in enumerate(self.parameters)],
                        axis=-1)

    def z(self, values: np.ndarray | Sequence[float]) -> np.ndarray:
        """z (..., P) of physical values (..., P)."""
        v = np.asarray(values, dtype=float)
        return np.stack([p.to_z(v[..., i]) for i, p in enumerate(self.parameters)], axis=-1)

    def base_values(self) -> np.ndarray:
        """(P,) values of the base plant, clipped into the bounds."""
        return np.array([min(max(base_value(self.base, p.name), p.low), p.high)
                         for p in self.parameters])

    def apply(self, values: np.ndarray | Sequence[float]) -> PlantParams:
        """The base plant with the P values set.

        Raises
        ------
        ParameterError
            Values that fail a range or cross-field check (an infeasible candidate).
        """
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (self.size,):
            raise ParameterError(f"got {v.shape[0]} values for the {self.size} fit "
                                 f"parameters {', '.join(self.names)}")
        tree = to_dict(self.base)
        fitted = set(self.names)
        for p, value in zip(self.parameters, v, strict=True):
            section, index, field = _split(p.name)
            if section == "branches":
                for i in ([index] if index is not None else range(3)):
                    tree["branches"][i][field] = float(value)
            else:
                if (section, field) == ("friction", "coulomb") and \
                        "friction.static" not in fitted:
                    ratio = self.base.friction.static / max(self.base.friction.coulomb, 1e-300)
                    tree["friction"]["static"] = float(value) * ratio
                tree[section][field] = float(value)
        return from_dict(tree)

    def as_dict(self, values: np.ndarray | Sequence[float]) -> dict[str, float]:
        """Name -> value."""
        return {n: float(v) for n, v in zip(self.names, values, strict=True)}


#: Sections whose fields are not probed as parameters left out of a fit: the sensor model
#: sets the noise level, not the replayed positions.
UNPROBED_SECTIONS = ("sensors",)


def declared_names(exclude: Sequence[str] = ()) -> list[str]:
    """Every dotted name a fit can take (numeric fields with a declared range), the
    branches' fields both shared (``branches.field``) and per branch, without the sensor
    model's (:data:`UNPROBED_SECTIONS`) and without any that sets a field of ``exclude``
    (the fitted names: ``branches.field`` and ``branches[i].field`` set one another's).

    Parameters
    ----------
    exclude
        Dotted names already fitted.

    Returns
    -------
    list of str
        The names, in the order of the plant's sections and fields.
    """
    taken = {re.sub(r"\[\d\]", "", n) for n in exclude}
    fitted = set(exclude)
    out: list[str] = []
    for section in (f.name for f in dataclasses.fields(PlantParams)):
        if section in UNPROBED_SECTIONS:
            continue
        cls = Branch if section == "branches" else type(getattr(PlantParams(), section))
        if not dataclasses.is_dataclass(cls):
            continue
        for f in dataclasses.fields(cls):
            if "range" not in f.metadata:
                continue
            name = f"{section}.{f.name}"
            if section != "branches":
                if name not in fitted:
                    out.append(name)
                continue
            per = [f"branches[{i}].{f.name}" for i in range(3)]
            if name in taken:  # a branch's (or the shared) value is fitted
                out.extend(n for n in per if n not in fitted and name not in fitted)
                continue
            out.extend([name, *per])
    return out


def parameter_space(base: PlantParams, names: str | Sequence[str] | None = None,
                    bounds: Mapping[str, tuple[float, float]] | None = None
                    ) -> ParameterSpace:
    """The fit parameters ``names`` of ``base`` with their bounds.

    Parameters
    ----------
    base
        The starting plant (e.g. ``preset("paper-rig")``).
    names
        Dotted names, a comma-separated string or a sequence; None:
        :data:`DEFAULT_PARAMETERS`. ``branches[*].f`` expands to three parameters.
    bounds
        Name -> (low, high) in the field's unit, overriding the defaults; a
        ``branches[*].f`` key applies to the three branches.

    Returns
    -------
    ParameterSpace

    Raises
    ------
    ParameterError
        Unknown names (with suggestions), bounds not inside the declared range, low >= high,
        bounds for a parameter that is not fitted, or a base value of 0 without bounds.
    """
    expanded = expand_names(names if names is not None else DEFAULT_PARAMETERS)
    given: dict[str, tuple[float, float]] = {}
    for key, pair in (bounds or {}).items():
        for name in expand_names(key):
            if name not in expanded:
                raise ParameterError(f"bounds given for {name!r}, which is not fitted"
                                     f"{did_you_mean(name, expanded)}; fitted: "
                                     f"{', '.join(expanded)}")
            given[name] = pair
    out = []
    for name in expanded:
        section, _, field = _split(name)
        meta, unit = _field_meta(section, field, name)
        lo, hi = meta.metadata["range"]
        if name in given:
            low, high = (float(b) for b in given[name])
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ParameterError(f"bounds of {name!r} = {low:g}:{high:g} must be finite "
                                     "with low < high")
            if low < lo or high > hi:
                raise ParameterError(f"bounds of {name!r} = {low:g}:{high:g} {unit} leave "
                                     f"its valid range [{lo:g}, {hi:g}] {unit}")
        else:
            low, high = _default_bounds(base_value(base, name), lo, hi, name)
        log = low > 0.0 and high / low >= LOG_RATIO
        out.append(FitParameter(name=name, low=low, high=high, log=log, unit=unit))
    return ParameterSpace(base=base, parameters=tuple(out))
