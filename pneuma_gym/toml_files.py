"""Reading user files (TOML presets, scenarios and tuning configs; CSV and JSON text) and
checking output folders, with errors that name the file.

Every reader here turns what can go wrong with a file a user names -- it does not exist,
it is a folder, it cannot be read, it is not UTF-8 text, it is larger than the reader
accepts -- into the caller's own exception class with a one-line message, so that the
command-line tools can print it and exit with status 2 instead of a traceback.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any, TextIO

MAX_TEXT_BYTES = 64 * 1024 * 1024
"""The largest user file read as text, bytes (64 MiB; :func:`read_text` refuses larger)."""


def open_text(path: str | Path, what: str, error: type[Exception],
              max_bytes: int = MAX_TEXT_BYTES) -> TextIO:
    """The UTF-8 file ``path`` opened for reading as text (``newline=""``, a leading
    byte-order mark dropped), after checking that it is a file of at most ``max_bytes``.

    The file is decoded while it is read: a caller that iterates over it should turn a
    :class:`UnicodeDecodeError` into ``error`` with :func:`decode_error`.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str
        What the file is, for the messages (e.g. ``"demand file"``).
    error : type of Exception
        Raised (with a message that starts with ``what`` and names the path) for a
        missing file, a folder, a file that cannot be opened or one larger than
        ``max_bytes``.
    max_bytes : int
        Size limit, bytes.

    Returns
    -------
    typing.TextIO
        The open file (close it, e.g. with ``with``).
    """
    path = Path(path)
    name = repr(str(path))
    if "\x00" in str(path):
        raise error(f"{what} {name}: a path cannot hold a NUL character")
    try:
        if path.is_dir():
            raise error(f"{what} {name} is a folder, not a file")
        size = path.stat().st_size
        if size > max_bytes:
            raise error(f"{what} {name} has {size} bytes, more than the {max_bytes} "
                        f"({max_bytes / 2**20:.0f} MiB) accepted")
        return path.open(encoding="utf-8-sig", newline="")
    except FileNotFoundError:
        raise error(f"{what} {name} does not exist") from None
    except OSError as exc:
        raise error(f"{what} {name} cannot be read: {exc.strerror or exc}") from None


def decode_error(path: str | Path, what: str, error: type[Exception],
                 exc: UnicodeDecodeError) -> Exception:
    """The ``error`` that says the file ``path`` is not UTF-8 text (from ``exc``)."""
    bad = exc.object[exc.start:exc.start + 1]
    return error(f"{what} {str(path)!r} is not UTF-8 text (byte {bad!r} cannot be decoded)")


def read_text(path: str | Path, what: str, error: type[Exception],
              max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The text of the UTF-8 file ``path`` (a leading byte-order mark is dropped).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str
        What the file is, for the messages (e.g. ``"gains file"``).
    error : type of Exception
        Raised (with a message that starts with ``what`` and names the path) for a
        missing file, a folder, a file that cannot be read, one larger than ``max_bytes``
        or one that is not UTF-8 text.
    max_bytes : int
        Size limit, bytes.

    Returns
    -------
    str
        The file's text.
    """
    with open_text(path, what, error, max_bytes) as f:
        try:
            return f.read()
        except UnicodeDecodeError as exc:
            raise decode_error(path, what, error, exc) from None
        except OSError as exc:
            raise error(f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}") from None


def read_toml(path: str | Path, what: str, error: type[Exception]) -> dict[str, Any]:
    """The top-level table of the TOML file ``path``.

    A missing or unreadable file, a folder, a file that is not UTF-8 text or not valid
    TOML raises ``error`` with a message that starts with ``what`` (e.g. ``"parameter
    file"``) and names the path; nothing else is caught.
    """
    text = read_text(path, what, error)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{what} {str(path)!r} is nested too deeply") from None


def check_output_dir(path: str | Path, what: str, error: type[Exception]) -> Path:
    """Check that ``path`` can be an output folder, without creating anything.

    It may exist (as a folder) or not; if it does not, its nearest existing ancestor must
    be a writable folder (the missing folders are created when the outputs are written).

    Parameters
    ----------
    path : str or pathlib.Path
        The folder.
    what : str
        What it is, for the message (e.g. ``"--out"``).
    error : type of Exception
        Raised with a message naming ``what`` and the path otherwise.

    Returns
    -------
    pathlib.Path
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    if "\x00" in str(path):
        raise error(f"{what} {str(path)!r}: a path cannot hold a NUL character")
    try:
        return _check_output_dir(path, what, error)
    except OSError as exc:
        raise error(f"{what} {str(path)!r}: {exc.strerror or exc}") from None


def _check_output_dir(path: Path, what: str, error: type[Exception]) -> Path:
    if path.exists():
        if not path.is_dir():
            raise error(f"{what} {str(path)!r} is a file, not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise error(f"{what} {str(path)!r} is not writable")
        return path
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise error(f"{what} {str(path)!r}: {str(parent)!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise error(f"{what} {str(path)!r}: cannot create it in {str(parent)!r} "
                    "(not writable)")
    return path
