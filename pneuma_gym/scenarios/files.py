"""Scenarios from sampled data: arrays (:func:`from_arrays`) and CSV files (:func:`from_csv`).

The samples are checked (time starts at 0 and strictly increases, values are finite) and
linearly interpolated onto the control grid; beyond the last sample the last value is held.
:meth:`~pneuma_gym.scenarios.core.Demand.to_csv` writes the CSV format read here.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.scenarios.core import CHANNELS, SPACES, Scenario, Space
from pneuma_gym.scenarios.generators import _interp_gen


def _check_time(t: np.ndarray, where: Callable[[int], str]) -> None:
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        raise ScenarioError(f"time is not finite at {where(i)}: {t[i]}")
    if abs(t[0]) > 1e-9:
        raise ScenarioError(
            f"time must start at 0 s, got {t[0]} s at {where(0)}; shift it (t - t[0])"
        )
    step = np.diff(t)
    if (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        raise ScenarioError(
            f"time must be strictly increasing: t = {t[i]} s at {where(i)} follows "
            f"t = {t[i - 1]} s at {where(i - 1)}"
        )


def from_arrays(
    t: ArrayLike,
    values: ArrayLike,
    space: Space,
    *,
    duration_s: float | None = None,
    name: str = "arrays",
    description: str | None = None,
    source: str = "user arrays",
) -> Scenario:
    """A scenario from samples, linearly interpolated onto the control grid.

    Parameters
    ----------
    t : ArrayLike
        sample times, s, shape ``(M,)``, ``M >= 2``, starting at 0, strictly increasing.
    values : ArrayLike
        shape ``(M, 3)``: ``(alpha rad, beta rad, h m)`` for ``space="pose"``,
        ``(x1, x2, x3)`` in m for ``"legs"``.
    space : Space
        ``"pose"`` or ``"legs"``.
    duration_s : float | None
        s; default ``t[-1]``. Beyond ``t[-1]`` the last value is held.
    name, description, source
        metadata.

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.
    """
    return _from_arrays(t, values, space, duration_s, name, description, source,
                        where=lambda i: f"index {i}")


def _from_arrays(
    t: ArrayLike, values: ArrayLike, space: str, duration_s: float | None, name: str,
    description: str | None, source: str, where: Callable[[int], str],
) -> Scenario:
    if space not in SPACES:
        raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
    t = np.array(t, dtype=float)
    values = np.array(values, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ScenarioError(f"t must have shape (M,) with M >= 2, got shape {t.shape}")
    if values.shape != (t.shape[0], 3):
        raise ScenarioError(
            f"values must have shape ({t.shape[0]}, 3) ({', '.join(CHANNELS[space])}), "
            f"got {values.shape}"
        )
    _check_time(t, where)
    bad = ~np.isfinite(values)
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise ScenarioError(
            f"{CHANNELS[space][i]} is not finite at {where(int(k))}: {values[k, i]}"
        )
    t.setflags(write=False)
    values.setflags(write=False)
    return Scenario(
        name=name,
        description=description
        or f"{t.shape[0]} samples of {', '.join(CHANNELS[space])}, linear interpolation",
        source=source,
        duration_s=float(t[-1]) if duration_s is None else duration_s,
        space=space,  # type: ignore[arg-type]
        generator=_interp_gen,
        params={"t_data": t, "values_data": values},
    )


_CSV_HEADERS = {("t", *CHANNELS["pose"]): "pose", ("t", *CHANNELS["legs"]): "legs"}


def from_csv(
    path: str | Path,
    space: Space | None = None,
    *,
    duration_s: float | None = None,
    name: str | None = None,
    description: str | None = None,
    source: str | None = None,
) -> Scenario:
    """A scenario from a CSV file, linearly interpolated onto the control grid.

    The header is ``t,alpha,beta,h`` (pose: s, rad, rad, m) or ``t,x1,x2,x3`` (legs: s, m);
    blank lines and lines starting with ``#`` are skipped. Time starts at 0 and strictly
    increases; the scenario lasts until the last time (``duration_s`` overrides; beyond
    the data the last value is held). :meth:`Demand.to_csv` writes this format.

    Parameters
    ----------
    path : str | Path
        CSV file.
    space : Space | None
        ``"pose"`` or ``"legs"``; default taken from the header; if given it must
        match the header.
    duration_s : float | None
        s; default the last time in the file.
    name : str | None
        default the file stem. description, source: metadata (source defaults to
        the path).

    Returns
    -------
    Scenario
        The scenario (metadata plus generator); ``sample(dt)`` gives the demand.

    Raises
    ------
    ScenarioError
        missing file, wrong header, wrong column count, a non-number,
        non-finite values, time not starting at 0 or not strictly increasing (the
        message gives the line number).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"demand file {str(path)!r} does not exist") from None
    rows: list[tuple[int, list[str]]] = [
        (n, [cell.strip() for cell in row])
        for n, row in enumerate(csv.reader(text.splitlines()), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    expected = " or ".join(f"'{','.join(h)}' ({s})" for h, s in _CSV_HEADERS.items())
    if not rows:
        raise ScenarioError(f"{path}: empty file; the header must be {expected}")
    header_line, header = rows[0]
    file_space = _CSV_HEADERS.get(tuple(header))
    if file_space is None:
        raise ScenarioError(
            f"{path}, line {header_line}: header {','.join(header)!r} is not {expected}"
        )
    if space is not None and space != file_space:
        if space not in SPACES:
            raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
        raise ScenarioError(
            f"{path}: space={space!r} was requested but the header "
            f"{','.join(header)!r} is {file_space!r} space"
        )
    lines = []
    data = np.empty((len(rows) - 1, 4))
    for j, (n, row) in enumerate(rows[1:]):
        if len(row) != 4:
            raise ScenarioError(f"{path}, line {n}: expected 4 values, got {len(row)}")
        for col, cell in enumerate(row):
            try:
                data[j, col] = float(cell)
            except ValueError:
                raise ScenarioError(
                    f"{path}, line {n}, column {header[col]!r}: {cell!r} is not a number"
                ) from None
        lines.append(n)
    if data.shape[0] < 2:
        raise ScenarioError(f"{path}: needs at least 2 data rows, got {data.shape[0]}")
    return _from_arrays(
        data[:, 0], data[:, 1:], file_space, duration_s, name or path.stem,
        description, source or str(path), where=lambda i: f"{path}, line {lines[i]}",
    )
