"""Scenarios from sampled data: arrays (:func:`from_arrays`) and CSV files (:func:`from_csv`).

The samples are checked (time starts at 0 and strictly increases, values are finite) and
linearly interpolated onto the control grid; beyond the last sample the last value is held.
:meth:`~pneuma_gym.scenarios.core.Demand.to_csv` writes the CSV format read here.

Unit slips are caught by range. On loading, every value must fit *some* valid plant:
legs and ``h`` within +-:data:`~pneuma_gym.kinematics.MAX_HALF_STROKE` (2.5 m), ``alpha``
and ``beta`` within +-pi/2 rad, time within :data:`~pneuma_gym.scenarios.core.MAX_DURATION_S`
(so millimetres in a metres column, degrees in a radians one or a time in ms mostly fail
here, with the line and column). On sampling for a plant, every row must fit that plant's
stroke (:meth:`~pneuma_gym.scenarios.core.Scenario.sample`, again naming the line).
A CSV file may hold at most :data:`~pneuma_gym.toml_files.MAX_TEXT_BYTES` (64 MiB).
"""

from __future__ import annotations

import csv
import math
from array import array
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from pneuma_gym.errors import ScenarioError, unknown_choice
from pneuma_gym.kinematics import MAX_HALF_STROKE
from pneuma_gym.scenarios.core import CHANNELS, MAX_DURATION_S, SPACES, Scenario, Space
from pneuma_gym.scenarios.generators import _interp_gen
from pneuma_gym.toml_files import decode_error, open_text

#: channel -> (bound, unit, the unit slip a value beyond it suggests): |value| <= bound
_BOUNDS = {
    **{ch: (MAX_HALF_STROKE, "m", "millimetres in a metres column?")
       for ch in ("x1", "x2", "x3", "h")},
    **{ch: (math.pi / 2, "rad", "degrees in a radians column?") for ch in ("alpha", "beta")},
}


def _check_time(t: np.ndarray, where: Callable[[int], str]) -> None:
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        raise ScenarioError(f"time is not finite at {where(i)}: {t[i]}")
    if t[-1] > MAX_DURATION_S:
        i = int(np.argmax(t > MAX_DURATION_S))
        raise ScenarioError(
            f"time {t[i]:g} s at {where(i)} is beyond the {MAX_DURATION_S:g} s a scenario "
            "may last (the column t is in seconds: milliseconds?)"
        )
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
    lines: np.ndarray | None = None,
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
    for i, ch in enumerate(CHANNELS[space]):
        bound, unit, slip = _BOUNDS[ch]
        over = np.abs(values[:, i]) > bound if unit == "m" else np.abs(values[:, i]) >= bound
        if over.any():
            k = int(np.argmax(over))
            raise ScenarioError(
                f"{where(k)}, column {ch!r}: {values[k, i]:g} {unit} is outside "
                f"({-bound:g}, {bound:g}) {unit}, the range of every valid plant "
                f"({int(over.sum())} of the column's {values.shape[0]} values are); {slip}"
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
        params={"t_data": t, "values_data": values, "data_lines": lines},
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
        missing or unreadable file, a folder, not UTF-8 text, more than 64 MiB, invalid
        CSV, wrong header, wrong column count, a non-number, non-finite values, time not
        starting at 0, not strictly increasing or beyond one hour, a value outside the
        range of every valid plant (legs and h beyond +-2.5 m, angles beyond +-pi/2: a
        unit slip) -- the message gives the line number and the column.
    """
    path = Path(path)
    expected = " or ".join(f"'{','.join(h)}' ({s})" for h, s in _CSV_HEADERS.items())
    cells = array("d")  # the numbers, row after row
    lines = array("q")  # the line of each row
    # streamed: a 60 MB file needs the arrays and little else, not copies of its text
    with open_text(path, "demand file", ScenarioError) as f:
        reader = csv.reader(f)
        try:
            header, header_line = _read_rows(path, reader, expected, cells, lines)
        except UnicodeDecodeError as exc:
            raise decode_error(path, "demand file", ScenarioError, exc) from None
        except csv.Error as exc:
            raise ScenarioError(
                f"{path}, line {reader.line_num}: not valid CSV: {exc}") from None
    if header is None:
        raise ScenarioError(f"{path}: empty file; the header must be {expected}")
    file_space = _CSV_HEADERS[header]
    if space is not None and space != file_space:
        if space not in SPACES:
            raise ScenarioError(unknown_choice("scenario space", str(space), SPACES))
        raise ScenarioError(
            f"{path}: space={space!r} was requested but the header "
            f"{','.join(header)!r} (line {header_line}) is {file_space!r} space"
        )
    data = np.frombuffer(cells, dtype=float).reshape(-1, 4)
    if data.shape[0] < 2:
        raise ScenarioError(f"{path}: needs at least 2 data rows, got {data.shape[0]}")
    row_lines = np.frombuffer(lines, dtype=np.int64)
    return _from_arrays(
        data[:, 0], data[:, 1:], file_space, duration_s, name or path.stem,
        description, source or str(path), where=lambda i: f"{path}, line {row_lines[i]}",
        lines=row_lines,
    )


def _read_rows(path: Path, reader: Iterator[list[str]], expected: str, cells: array,
               lines: array) -> tuple[tuple[str, ...] | None, int]:
    """Read the header and the data rows of a demand file; append each row's 4 numbers
    to ``cells`` and its line to ``lines``. Returns the header (None: no line other than
    blanks and comments) and its line."""
    header: tuple[str, ...] | None = None
    header_line = 0
    for row in reader:
        if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        n = reader.line_num  # type: ignore[attr-defined]
        row = [cell.strip() for cell in row]
        if header is None:
            header, header_line = tuple(row), n
            if header not in _CSV_HEADERS:
                raise ScenarioError(
                    f"{path}, line {n}: header {_cut(','.join(header))!r} is not "
                    f"{expected} (the first line that is not blank or a # comment)"
                )
            continue
        if len(row) != 4:
            raise ScenarioError(f"{path}, line {n}: expected 4 values, got {len(row)}")
        for col, cell in enumerate(row):
            try:
                cells.append(float(cell))
            except ValueError:
                raise ScenarioError(
                    f"{path}, line {n}, column {header[col]!r}: {_cut(cell)!r} is not "
                    "a number"
                ) from None
        lines.append(n)
    return header, header_line


def _cut(text: str, limit: int = 40) -> str:
    """``text``, cut to ``limit`` characters for a message."""
    return text if len(text) <= limit else f"{text[:limit - 3]}..."
