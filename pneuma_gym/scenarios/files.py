"""Scenarios from sampled data: arrays (:func:`from_arrays`) and CSV files (:func:`from_csv`).

The samples are checked (time starts at 0 and strictly increases, values are finite) and
linearly interpolated onto the control grid; beyond the last sample the last value is held.
:meth:`~pneuma_gym.scenarios.core.Demand.to_csv` writes the CSV format read here.

CSV formats (:data:`CSV_HEADERS`, ``docs/trajectories.md``): a pose file ``t,alpha,beta,h``
or ``t_s,alpha_rad,beta_rad,h_m``; a legs file ``t,x1,x2,x3`` or ``t_s,x1_m,x2_m,x3_m``;
and a log (a rig log of ``docs/fit-logs.md`` or a ``Rollout.save_csv`` file): any header
holding ``t_s`` and the leg demands :data:`LOG_DEMAND_COLUMNS`, the demand being those
columns (the other columns are ignored, not parsed), its time shifted to start at 0 and
the scenario lasting one median time step beyond the last row.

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


TRAJECTORIES_DOC = "docs/trajectories.md"
"""The page that describes every format a scenario can come from (named by the errors)."""

CSV_HEADERS: dict[tuple[str, ...], str] = {
    ("t", *CHANNELS["pose"]): "pose", ("t", *CHANNELS["legs"]): "legs",
    ("t_s", "alpha_rad", "beta_rad", "h_m"): "pose", ("t_s", "x1_m", "x2_m", "x3_m"): "legs",
}
"""The headers of a demand file (exactly these four columns) -> the space of the file."""

LOG_TIME_COLUMN = "t_s"
LOG_DEMAND_COLUMNS: tuple[str, ...] = ("demand1_m", "demand2_m", "demand3_m")
"""The leg demands of a rig log or a ``Rollout.save_csv`` file (m, 0 = mid-stroke): with
``t_s`` they make any header a log whose demand they are."""

_CSV_HEADERS = CSV_HEADERS


def _log_columns(header: tuple[str, ...]) -> tuple[int, ...] | None:
    """The indices of ``t_s`` and the three leg demands in a log header (None: not a log).

    Raises
    ------
    ScenarioError
        A column named twice, or only some of the demand columns.
    """
    present = [c for c in (LOG_TIME_COLUMN, *LOG_DEMAND_COLUMNS) if c in header]
    if not any(c in header for c in LOG_DEMAND_COLUMNS):
        return None
    for c in present:
        if header.count(c) > 1:
            raise ScenarioError(f"the header names the column {c!r} twice")
    missing = [c for c in (LOG_TIME_COLUMN, *LOG_DEMAND_COLUMNS) if c not in header]
    if missing:
        raise ScenarioError(
            f"the header has {', '.join(c for c in present if c != LOG_TIME_COLUMN)} "
            f"but not {', '.join(missing)}: a log's demand is {LOG_TIME_COLUMN} with all "
            f"of {', '.join(LOG_DEMAND_COLUMNS)}")
    return tuple(header.index(c) for c in (LOG_TIME_COLUMN, *LOG_DEMAND_COLUMNS))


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

    The header is ``t,alpha,beta,h`` or ``t_s,alpha_rad,beta_rad,h_m`` (pose: s, rad,
    rad, m), ``t,x1,x2,x3`` or ``t_s,x1_m,x2_m,x3_m`` (legs: s, m), or that of a log (a
    rig log, ``docs/fit-logs.md``, or a ``Rollout.save_csv`` file): any columns among
    which ``t_s`` and ``demand1_m, demand2_m, demand3_m`` (legs, m), the other columns
    ignored. Blank lines and lines starting with ``#`` are skipped. Time strictly
    increases and starts at 0 (a log's time is shifted to start at 0); the scenario lasts
    until the last time, a log's one median time step longer (``duration_s`` overrides;
    beyond the data the last value is held). :meth:`Demand.to_csv` writes the ``t,...``
    formats; every format is described in ``docs/trajectories.md``.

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
    expected = _expected_headers()
    cells = array("d")  # the numbers, row after row
    lines = array("q")  # the line of each row
    # streamed: a 60 MB file needs the arrays and little else, not copies of its text
    with open_text(path, "demand file", ScenarioError) as f:
        reader = csv.reader(f)
        try:
            header, header_line, log = _read_rows(path, reader, expected, cells, lines)
        except UnicodeDecodeError as exc:
            raise decode_error(path, "demand file", ScenarioError, exc) from None
        except csv.Error as exc:
            raise ScenarioError(
                f"{path}, line {reader.line_num}: not valid CSV: {exc} "
                f"(formats: {TRAJECTORIES_DOC})") from None
    if header is None:
        raise ScenarioError(f"{path}: empty file; the header must be {expected} "
                            f"(see {TRAJECTORIES_DOC})")
    file_space = "legs" if log else _CSV_HEADERS[header]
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
    t = data[:, 0]
    where = lambda i: f"{path}, line {row_lines[i]}"  # noqa: E731
    if log:  # a log keeps its clock: shift it to 0, and hold the last row one step
        t = t - t[0]
        _check_time(t, where)
        if duration_s is None:
            duration_s = float(t[-1] + np.median(np.diff(t)))
    return _from_arrays(
        t, data[:, 1:], file_space, duration_s, name or path.stem,
        description, source or str(path), where=where, lines=row_lines,
    )


def _expected_headers() -> str:
    """The accepted headers, for the messages."""
    plain = " or ".join(f"'{','.join(h)}' ({s})" for h, s in _CSV_HEADERS.items())
    return (f"{plain}, or a log's: {LOG_TIME_COLUMN} and {', '.join(LOG_DEMAND_COLUMNS)} "
            "among its columns (legs)")


def _read_rows(path: Path, reader: Iterator[list[str]], expected: str, cells: array,
               lines: array) -> tuple[tuple[str, ...] | None, int, bool]:
    """Read the header and the data rows of a demand file; append each row's 4 numbers
    (time and the three demands) to ``cells`` and its line to ``lines``. Returns the
    header (None: no line other than blanks and comments), its line, and whether the
    file is a log (its demand columns found by name, the others not parsed)."""
    header: tuple[str, ...] | None = None
    header_line = 0
    used: tuple[int, ...] = (0, 1, 2, 3)
    log = False
    for row in reader:
        if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        n = reader.line_num  # type: ignore[attr-defined]
        if header is None:
            header, header_line = tuple(cell.strip() for cell in row), n
            try:
                found = _log_columns(header)
            except ScenarioError as exc:
                raise ScenarioError(f"{path}, line {n}: {exc} (see {TRAJECTORIES_DOC})"
                                    ) from None
            if found is not None:
                used, log = found, True
            elif header not in _CSV_HEADERS:
                hint = ""
                if LOG_TIME_COLUMN in header and "x1_m" in header and len(header) > 4:
                    hint = ("; a log without demand1_m..demand3_m holds no demand (its x "
                            "columns are measured positions)")
                raise ScenarioError(
                    f"{path}, line {n}: header {_cut(','.join(header))!r} is not "
                    f"{expected} (the first line that is not blank or a # comment){hint}; "
                    f"see {TRAJECTORIES_DOC}"
                )
            continue
        if len(row) != len(header):
            raise ScenarioError(
                f"{path}, line {n}: expected {len(header)} values, got {len(row)} (one "
                f"per column of the header, line {header_line})")
        for col in used:
            cell = row[col].strip()
            try:
                cells.append(float(cell))
            except ValueError:
                raise ScenarioError(
                    f"{path}, line {n}, column {header[col]!r}: {_cut(cell)!r} is not "
                    "a number"
                ) from None
        lines.append(n)
    return header, header_line, log


def _cut(text: str, limit: int = 40) -> str:
    """``text``, cut to ``limit`` characters for a message."""
    return text if len(text) <= limit else f"{text[:limit - 3]}..."
