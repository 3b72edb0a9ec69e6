"""What an ``--out`` folder holds, whether a run may use it, and the run's status file.

A run folder is *one* study's: ``config.toml`` records the settings that made it. A run
started on a folder whose ``config.toml`` holds the same *settings* resumes it; one of
other settings is refused (:class:`~tuning.config.ConfigError` naming every differing key,
old -> new) unless ``force``, which moves the old run's files into
``<out>/previous-<n>/`` (nothing is deleted) and starts a new study. The keys of
:data:`tuning.config.RUN_KEYS` (budget, worker, workers, Dask scheduler and timeout,
out, progress) say how long and where a run goes, not what it tunes: they may differ.

``run_status.json`` says what the last process that worked on the folder did: running,
finished, interrupted (Ctrl-C or SIGTERM, named in ``signal``), or stopped by an error;
it records that process (pid, host, start time), so that a "running" whose process is
gone (SIGKILL, a crash, a power cut) reads as ``killed``. ``pneuma-tune show`` and the
resume read it.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuning.config import RUN_KEYS, ConfigError, TuneConfig, load_toml

#: what ``pneuma-tune run`` writes into its folder (moved aside together by ``--force``)
RUN_FILES: tuple[str, ...] = (
    "config.toml", "run_status.json", "best_gains.json", "history.csv", "study.journal",
    "study.journal.lock", "convergence.png", "best_rollout", "pareto.csv", "pareto.png",
    "tuned_vs_hand_tuned.png")
#: files whose presence without a ``config.toml`` means the folder holds a run's outputs
#: that no config describes (a study journal alone may be a study made elsewhere)
_OUTPUTS = ("best_gains.json", "history.csv")
STATUS_FILE = "run_status.json"


@dataclass(frozen=True)
class FolderCheck:
    """What a run will do with its ``--out`` folder.

    Attributes
    ----------
    run_dir : pathlib.Path
        The folder.
    action : str
        ``"new"`` (no run there yet), ``"resume"`` (a run of the same settings) or
        ``"replace"`` (another run, moved aside with ``force``).
    differences : tuple of (str, object, object)
        (key, old value, new value) of every differing setting (empty unless replace).
    problem : str
        Why the folder is not a run of these settings ("" for new and resume).
    """

    run_dir: Path
    action: str
    differences: tuple[tuple[str, Any, Any], ...] = ()
    problem: str = ""


def settings(values: dict[str, Any]) -> dict[str, Any]:
    """The settings among config values: every :class:`TuneConfig` field but
    :data:`~tuning.config.RUN_KEYS`, missing keys at their defaults.

    Parameters
    ----------
    values : dict
        Field -> value, e.g. a ``config.toml`` as :func:`~tuning.config.load_toml` reads it.

    Returns
    -------
    dict
        Setting -> value, in field order.
    """
    defaults = dataclasses.asdict(TuneConfig())
    return {k: values.get(k, v) for k, v in defaults.items() if k not in RUN_KEYS}


def settings_diff(old: dict[str, Any], new: TuneConfig) -> list[tuple[str, Any, Any]]:
    """The settings in which ``new`` differs from the config values ``old``.

    Parameters
    ----------
    old : dict
        Field -> value of the earlier run (missing keys: the defaults).
    new : TuneConfig
        The configuration of this run.

    Returns
    -------
    list of (str, object, object)
        (key, old value, new value), in field order.
    """
    a, b = settings(old), settings(dataclasses.asdict(new))
    return [(k, a[k], b[k]) for k in a if a[k] != b[k]]


def _flag(key: str) -> str:
    return "--" + key.replace("_", "-")


def describe_differences(differences: tuple[tuple[str, Any, Any], ...] | list) -> str:
    """``--key old -> new`` for each difference, comma-separated."""
    return ", ".join(f"{_flag(k)} {a!r} -> {b!r}" for k, a, b in differences)


def previous_folder(run_dir: Path) -> Path:
    """The first free ``<run_dir>/previous-<n>`` (n = 1, 2, ...)."""
    n = 1
    while (run_dir / f"previous-{n}").exists():
        n += 1
    return run_dir / f"previous-{n}"


def check_run_folder(cfg: TuneConfig, force: bool = False, hint: str = "") -> FolderCheck:
    """Whether the run of ``cfg`` may use its ``--out`` folder, without changing anything.

    Parameters
    ----------
    cfg : TuneConfig
        The resolved configuration (``cfg.out`` is the folder).
    force : bool
        Accept a folder of another run (it is moved aside by :func:`make_room`).
    hint : str
        How to resume the old run, for the message (default: ``pneuma-tune run --config
        <out>/config.toml``).

    Returns
    -------
    FolderCheck
        new, resume, or (with ``force``) replace.

    Raises
    ------
    ConfigError
        Without ``force``: a ``config.toml`` of other settings (naming each key, old ->
        new), one that is not a pneuma-tune config, or run outputs without one.
    """
    run_dir = Path(cfg.out)
    config = run_dir / "config.toml"
    if not run_dir.is_dir():
        return FolderCheck(run_dir, "new")
    differences: list[tuple[str, Any, Any]] = []
    if config.is_file():
        try:
            differences = settings_diff(load_toml(config), cfg)
        except ConfigError as exc:
            problem = f"its config.toml is not a pneuma-tune run config ({exc})"
        else:
            if not differences:
                return FolderCheck(run_dir, "resume")
            problem = f"it holds a run of other settings: {describe_differences(differences)}"
    elif config.exists():
        problem = f"{config} is not a file"
    else:
        outputs = [name for name in _OUTPUTS if (run_dir / name).exists()]
        if not outputs:
            return FolderCheck(run_dir, "new")
        problem = (f"it holds {' and '.join(outputs)} but no config.toml, so which settings "
                   "made them is unknown")
    if force:
        return FolderCheck(run_dir, "replace", tuple(differences), problem)
    resume = hint or f"pneuma-tune run --config {config}"
    raise ConfigError(
        f"--out {str(run_dir)!r}: {problem}. Resume that run with its own settings "
        f"({resume}), choose another --out, or add --force to move its files into "
        f"{previous_folder(run_dir)}/ and start over (nothing is deleted)")


def check_storage_free(cfg: TuneConfig) -> None:
    """With ``--force`` and ``--storage``: the storage must not hold the study already,
    since ``--force`` moves only the run folder's files.

    Raises
    ------
    ConfigError
        The storage cannot be opened, or holds a study named ``cfg.name``.
    """
    if not cfg.storage:
        return
    from tuning.search import study_names

    names = study_names(cfg.storage)
    if cfg.name in names:
        raise ConfigError(
            f"--force: --storage {cfg.storage!r} already holds a study {cfg.name!r}, which "
            "--force cannot move aside (it moves only the files of --out); choose another "
            "--study-name, or delete that study with optuna (optuna delete-study)")


def make_room(check: FolderCheck, names: tuple[str, ...] = RUN_FILES) -> Path | None:
    """Move the files of the run that ``check`` replaces into ``previous-<n>/``.

    Parameters
    ----------
    check : FolderCheck
        From :func:`check_run_folder`; nothing happens unless its action is replace.
    names : tuple of str
        The files and folders to move (those that exist).

    Returns
    -------
    pathlib.Path or None
        The folder they went to, or None if nothing was moved.
    """
    if check.action != "replace":
        return None
    present = [name for name in names if (check.run_dir / name).exists()]
    if not present:
        return None
    target = previous_folder(check.run_dir)
    target.mkdir()
    for name in present:
        os.replace(check.run_dir / name, target / name)
    return target


def _now() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def process_started(pid: int) -> int | None:
    """When process ``pid`` started, in clock ticks after boot (``/proc/<pid>/stat``), or
    None (no such process, or no ``/proc``): with the pid, it names a process even after
    the pid is reused."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat.rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def process_alive(pid: int, started: int | None = None) -> bool:
    """Whether process ``pid`` (of this host) exists, and is the one that started at
    ``started`` (:func:`process_started`) when given."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process of that pid
        pass
    if started is not None:
        now = process_started(pid)
        return now is None or now == started
    return True


def write_status(run_dir: Path, state: str, **info: Any) -> None:
    """Write ``run_status.json``: the state, this process, the time, and ``info``.

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder.
    state : str
        ``running``, ``finished``, ``interrupted`` (Ctrl-C or SIGTERM) or ``stopped`` (an
        error).
    **info
        JSON-serialisable details (evaluations, budget, the error, ...).
    """
    path = run_dir / STATUS_FILE
    data = {"state": state, "pid": os.getpid(), "host": socket.gethostname(),
            "pid_started": process_started(os.getpid()), "updated_at": _now(), **info}
    tmp = path.with_name(f".{STATUS_FILE}.{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def read_status(run_dir: Path) -> dict[str, Any] | None:
    """``run_status.json`` of a run folder, with ``state`` ``killed`` for a run that says
    it is running although its process (on this host) is gone, or its pid now belongs to
    a process started later (``pid_started``); None without the file.

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder.

    Returns
    -------
    dict or None
        The status, or None if the folder has no (readable) status file.
    """
    try:
        data = json.loads((run_dir / STATUS_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    if data.get("state") == "running" and data.get("host") == socket.gethostname():
        pid, started = data.get("pid"), data.get("pid_started")
        if isinstance(pid, int) and not process_alive(
                pid, started if isinstance(started, int) else None):
            data["state"] = "killed"
    return data
