"""Gain layouts, physical bounds, the normalised [-1, 1] map and JSON persistence.

Units: errors are in metres and valve commands in [-1, 1], so a proportional gain of 50 /m
opens the valve fully at 20 mm of error.

Layouts
-------
``pid``, ``shared`` (3): Kp (1/m), Ki (1/(m s)), Kd (s/m) -- Eq. 25 with Ki = 1/T_I and
Kd = T_D, the same gains on the three loops (as in the paper).
``pid``, ``per-loop`` (9): Kp1, Kp2, Kp3, Ki1, ..., Kd3.
``cooperative``, ``shared`` (4): average-loop Kp_a, Ki_a and difference-loop Kp_d, Ki_d,
the same for the three pairs.
``cooperative``, ``per-loop`` (12): Kp_a_A, Ki_a_A, Kp_d_A, Ki_d_A, then pairs B and C
(A = cylinders 1-2, B = 2-3, C = 3-1).

Every gain has physical bounds; :meth:`GainLayout.to_normalized` maps them bijectively to
[-1, 1], on a log scale (all gains here span decades). Bounds are wide enough to include
unstable settings on purpose: the tuner must be able to find the edge.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.toml_files import read_text

CONTROLLERS = ("pid", "cooperative")
LAYOUTS = ("shared", "per-loop")
PAIRS = ((0, 1), (1, 2), (2, 0))
PAIR_NAMES = ("A", "B", "C")


@dataclass(frozen=True)
class GainSpec:
    """One gain: name, unit and log-scale bounds [lo, hi] (lo > 0)."""

    name: str
    unit: str
    lo: float
    hi: float


_PID_BASE = (
    GainSpec("Kp", "1/m", 1.0, 1000.0),
    GainSpec("Ki", "1/(m s)", 0.1, 2000.0),
    GainSpec("Kd", "s/m", 1e-4, 5.0),
)
_COOP_BASE = (
    GainSpec("Kp_a", "1/m", 1.0, 1000.0),
    GainSpec("Ki_a", "1/(m s)", 0.1, 2000.0),
    GainSpec("Kp_d", "1/m", 0.1, 1000.0),
    GainSpec("Ki_d", "1/(m s)", 0.01, 2000.0),
)


@dataclass(frozen=True)
class GainLayout:
    """How a controller's gains are laid out in a vector."""

    controller: str
    layout: str

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ParameterError(unknown_choice("controller", self.controller, CONTROLLERS))
        if self.layout not in LAYOUTS:
            raise ParameterError(unknown_choice("gain layout", self.layout, LAYOUTS))

    @property
    def specs(self) -> tuple[GainSpec, ...]:
        """The gains in vector order."""
        if self.controller == "pid":
            if self.layout == "shared":
                return _PID_BASE
            return tuple(GainSpec(f"{g.name}{i + 1}", g.unit, g.lo, g.hi)
                         for g in _PID_BASE for i in range(3))
        if self.layout == "shared":
            return _COOP_BASE
        return tuple(GainSpec(f"{g.name}_{p}", g.unit, g.lo, g.hi)
                     for p in PAIR_NAMES for g in _COOP_BASE)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.specs)

    @property
    def size(self) -> int:
        return len(self.specs)

    @property
    def lower(self) -> np.ndarray:
        return np.array([g.lo for g in self.specs])

    @property
    def upper(self) -> np.ndarray:
        return np.array([g.hi for g in self.specs])

    def check(self, values: Any) -> np.ndarray:
        """Validate physical gains (shape (size,) or (M, size)); returns float64 array."""
        try:
            v = np.asarray(values, dtype=float)
        except (TypeError, ValueError, OverflowError):
            text = repr(values)
            raise ParameterError(
                f"{self.controller}/{self.layout} gains must be {self.size} numbers "
                f"({', '.join(self.names)}), got {text if len(text) <= 80 else text[:77] + '...'}"
            ) from None
        if v.shape[-1:] != (self.size,) or v.ndim > 2:
            raise ParameterError(
                f"{self.controller}/{self.layout} gains need {self.size} values "
                f"({', '.join(self.names)}), got shape {v.shape}"
            )
        bad = ~np.isfinite(v) | (v < 0)
        if bad.any():
            idx = np.argwhere(bad)[0]
            raise ParameterError(
                f"gain {self.names[idx[-1]]} = {v[tuple(idx)]} must be finite and >= 0"
            )
        return v

    def to_normalized(self, values: Any) -> np.ndarray:
        """Physical gains -> [-1, 1] (log scale; clipped to the bounds)."""
        v = np.clip(self.check(values), self.lower, self.upper)
        lo, hi = np.log(self.lower), np.log(self.upper)
        return 2.0 * (np.log(v) - lo) / (hi - lo) - 1.0

    def from_normalized(self, z: Any) -> np.ndarray:
        """[-1, 1] -> physical gains; values outside [-1, 1] are clipped."""
        z = np.asarray(z, dtype=float)
        if z.shape[-1:] != (self.size,):
            raise ParameterError(
                f"normalised {self.controller}/{self.layout} gains need {self.size} values, "
                f"got shape {z.shape}"
            )
        if not np.all(np.isfinite(z)):
            raise ParameterError(f"normalised gains must be finite, got {z}")
        z = np.clip(z, -1.0, 1.0)
        lo, hi = np.log(self.lower), np.log(self.upper)
        return np.exp(lo + (z + 1.0) * 0.5 * (hi - lo))

    def expand(self, values: Any) -> np.ndarray:
        """Physical gains -> the kernel's 12-vector (PID: Kp[3], Ki[3], Kd[3], 0, 0, 0;
        cooperative: Kp_a, Ki_a, Kp_d, Ki_d for pairs A, B, C). Shape (..., 12)."""
        v = self.check(values)
        out = np.zeros((*v.shape[:-1], 12))
        if self.controller == "pid":
            if self.layout == "shared":
                out[..., 0:9] = np.repeat(v, 3, axis=-1)
            else:
                out[..., 0:9] = v
        elif self.layout == "shared":
            out[..., :] = np.tile(v, 3)
        else:
            out[..., :] = v
        return out


def layout_for(controller: str, layout: str = "shared") -> GainLayout:
    """The :class:`GainLayout` of a controller (``pid`` | ``cooperative``)."""
    return GainLayout(controller, layout)


@dataclass(frozen=True)
class GainSet:
    """Physical gains with the controller and layout they belong to."""

    controller: str
    layout: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        v = self.gain_layout.check(self.values)
        object.__setattr__(self, "values", tuple(float(x) for x in v))

    @property
    def gain_layout(self) -> GainLayout:
        return GainLayout(self.controller, self.layout)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.gain_layout.names, self.values, strict=True))

    @classmethod
    def from_dict(cls, controller: str, layout: str, gains: dict[str, float]) -> GainSet:
        gl = GainLayout(controller, layout)
        unknown = [k for k in gains if k not in gl.names]
        if unknown:
            raise ParameterError(unknown_choice(f"{controller}/{layout} gain", unknown[0],
                                                gl.names))
        missing = [n for n in gl.names if n not in gains]
        if missing:
            raise ParameterError(f"{controller}/{layout} gains are missing {missing}")
        return cls(controller, layout, tuple(gains[n] for n in gl.names))

    def to_json(self) -> str:
        gl = self.gain_layout
        return json.dumps({
            "controller": self.controller,
            "layout": self.layout,
            "gains": self.as_dict(),
            "units": {g.name: g.unit for g in gl.specs},
        }, indent=2)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json() + "\n")

    @classmethod
    def load(cls, path: str | Path) -> GainSet:
        """Read a gains file written by :meth:`save` (``best_gains.json`` of a tuning run).

        Parameters
        ----------
        path : str or pathlib.Path
            JSON object with ``controller`` (``pid`` | ``cooperative``), ``layout``
            (``shared`` | ``per-loop``) and ``gains``, an object of the layout's gain names
            to numbers (physical units; ``units`` is optional and not read).

        Returns
        -------
        GainSet

        Raises
        ------
        ParameterError
            A missing, unreadable or non-JSON file, a missing key, an unknown controller,
            layout or gain name, a gain that is missing or not a finite number >= 0; the
            message names the file and the key.
        """
        where = f"gains file {str(path)!r}"
        text = read_text(path, "gains file", ParameterError, max_bytes=1 << 20)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"{where} is not valid JSON: {exc}") from None
        except RecursionError:
            raise ParameterError(f"{where} is nested too deeply") from None
        if not isinstance(data, dict) or not {"controller", "layout", "gains"} <= set(data):
            raise ParameterError(f"{where} needs keys 'controller', 'layout' and 'gains' "
                                 "(one JSON object)")
        for key, choices in (("controller", CONTROLLERS), ("layout", LAYOUTS)):
            if not isinstance(data[key], str) or data[key] not in choices:
                raise ParameterError(f"{where}: " + unknown_choice(key, data[key], choices))
        gains = data["gains"]
        if not isinstance(gains, dict):
            raise ParameterError(f"{where}: 'gains' must be an object of gain names to "
                                 f"numbers, got {type(gains).__name__}")
        for name, value in gains.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{where}: gain {name!r} must be a number, got "
                                     f"{json.dumps(value)[:40]}")
            if isinstance(value, int) and abs(value) > 1e300:
                raise ParameterError(f"{where}: gain {name!r} = {str(value)[:20]}... is "
                                     "beyond the floating-point range")
        try:
            return cls.from_dict(data["controller"], data["layout"], gains)
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None

    def with_layout(self, layout: str) -> GainSet:
        """Convert shared -> per-loop (repeat); per-loop -> shared needs equal loops."""
        if layout not in LAYOUTS:
            raise ParameterError(unknown_choice("gain layout", layout, LAYOUTS))
        if layout == self.layout:
            return self
        n = 3 if self.controller == "pid" else 4
        v = np.array(self.values)
        if layout == "per-loop":
            vals = np.repeat(v, 3) if self.controller == "pid" else np.tile(v, 3)
        else:
            grid = v.reshape(n, 3) if self.controller == "pid" else v.reshape(3, n).T
            if not np.allclose(grid, grid[:, :1]):
                raise ParameterError("per-loop gains differ between loops; cannot share them")
            vals = grid[:, 0]
        return GainSet(self.controller, layout, tuple(vals))

