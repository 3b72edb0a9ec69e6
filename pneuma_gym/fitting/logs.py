"""Measured runs of the platform (rig logs), the input of parameter identification.

A log holds time, the three piston positions and, optionally, the valve commands, the
chamber pressures and the leg demands. :func:`read_log` reads one from a CSV file,
:func:`log_from_arrays` from arrays, :func:`write_log` writes the file format that
:func:`read_log` reads; each gives a checked :class:`RigLog`. The format is documented for
users in ``docs/fit-logs.md``. The CSV that :meth:`pneuma_gym.rollout.Rollout.save_csv`
writes is a log as it stands (with ``measured=True`` its positions are the position-sensor
readings, as a rig logs them).

Columns are found by name, in any order; other columns are ignored:

========================================  ==========  ====================================
columns                                   unit        needed
========================================  ==========  ====================================
``t_s``                                   s           always
``x1_m, x2_m, x3_m``                      m           always (positions from mid-stroke)
``u1, u2, u3``                            1           all three or none (valve commands)
``p_cap1_pa, p_cap2_pa, p_cap3_pa``       Pa abs      all three or none
``p_rod1_pa, p_rod2_pa, p_rod3_pa``       Pa abs      all three or none
``demand1_m, demand2_m, demand3_m``       m           all three or none (leg demands)
========================================  ==========  ====================================

Every value is checked when a log is made (:meth:`RigLog.__post_init__`, so also for a
:class:`RigLog` built directly): finite, time strictly increasing, at least 2 rows, and
unit slips caught by range -- positions and demands within +-:data:`MAX_HALF_STROKE`
(2.5 m: millimetres?), commands within +-:data:`MAX_COMMAND` (volts 0..10?), pressures in
(0, :data:`MAX_PRESSURE_PA`] Pa and not all of a column below :data:`MIN_PEAK_PRESSURE_PA`
(bar, kPa or gauge?), time spanning at most :data:`MAX_SPAN_S` (24 h: milliseconds?). A
failed check raises :class:`~pneuma_gym.errors.LogError` naming the file, line, column and
value (for arrays: the row) and the valid range; a check over a whole column names its
first offending row.

A file is read streamed (the numbers of the used columns go into an ``array('d')`` as the
rows are parsed): reading peaks at about 1.5 times the file's size in memory (measured
on a 4 MB log of 16 columns), not at copies of its text. A file may hold at most
:data:`~pneuma_gym.toml_files.MAX_TEXT_BYTES` (64 MiB).

>>> import numpy as np
>>> t = np.arange(5) * 1e-3
>>> log = log_from_arrays(t, np.zeros((5, 3)), u=np.full((5, 3), 0.2), name="steps")
>>> log.n, log.dt, log.uniform, log.channels
(5, 0.001, True, ('u',))
>>> log_from_arrays(t, np.full((5, 3), 12.0))  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
pneuma_gym.errors.LogError: arrays, row 0, x[:, 0] (x1_m): 12 m is outside [-2.5, 2.5] m...
"""

from __future__ import annotations

import csv
from array import array
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import ArrayLike

from pneuma_gym.errors import LogError, did_you_mean
from pneuma_gym.kinematics import MAX_HALF_STROKE
from pneuma_gym.toml_files import decode_error, open_text

__all__ = [
    "COLUMNS",
    "MAX_COMMAND",
    "MAX_PRESSURE_PA",
    "MAX_SPAN_S",
    "MIN_PEAK_PRESSURE_PA",
    "OPTIONAL_CHANNELS",
    "TIME_COLUMN",
    "RigLog",
    "log_from_arrays",
    "read_log",
    "write_log",
]

TIME_COLUMN = "t_s"
"""The time column, s."""

#: channel (a :class:`RigLog` field) -> its three CSV columns, cylinder 1, 2, 3
COLUMNS: dict[str, tuple[str, str, str]] = {
    "x": ("x1_m", "x2_m", "x3_m"),
    "u": ("u1", "u2", "u3"),
    "p_cap": ("p_cap1_pa", "p_cap2_pa", "p_cap3_pa"),
    "p_rod": ("p_rod1_pa", "p_rod2_pa", "p_rod3_pa"),
    "demand": ("demand1_m", "demand2_m", "demand3_m"),
}

OPTIONAL_CHANNELS: tuple[str, ...] = ("u", "p_cap", "p_rod", "demand")
"""The optional channels, in the order of :attr:`RigLog.channels` and of the columns
:func:`write_log` writes."""

MAX_SPAN_S = 24 * 3600.0
"""The longest time a log may span, s (24 h; a longer one is a time in milliseconds)."""

MAX_COMMAND = 1.5
"""The largest valve command magnitude accepted; commands are in [-1, 1] and values up to
1.5 saturate (as in :func:`~pneuma_gym.plant.openloop.simulate_open_loop`); beyond it the
column is taken for volts 0..10 (u = (V - 5) / 5)."""

MAX_PRESSURE_PA = 1e8
"""The largest absolute chamber pressure accepted, Pa (1000 bar)."""

MIN_PEAK_PRESSURE_PA = 2e4
"""A pressure column whose values are all below this (Pa) is not in Pa absolute."""

_ARRAYS = "arrays"  # the source of a log made from arrays

_MILLIMETRES = "millimetres in a metres column?"
_VOLTS = "volts 0..10? u = (V - 5)/5"
_PRESSURE = "bar or kPa, or gauge rather than absolute?"


@dataclass(frozen=True, eq=False)
class RigLog:
    """One measured (or simulated) run of the platform.

    Arrays have ``N >= 2`` rows and are read-only float64 (``lines``: int64). Building a
    log checks it (see the module docstring); arrays that are not already read-only
    float64 are copied, so a log never shares memory with the caller's arrays.

    Attributes
    ----------
    name : str
        The file stem, or the name given.
    source : str
        The path as given, or ``"arrays"``.
    t : np.ndarray
        (N,) time, s, strictly increasing; ``t[0]`` may be other than 0 (kept as is).
    x : np.ndarray
        (N, 3) piston positions from mid-stroke, m, as measured.
    u : np.ndarray or None
        (N, 3) valve commands, [-1, 1] (u = (V - 5) / 5 for a 0..10 V valve; magnitudes
        up to 1.5 are accepted and saturate), or None.
    p_cap, p_rod : np.ndarray or None
        (N, 3) cap- and rod-chamber pressures, Pa absolute, or None.
    demand : np.ndarray or None
        (N, 3) leg demands from mid-stroke, m, or None.
    lines : np.ndarray
        (N,) int64: the file line of each row (1-based), for messages; for a log made from
        arrays the row index (0-based). A slice of a log that keeps its ``lines`` slice
        still names the original lines.
    """

    name: str
    source: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray | None
    p_cap: np.ndarray | None
    p_rod: np.ndarray | None
    demand: np.ndarray | None
    lines: np.ndarray

    def __post_init__(self) -> None:
        for field, value in self._arrays(self.t, self.x, self.u, self.p_cap, self.p_rod,
                                         self.demand, self.lines):
            object.__setattr__(self, field, value)
        self._check_values()

    # ------------------------------------------------------------------ derived values

    @property
    def n(self) -> int:
        """Number of rows N."""
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        """``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])

    @cached_property
    def dt(self) -> float:
        """Median time step, s."""
        return float(np.median(np.diff(self.t)))

    @cached_property
    def uniform(self) -> bool:
        """Whether every time step is within 1e-6 relative + 1e-9 s of :attr:`dt`."""
        dt = self.dt
        return bool(np.all(np.abs(np.diff(self.t) - dt) <= 1e-6 * dt + 1e-9))

    @property
    def channels(self) -> tuple[str, ...]:
        """The optional channels present, in the order of :data:`OPTIONAL_CHANNELS`,
        e.g. ``("u", "p_cap", "p_rod", "demand")``."""
        return tuple(c for c in OPTIONAL_CHANNELS if getattr(self, c) is not None)

    def where(self, i: int) -> str:
        """Where row ``i`` came from, for messages: ``"path, line L"`` for a file,
        ``"name, row i"`` for arrays."""
        if self.source == _ARRAYS:
            return f"{self.name}, row {int(self.lines[i])}"
        return f"{self.source}, line {int(self.lines[i])}"

    # ------------------------------------------------------------------ checks

    def _at(self, i: int) -> str:
        """Row ``i`` as ``"line L"`` or ``"row i"``."""
        return f"{'row' if self.source == _ARRAYS else 'line'} {int(self.lines[i])}"

    def _column(self, channel: str, c: int = 0) -> str:
        """Column ``c`` of ``channel`` for messages."""
        if channel == "t":
            return f"column {TIME_COLUMN!r}" if self.source != _ARRAYS else "t"
        name = COLUMNS[channel][c]
        return f"column {name!r}" if self.source != _ARRAYS else f"{channel}[:, {c}] ({name})"

    def _arrays(self, *values: object) -> Iterator[tuple[str, np.ndarray | None]]:
        """The fields' arrays, checked for shape and made read-only float64 (int64)."""
        names = ("t", "x", *OPTIONAL_CHANNELS, "lines")
        t = _as_array("t", values[0], float)
        if t.ndim != 1:
            raise LogError(f"{self.name}: t must have shape (N,), got shape {t.shape}")
        n = t.shape[0]
        yield "t", t
        for field, value in zip(names[1:-1], values[1:-1], strict=True):
            if value is None and field != "x":
                yield field, None
                continue
            arr = _as_array(field, value, float)
            if arr.shape != (n, 3):
                raise LogError(
                    f"{self.name}: {field} must have shape (N, 3) = ({n}, 3), N the length "
                    f"of t (one column per cylinder), got shape {arr.shape}")
            yield field, arr
        lines = _as_array("lines", values[-1], np.int64)
        if lines.shape != (n,):
            raise LogError(f"{self.name}: lines must have shape (N,) = ({n},), the shape "
                           f"of t, got shape {lines.shape}")
        yield "lines", lines

    def _check_values(self) -> None:
        where = self.where
        if self.n < 2:
            what = "data rows" if self.source != _ARRAYS else "rows"
            raise LogError(f"{self.source if self.source != _ARRAYS else self.name}: a log "
                           f"needs at least 2 {what}, got {self.n}")
        used = [("t", self.t[:, None]), ("x", self.x)] + [
            (c, getattr(self, c)) for c in self.channels]
        # the first row holding a NaN or inf, over all used columns
        first: tuple[int, str, int] | None = None
        for channel, arr in used:
            bad = ~np.isfinite(arr)
            if bad.any():
                k, c = np.argwhere(bad)[0]
                if first is None or k < first[0]:
                    first = (int(k), channel, int(c))
        if first is not None:
            k, channel, c = first
            value = self.t[k] if channel == "t" else getattr(self, channel)[k, c]
            raise LogError(f"{where(k)}, {self._column(channel, c)}: {value} is not finite; "
                           "every value of a used column must be a finite number")
        t = self.t
        back = np.diff(t) <= 0
        if back.any():
            k = int(np.argmax(back)) + 1
            raise LogError(
                f"{where(k)}, {self._column('t')}: time {t[k]:.9g} s does not follow "
                f"{t[k - 1]:.9g} s at {self._at(k - 1)}; time must be strictly increasing")
        over = t - t[0] > MAX_SPAN_S
        if over.any():
            k = int(np.argmax(over))
            raise LogError(
                f"{where(k)}, {self._column('t')}: {t[k]:.9g} s is {t[k] - t[0]:.9g} s "
                f"after the first time ({t[0]:.9g} s at {self._at(0)}), more than the "
                f"{MAX_SPAN_S:g} s (24 h) a log may span; milliseconds in a seconds column?")
        for channel, arr in used[1:]:
            for c in range(3):
                self._check_range(channel, c, arr[:, c])

    def _check_range(self, channel: str, c: int, col: np.ndarray) -> None:
        """Unit slips by range in column ``c`` of ``channel``."""
        if channel in ("x", "demand"):
            bad = np.abs(col) > MAX_HALF_STROKE
            valid, unit, slip = (f"[{-MAX_HALF_STROKE:g}, {MAX_HALF_STROKE:g}] m, the range "
                                 "of every valid plant"), " m", _MILLIMETRES
        elif channel == "u":
            bad = np.abs(col) > MAX_COMMAND
            valid, unit, slip = (f"[{-MAX_COMMAND:g}, {MAX_COMMAND:g}] (commands are in "
                                 "[-1, 1]; up to 1.5 in magnitude they saturate)"), "", _VOLTS
        else:
            bad = (col <= 0.0) | (col > MAX_PRESSURE_PA)
            valid, unit, slip = (f"(0, {MAX_PRESSURE_PA:g}] Pa, absolute pressure"), " Pa", \
                _PRESSURE
        if bad.any():
            k = int(np.argmax(bad))
            raise LogError(
                f"{self.where(k)}, {self._column(channel, c)}: {col[k]:g}{unit} is outside "
                f"{valid}: {slip} ({int(bad.sum())} of the column's {col.shape[0]} values "
                "are outside it)")
        if channel in ("p_cap", "p_rod") and col.max() < MIN_PEAK_PRESSURE_PA:
            top = int(np.argmax(col))
            raise LogError(
                f"{self.where(0)}, {self._column(channel, c)}: {col[0]:g} Pa, and every "
                f"value of the column is below {MIN_PEAK_PRESSURE_PA:g} Pa (the largest, "
                f"{col[top]:g} Pa, at {self._at(top)}), while an absolute chamber pressure "
                f"is near atmospheric (101325 Pa) or above; {_PRESSURE}")


def _frozen(value: object) -> bool:
    """Whether ``value`` is an array that nobody can write: read-only, and so is every
    array whose memory it views (a read-only view of a writable array is not)."""
    arr = value
    while isinstance(arr, np.ndarray):
        if arr.flags.writeable:
            return False
        if arr.base is None:
            return True
        arr = arr.base
    return False


def _as_array(field: str, value: object, dtype: type) -> np.ndarray:
    """``value`` as a read-only C-contiguous array of ``dtype``, copied unless it already is
    one that nobody can write (:func:`_frozen`)."""
    if (isinstance(value, np.ndarray) and value.dtype == dtype and value.flags.c_contiguous
            and _frozen(value)):
        return value
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:
        raise LogError(f"{field} must be an array of numbers: {exc}") from None
    kinds = "iuf" if dtype is float else "iu"
    if arr.dtype.kind not in kinds:
        raise LogError(f"{field} must be an array of numbers, got dtype {arr.dtype}")
    arr = np.array(arr, dtype=dtype, order="C")  # a copy: the caller keeps theirs
    arr.setflags(write=False)
    return arr


def log_from_arrays(
    t: ArrayLike,
    x: ArrayLike,
    *,
    u: ArrayLike | None = None,
    p_cap: ArrayLike | None = None,
    p_rod: ArrayLike | None = None,
    demand: ArrayLike | None = None,
    name: str = _ARRAYS,
) -> RigLog:
    """A checked log from arrays (copied), e.g. from a data-acquisition library.

    Parameters
    ----------
    t : ArrayLike
        (N,) time, s, strictly increasing, ``N >= 2``.
    x : ArrayLike
        (N, 3) piston positions from mid-stroke, m.
    u : ArrayLike or None
        (N, 3) valve commands, [-1, 1] (magnitudes up to 1.5 saturate).
    p_cap, p_rod : ArrayLike or None
        (N, 3) cap- and rod-chamber pressures, Pa absolute.
    demand : ArrayLike or None
        (N, 3) leg demands from mid-stroke, m.
    name : str
        The log's name (in messages: ``"name, row i"``, i the 0-based row).

    Returns
    -------
    RigLog
        ``source == "arrays"``, ``lines`` the row indices ``0 .. N-1``.

    Raises
    ------
    LogError
        A wrong shape (naming the argument and its shape), a non-numeric array, or any
        failed check of :func:`read_log` (naming the row, the array and column, and the
        value).
    """
    t_arr = _as_array("t", t, float)
    n = t_arr.shape[0] if t_arr.ndim == 1 else 0
    return RigLog(name=name, source=_ARRAYS, t=t_arr, x=x, u=u, p_cap=p_cap, p_rod=p_rod,
                  demand=demand, lines=np.arange(n, dtype=np.int64))


# ---------------------------------------------------------------------- files


class _NoComments:
    """The lines of a text file without its ``#`` comment lines; ``n`` is the number of
    the last line read (1-based), the line of the row the CSV reader just returned, and
    ``first`` the first line of that row (a quoted cell may span lines), counted from
    the last :meth:`mark`."""

    def __init__(self, f: TextIO) -> None:
        self.f = f
        self.n = 0
        self.first = 1
        self._pending = True

    def mark(self) -> None:
        """A row ends here: the next line yielded is the first of the next row."""
        self._pending = True

    def lines(self) -> str:
        """``"line n"``, or ``"lines first-n"`` for a row over several lines."""
        return f"line {self.n}" if self.first >= self.n else f"lines {self.first}-{self.n}"

    def __iter__(self) -> Iterator[str]:
        for line in self.f:
            self.n += 1
            if not line.lstrip().startswith("#"):
                if self._pending:
                    self.first, self._pending = self.n, False
                yield line


def read_log(path: str | Path, *, name: str | None = None) -> RigLog:
    """Read a log from a CSV file (format: ``docs/fit-logs.md``; the module docstring).

    A header line names the columns (any order; unknown columns are ignored and not
    parsed); blank lines and lines starting with ``#`` are skipped anywhere. A file that
    :meth:`~pneuma_gym.rollout.Rollout.save_csv` wrote is a log.

    Parameters
    ----------
    path : str or Path
        The CSV file (UTF-8, at most 64 MiB).
    name : str or None
        The log's name; default the file stem.

    Returns
    -------
    RigLog
        ``source`` the path as given, ``lines`` the file line of each row.

    Raises
    ------
    LogError
        A missing file, a folder, not UTF-8, more than 64 MiB, invalid CSV, an empty file,
        a duplicate column name, a missing required column (with a suggestion) or a
        partial column group, a row with another number of cells than the header, a cell
        that is not a number, fewer than 2 rows, NaN or inf, time not strictly
        increasing, a value out of range (a unit slip) -- naming the file, the line, the
        column and the value, and the valid range.
    """
    path_text = str(path)
    source = path_text if path_text != _ARRAYS else f"./{path_text}"
    path = Path(path)
    cells = array("d")  # the used columns' numbers, row after row
    rows = array("q")   # the line of each row
    with open_text(path, "log file", LogError) as f:
        text = _NoComments(f)
        try:
            reader = csv.reader(text, strict=True)
            used = _read_rows(source, reader, text, cells, rows)
        except UnicodeDecodeError as exc:
            raise decode_error(path, "log file", LogError, exc) from None
        except csv.Error as exc:
            raise LogError(f"{source}, {text.lines()}: not valid CSV: {exc}") from None
    data = np.frombuffer(cells, dtype=float).reshape(-1, 1 + 3 * (len(used) - 1))
    at = {channel: 1 + 3 * k for k, channel in enumerate(used[1:])}

    def block(channel: str) -> np.ndarray | None:
        if channel not in at:
            return None
        arr = np.ascontiguousarray(data[:, at[channel]:at[channel] + 3])
        arr.setflags(write=False)
        return arr

    t = np.ascontiguousarray(data[:, 0])
    t.setflags(write=False)
    lines = np.frombuffer(rows, dtype=np.int64).copy()
    lines.setflags(write=False)
    return RigLog(name=path.stem if name is None else name, source=source, t=t,
                  x=block("x"), u=block("u"), p_cap=block("p_cap"), p_rod=block("p_rod"),
                  demand=block("demand"), lines=lines)


def _read_rows(source: str, reader: Iterator[list[str]], text: _NoComments, cells: array,
               rows: array) -> tuple[str, ...]:
    """Read the header and the data rows; append each row's numbers of the used columns to
    ``cells`` and its line to ``rows``. Returns the used channels, ``("t", "x", ...)``."""
    header: list[str] | None = None
    header_line = 0
    index: list[int] = []
    for row in reader:
        text.mark()
        if not any(cell.strip() for cell in row):
            continue  # a blank line
        n = text.n
        if header is None:
            header, header_line = [cell.strip() for cell in row], n
            used, index = _columns(source, header, n)
            continue
        if len(row) != len(header):
            raise LogError(
                f"{source}, line {n}: {len(row)} cells, but the header (line "
                f"{header_line}) names {len(header)} columns")
        try:
            cells.extend([float(row[i]) for i in index])
        except ValueError:
            for i in index:
                try:
                    float(row[i])
                except ValueError:
                    raise LogError(
                        f"{source}, line {n}, column {header[i]!r}: {_cut(row[i].strip())!r} "
                        "is not a number") from None
        rows.append(n)
    if header is None:
        raise LogError(
            f"{source}: empty file (no line but blanks and # comments); a log needs a "
            f"header naming at least the columns {', '.join(_REQUIRED)}")
    return used


_REQUIRED = (TIME_COLUMN, *COLUMNS["x"])
_KNOWN = {TIME_COLUMN, *(c for cols in COLUMNS.values() for c in cols)}


def _columns(source: str, header: list[str], line: int) -> tuple[tuple[str, ...], list[int]]:
    """The used channels ``("t", "x", *optional present)`` and the header index of each of
    their columns, in that order."""
    at = f"{source}, line {line}"
    seen: dict[str, int] = {}
    for i, col in enumerate(header):
        if col in seen:
            raise LogError(f"{at}: the header names the column {col!r} twice (columns "
                           f"{seen[col] + 1} and {i + 1})")
        seen[col] = i
    unknown = [c for c in header if c not in _KNOWN]
    found = f"the columns found are {', '.join(repr(c) for c in header)}"

    def hints(missing: Iterable[str]) -> str:
        out = ""
        for col in unknown:
            hint = did_you_mean(col, missing)
            if hint:
                out += f"; column {col!r} is not a log column{hint}"
        return out

    missing = [c for c in _REQUIRED if c not in seen]
    if missing:
        raise LogError(
            f"{at}: the required column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(repr(c) for c in missing)} {'are' if len(missing) > 1 else 'is'} "
            f"missing (required: {', '.join(_REQUIRED)}); {found}{hints(missing)}")
    used = ["t", "x"]
    for channel in OPTIONAL_CHANNELS:
        have = [c for c in COLUMNS[channel] if c in seen]
        if have and len(have) < 3:
            lack = [c for c in COLUMNS[channel] if c not in seen]
            raise LogError(
                f"{at}: column {lack[0]!r} is missing: the header has "
                f"{', '.join(repr(c) for c in have)}, and a group "
                f"({', '.join(COLUMNS[channel])}) is given whole or not at all; "
                f"{found}{hints(lack)}")
        if have:
            used.append(channel)
    index = [seen[TIME_COLUMN]] + [seen[c] for ch in used[1:] for c in COLUMNS[ch]]
    return tuple(used), index


def _cut(text: str, limit: int = 40) -> str:
    """``text``, cut to ``limit`` characters for a message."""
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


def write_log(log: RigLog, path: str | Path) -> None:
    """Write ``log`` as the CSV file :func:`read_log` reads.

    The header is ``t_s, x1_m, x2_m, x3_m`` and the columns of the channels present (in
    the order of :data:`OPTIONAL_CHANNELS`); time is written exactly (the shortest text
    that reads back as the same float, so a large ``t[0]`` keeps its resolution), the
    other values as ``%.9g``. The name is not stored (a log read back is named after the
    file). An existing file is replaced.

    Parameters
    ----------
    log : RigLog
        The log.
    path : str or Path
        The file to write.
    """
    channels = ("x", *log.channels)
    header = [TIME_COLUMN, *(c for ch in channels for c in COLUMNS[ch])]
    data = np.concatenate([getattr(log, ch) for ch in channels], axis=1)
    fmt = ",".join(["%.9g"] * data.shape[1])
    block = 8192  # rows formatted at once: lists of Python floats for a block only
    with Path(path).open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(header) + "\n")
        for start in range(0, log.n, block):
            stop = start + block
            f.writelines(f"{t!r},{fmt % tuple(row)}\n" for t, row in
                         zip(log.t[start:stop].tolist(), data[start:stop].tolist(),
                             strict=True))
