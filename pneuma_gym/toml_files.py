"""Reading TOML files (presets, scenarios, tuning configs) with errors that name the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: str | Path, what: str, error: type[Exception]) -> dict[str, Any]:
    """The top-level table of the TOML file ``path``.

    A missing file or invalid TOML raises ``error`` with a message that starts with
    ``what`` (e.g. ``"parameter file"``) and names the path; nothing else is caught.
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{what} {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not valid TOML: {exc}") from None
