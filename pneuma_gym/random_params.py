"""Random parameter sets spread over the *declared valid ranges*, for robustness checks.

:mod:`pneuma_gym.randomization` scatters a plant a few percent around its nominal values,
as a rig's tolerances would. This module does the opposite: it draws plants anywhere a
user may legally put them, to check that the simulator copes with every one of them
(``tests/test_plant_fuzz.py``, ``python reliability/fuzz_plants.py``).

A draw starts from a base preset (``paper-rig``) and perturbs each field independently with
probability ``fraction``: a float field is drawn log-uniformly over its declared range
where the range spans at least a decade (for a range starting at 0, over its top
``ZERO_LOW_DECADES`` decades, or exactly 0 with probability ``P_ZERO``), uniformly
otherwise; a choice field uniformly among its choices; a boolean is flipped. A draw that
fails a cross-field check (rod thicker than the bore, static below Coulomb friction, a
sensor rate that does not divide the control rate, ...) is redrawn, so every returned set
passes every check a user's set must pass.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from pneuma_gym.errors import ParameterError
from pneuma_gym.params import PlantParams, from_dict, preset, to_dict
from pneuma_gym.plant.pack import pack

#: Decades below the top of a range [0, hi] that a log-uniform draw covers.
ZERO_LOW_DECADES = 6
#: Probability that a field with range [0, hi] drawn for perturbation is exactly 0.
P_ZERO = 0.1
#: Most redraws before giving up on a draw that keeps failing the cross-field checks.
MAX_TRIES = 200


def _section_classes() -> dict[str, type]:
    params = PlantParams()
    return {f.name: type(getattr(params, f.name))
            for f in dataclasses.fields(PlantParams) if f.name != "branches"}


def draw_value(rng: np.random.Generator, lo: float, hi: float) -> float:
    """One value in [lo, hi]: log-uniform where the range spans a decade or more (for lo = 0
    over the top ZERO_LOW_DECADES decades, or 0 with probability P_ZERO), else uniform."""
    if lo == 0.0 and hi > 0.0:
        if rng.random() < P_ZERO:
            return 0.0
        lo_log = hi * 10.0 ** -ZERO_LOW_DECADES
        return float(math.exp(rng.uniform(math.log(lo_log), math.log(hi))))
    if lo > 0.0 and hi / lo >= 10.0:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def _perturb_table(rng: np.random.Generator, cls: type, table: dict[str, Any],
                   fraction: float) -> dict[str, Any]:
    out = dict(table)
    for f in dataclasses.fields(cls):
        if rng.random() >= fraction:
            continue
        meta = f.metadata
        if "range" in meta:
            out[f.name] = draw_value(rng, *meta["range"])
        elif "choices" in meta:
            out[f.name] = str(rng.choice(list(meta["choices"])))
        elif isinstance(table[f.name], bool):
            out[f.name] = not table[f.name]
    return out


def random_valid_params(rng: np.random.Generator, fraction: float = 0.3,
                        base: str | PlantParams = "paper-rig",
                        control_period: float = 1e-3) -> PlantParams:
    """A random parameter set that passes every range and cross-field check.

    Parameters
    ----------
    rng
        The generator the draw consumes (same state -> same set).
    fraction
        Probability in [0, 1] that each field (of each section and branch) is perturbed.
    base
        The preset (name or object) whose values the unperturbed fields keep.
    control_period
        Control period (s) of the runs the set is meant for: the sensor rates are
        checked against it, as a run checks them.

    Returns
    -------
    PlantParams

    Raises
    ------
    ParameterError
        For ``fraction`` outside [0, 1], or if MAX_TRIES draws in a row fail the checks.
    """
    if not 0.0 <= fraction <= 1.0:
        raise ParameterError(f"fraction = {fraction!r} must lie in [0, 1]")
    base_params = preset(base) if isinstance(base, str) else base
    tree = to_dict(base_params)
    classes = _section_classes()
    branch_cls = type(base_params.branches[0])
    last: ParameterError | None = None
    for _ in range(MAX_TRIES):
        draw = {name: _perturb_table(rng, cls, tree[name], fraction)
                for name, cls in classes.items()}
        draw["branches"] = [_perturb_table(rng, branch_cls, b, fraction)
                            for b in tree["branches"]]
        try:
            params = from_dict(draw)
            pack(params, control_period)  # the checks made when a run packs the plant
            return params
        except ParameterError as err:  # a cross-field check: draw again
            last = err
    raise ParameterError(f"no valid parameter set in {MAX_TRIES} draws; last: {last}")


def perturbed_fields(params: PlantParams, base: str | PlantParams = "paper-rig"
                     ) -> dict[str, Any]:
    """The dotted names and values (``valve.effective_area``, ``branches[1].payload``) in
    which ``params`` differs from ``base``: a compact record of a draw."""
    a = to_dict(preset(base) if isinstance(base, str) else base)
    b = to_dict(params)
    out: dict[str, Any] = {}
    for name in a:
        if name == "branches":
            for i, (ba, bb) in enumerate(zip(a[name], b[name], strict=True)):
                out.update({f"branches[{i}].{k}": v for k, v in bb.items() if ba[k] != v})
        else:
            out.update({f"{name}.{k}": v for k, v in b[name].items() if a[name][k] != v})
    return out


def from_fields(fields: dict[str, Any], base: str | PlantParams = "paper-rig") -> PlantParams:
    """The inverse of :func:`perturbed_fields`: ``base`` with the dotted fields set (to
    rebuild a case of a robustness report).

    Raises
    ------
    ParameterError
        For a name that is not ``section.field`` or ``branches[i].field``, or a value the
        checks refuse.
    """
    tree = to_dict(preset(base) if isinstance(base, str) else base)
    for name, value in fields.items():
        section, _, key = name.partition(".")
        if section.startswith("branches[") and section.endswith("]"):
            index = section[len("branches["):-1]
            if not index.isdigit() or int(index) > 2:
                raise ParameterError(f"field {name!r}: branches[i] needs i in 0..2")
            table = tree["branches"][int(index)]
        elif section in tree and section != "branches":
            table = tree[section]
        else:
            raise ParameterError(f"field {name!r} is not section.field or branches[i].field")
        table[key] = value
    return from_dict(tree)
