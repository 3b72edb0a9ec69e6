"""Scenarios named by the user: TOML descriptions (:func:`from_toml`) and :func:`resolve`.

A TOML file selects one of the constructors of :mod:`pneuma_gym.scenarios.generators`, a
CSV file (:func:`~pneuma_gym.scenarios.files.from_csv`) or a named scenario of
:mod:`pneuma_gym.scenarios.registry`; :func:`resolve` accepts a registry name, a
``.toml``/``.csv`` path or a :class:`~pneuma_gym.scenarios.core.Scenario`. This module sits
on top of the others because a TOML file may name a registry scenario.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.scenarios.core import Scenario, _channel_list
from pneuma_gym.scenarios.files import from_csv
from pneuma_gym.scenarios.generators import multisine, random_smooth, sine, square_wave, steps
from pneuma_gym.scenarios.registry import SCENARIOS, get_scenario
from pneuma_gym.toml_files import read_toml

_ANGLES = {"alpha", "beta"}
_UNIT_ALIASED = ("amplitude", "offset", "levels")


def _apply_unit_aliases(table: dict[str, Any], where: str) -> None:
    """``amplitude_m`` / ``amplitude_rad`` / ``amplitude_deg`` (and offset, levels) -> SI."""
    space = table.get("space", "pose")
    try:
        channels = _channel_list(space, table.get("channels"))
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    angles = set(channels) <= _ANGLES
    lengths = not set(channels) & _ANGLES
    for base in _UNIT_ALIASED:
        for suffix, ok, factor in (("_m", lengths, 1.0), ("_rad", angles, 1.0),
                                   ("_deg", angles, math.pi / 180.0)):
            key = base + suffix
            if key not in table:
                continue
            if not ok:
                hint = (
                    "angle channels: use _rad or _deg" if angles
                    else "length channels: use _m" if lengths
                    else f"mixed units: use {base} in SI units"
                )
                raise ScenarioError(
                    f"{where}: {key} does not fit channels {', '.join(channels)} ({hint})"
                )
            if base in table:
                raise ScenarioError(f"{where}: give either {base} or {key}, not both")
            value = table.pop(key)
            if base == "levels" and isinstance(value, list):
                table[base] = [v * factor if isinstance(v, (int, float)) else v for v in value]
            else:
                table[base] = value * factor if isinstance(value, (int, float)) else value


_TOML_TYPES: dict[str, Callable[..., Scenario]] = {
    "square": square_wave,
    "sine": sine,
    "steps": steps,
    "multisine": multisine,
    "random-smooth": random_smooth,
    "csv": from_csv,
}


def from_toml(path: str | Path) -> Scenario:
    """A scenario described by a TOML table.

    ``type`` selects the generator; the other keys are the keyword arguments of the
    matching constructor::

        type = "square"            # square | sine | steps | multisine | random-smooth
                                   # | csv | named
        space = "pose"             # optional
        channels = ["h"]           # optional
        amplitude_m = 0.03         # or amplitude (SI), amplitude_rad, amplitude_deg
        frequency_hz = 0.1
        duration_s = 20.0

    ``amplitude``, ``offset`` and ``levels`` accept the unit suffixes ``_m`` (length
    channels), ``_rad`` and ``_deg`` (angle channels). ``type = "csv"`` takes ``path``
    (relative to the TOML file) and the keys of :func:`from_csv`; ``type = "named"`` takes
    ``scenario = "<registry name>"`` plus overrides.

    Parameters
    ----------
    path : str or pathlib.Path
        The TOML file.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.

    Raises
    ------
    ScenarioError
        missing file, invalid TOML, unknown type or key (with the valid
        choices), missing keys or invalid values.
    """
    path = Path(path)
    table = read_toml(path, "scenario file", ScenarioError)
    types = (*_TOML_TYPES, "named")
    kind = table.pop("type", None)
    if kind is None:
        raise ScenarioError(f"{path}: missing key 'type'; valid types: {', '.join(types)}")
    if kind not in types:
        raise ScenarioError(f"{path}: " + unknown_choice("scenario type", str(kind), types))
    if kind == "named":
        if not isinstance(table.get("scenario"), str):
            raise ScenarioError(f"{path}: type 'named' needs key 'scenario' (a registry name)")
        return get_scenario(table.pop("scenario"), **table)
    if kind == "csv":
        if "path" not in table:
            raise ScenarioError(f"{path}: type 'csv' needs key 'path'")
        if not isinstance(table["path"], str):
            raise ScenarioError(f"{path}: 'path' must be the path of a CSV file (a string), "
                                f"got {table['path']!r}")
        csv_path = Path(table.pop("path"))
        table["path"] = csv_path if csv_path.is_absolute() else path.parent / csv_path
    if kind in ("square", "sine", "steps"):
        _apply_unit_aliases(table, str(path))
    func = _TOML_TYPES[kind]
    sig = inspect.signature(func)
    valid = list(sig.parameters)
    for key in table:
        if key not in valid:
            raise ScenarioError(f"{path}: " + unknown_choice(f"key for type {kind!r}", key, valid))
    missing = [
        p.name for p in sig.parameters.values()
        if p.default is inspect.Parameter.empty and p.name not in table
    ]
    if missing:
        raise ScenarioError(f"{path}: type {kind!r} needs key(s) {', '.join(missing)}")
    table.setdefault("name", path.stem)
    if kind != "csv":
        table.setdefault("source", str(path))
    return func(**table)


def resolve(spec: str | Path | Scenario, /, **overrides: Any) -> Scenario:
    """Accept a :class:`Scenario`, a registry name, or a ``.toml`` / ``.csv`` path.

    Parameters
    ----------
    spec : str, pathlib.Path or Scenario
        A scenario, a name of :data:`SCENARIOS`, or a ``.toml`` / ``.csv`` file.
    **overrides
        ``duration_s`` (s) and/or generator parameters, applied to the result.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.

    Raises
    ------
    ScenarioError
        For anything else, an unknown name or an invalid override.
    """
    if isinstance(spec, Scenario):
        scenario = spec
    elif isinstance(spec, Path) or (isinstance(spec, str) and spec.endswith((".toml", ".csv"))):
        p = Path(spec)
        scenario = from_toml(p) if p.suffix == ".toml" else from_csv(p)
    elif isinstance(spec, str):
        if spec not in SCENARIOS and "\x00" not in spec and _exists(spec):
            raise ScenarioError(
                f"scenario {spec!r} is a file or folder, not a registered name; a scenario "
                "file must end in .toml or .csv"
            )
        return get_scenario(spec, **overrides)
    else:
        raise ScenarioError(
            f"scenario must be a name, a .toml/.csv path or a Scenario, got {spec!r}"
        )
    return scenario.with_overrides(**overrides) if overrides else scenario


def _exists(path: str) -> bool:
    try:
        return Path(path).exists()
    except OSError:  # e.g. a name too long for a path
        return False
