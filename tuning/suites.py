"""``pneuma-tune suite new``: write a suite file of the user's own trajectories and plant.

The suite file (``docs/benchmark-protocol.md``, "Your own suites") holds one case per
scenario file, its id the file's stem, with the paths written relative to the suite file
and the seeds taken from the start of the split's ranges. The text is read back as the
suite (every scenario and the plant loaded, every demand sampled for the plant) before
the file is written, so a bad input writes nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pneuma_gym import protocol
from tuning.config import ConfigError


def new_suite(scenario_files: Sequence[str], plant: str, out: str | Path, *,
              split: str = "test", randomize: bool = False, description: str = "",
              force: bool = False) -> tuple[Path, protocol.UserSuite]:
    """Write a suite file with one case per scenario file.

    Parameters
    ----------
    scenario_files : sequence of str
        CSV or TOML scenario files (``docs/trajectories.md``).
    plant : str
        A preset name or a plant TOML file (e.g. the ``fitted_plant.toml`` of
        ``pneuma-tune fit``).
    out : str or pathlib.Path
        The suite file to write (``.toml``); its folder is created if needed.
    split : str
        ``train``, ``val`` or ``test``; the seeds come from its ranges.
    randomize : bool
        Give each case a plant seed: a v0 draw around ``plant`` (default: the plant as
        it is).
    description : str
        The suite's description.
    force : bool
        Replace an existing ``out``.

    Returns
    -------
    (pathlib.Path, UserSuite)
        The file written and the suite it holds.

    Raises
    ------
    ConfigError
        ``out`` not a ``.toml`` path, or an existing file without ``force``.
    ParameterError
        A missing or bad scenario or plant file, a repeated case id (one line naming the
        file and line or field); nothing is written.
    """
    out = Path(out)
    if out.suffix != ".toml":
        raise ConfigError(f"--out {str(out)!r}: a suite file must end in .toml")
    if out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is a folder; give the suite file's path")
    if out.exists() and not force:
        raise ConfigError(f"--out {str(out)!r} exists; choose another path or add --force "
                          "to replace it")
    text = protocol.suite_text(scenario_files, plant, out, split=split,
                               randomize=randomize, description=description)
    suite = protocol.load_suite(out, text=text)  # every file read and checked first
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out, suite
