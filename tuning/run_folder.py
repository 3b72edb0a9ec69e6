"""What an ``--out`` folder holds, whether a run may use it, and the run's status file.

A run folder is *one* study's: ``config.toml`` records the settings that made it. A run
started on a folder whose ``config.toml`` holds the same *settings* resumes it; one of
other settings is refused (:class:`~tuning.config.ConfigError` naming every differing key,
old -> new) unless ``force``, which moves the old run's files into
``<out>/previous-<n>/`` (nothing is deleted) and starts a new study. The keys of
:data:`tuning.config.RUN_KEYS` (budget, worker, workers, Dask scheduler and timeout,
out, progress) say how long and where a run goes, not what it tunes: they may differ.

A folder is also one *command's*: one that holds another ``pneuma-tune`` command's
outputs (a plant fit, a benchmark, a comparison: :data:`COMMAND_FILES`), or only files
no command writes, is refused by :func:`check_folder_owner`, ``force`` or not: ``force``
moves aside only a run's own files, so a run never writes into a fit's study journal.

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
import re
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuning.config import RUN_KEYS, ConfigError, TuneConfig, load_toml

#: what ``pneuma-tune run`` writes into its folder (moved aside together by ``--force``)
RUN_FILES: tuple[str, ...] = (
    "config.toml", "run_status.json", "suite.json", "best_gains.json", "history.csv",
    "study.journal",
    "study.journal.lock", "convergence.png", "best_rollout", "pareto.csv", "pareto.png",
    "tuned_vs_hand_tuned.png")
#: files whose presence without a ``config.toml`` means the folder holds a run's outputs
#: that no config describes (a study journal alone may be a study made elsewhere)
_OUTPUTS = ("best_gains.json", "history.csv")
STATUS_FILE = "run_status.json"
#: what each ``pneuma-tune`` command writes at the top of its ``--out`` folder (files and
#: folders), to tell whose a folder is. ``study.journal`` is run's and fit's: its study
#: names tell them apart (a fit's start with ``fit-``). ``previous-<n>/`` (``--force``)
#: and hidden names (``.``...) are nobody's and never count.
COMMAND_FILES: dict[str, tuple[str, ...]] = {
    "run": RUN_FILES,
    "fit": ("fit_config.toml", "fitted_plant.toml", "fit_report.md", "fit_summary.json",
            "figures", "study.journal", "study.journal.lock"),
    "bench": ("benchmark.md", "benchmark.csv", "benchmark", "runs", "sweep"),
    "compare": ("compare.md", "compare.csv", "pid", "cooperative"),
}
#: what a folder of each command's outputs is called in messages
COMMAND_KINDS = {"run": "a tuning run", "fit": "a plant fit", "bench": "a benchmark",
                 "compare": "a controller comparison"}
_JOURNAL = ("study.journal", "study.journal.lock")
_NOBODYS = re.compile(r"previous-\d+|\..*")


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


def journal_study_names(path: Path) -> list[str]:
    """The names of the studies an optuna journal file creates, read without opening it
    as a storage (nothing is written; unreadable lines are skipped).

    Parameters
    ----------
    path : pathlib.Path
        A ``study.journal``.

    Returns
    -------
    list of str
        The study names in the order they were created (empty for a missing, empty or
        unreadable file).
    """
    names: list[str] = []
    try:
        with path.open("rb") as f:
            for line in f:
                if b'"study_name"' not in line:
                    continue
                try:
                    op = json.loads(line)
                except ValueError:
                    continue
                if isinstance(op, dict) and op.get("op_code") == 0 and isinstance(
                        op.get("study_name"), str):
                    names.append(op["study_name"])
    except OSError:
        return []
    return names


def folder_owners(folder: Path) -> tuple[dict[str, list[str]], list[str]]:
    """Whose outputs a folder holds: command -> its names present, and the names no
    ``pneuma-tune`` command writes.

    Parameters
    ----------
    folder : pathlib.Path
        An existing folder.

    Returns
    -------
    (dict of str to list of str, list of str)
        :data:`COMMAND_FILES` commands with the names of theirs that are present (a
        name two commands write is listed under both, a study journal under the
        commands its study names belong to), and the other names, sorted. Hidden names
        and ``previous-<n>`` are in neither.

    Raises
    ------
    ConfigError
        The folder cannot be listed.
    """
    try:
        entries = sorted(os.listdir(folder))
    except OSError as exc:
        raise ConfigError(f"{str(folder)!r} cannot be listed: {exc.strerror or exc}") from None
    journal_owners = ("run", "fit")
    if "study.journal" in entries and (folder / "study.journal").is_file():
        names = journal_study_names(folder / "study.journal")
        fits = [n.startswith("fit-") for n in names]
        if names and all(fits):
            journal_owners = ("fit",)
        elif names and not any(fits):
            journal_owners = ("run",)
    owners: dict[str, list[str]] = {}
    unknown: list[str] = []
    for entry in entries:
        if _NOBODYS.fullmatch(entry):
            continue
        commands = [c for c, names in COMMAND_FILES.items() if entry in names
                    and (entry not in _JOURNAL or c in journal_owners)]
        if not commands:
            unknown.append(entry)
        for c in commands:
            owners.setdefault(c, []).append(entry)
    return owners, unknown


def check_folder_owner(folder: str | Path, command: str, flag: str = "--out") -> None:
    """Refuse a folder that holds another command's outputs, or only files that no
    ``pneuma-tune`` command writes, for the outputs of ``command``.

    A folder that does not exist, is empty or holds ``command``'s own outputs passes
    (the user's own files beside them stay, as ever); whether those outputs may be
    resumed or replaced is the command's own check. ``--force`` never applies here: it
    moves aside only the command's own outputs, never another command's or a user's.

    Parameters
    ----------
    folder : str or pathlib.Path
        The output folder.
    command : str
        ``"run"``, ``"fit"``, ``"bench"`` or ``"compare"`` (:data:`COMMAND_FILES`).
    flag : str
        The flag that named the folder, for the message.

    Raises
    ------
    ConfigError
        Naming the folder, what it holds (the other command and its files, or the
        unknown files) and what to do.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return
    owners, unknown = folder_owners(folder)
    own = set(owners.pop(command, []))
    for other, names in owners.items():
        if set(names) - own:  # not only names both commands write
            raise ConfigError(
                f"{flag} {str(folder)!r} holds {COMMAND_KINDS[other]} (pneuma-tune {other}: "
                f"{', '.join(names)}); pick another {flag} for pneuma-tune {command} "
                f"(--force moves aside only pneuma-tune {command}'s own outputs, never "
                "another command's)")
    if unknown and not own:
        shown = ", ".join(unknown[:6]) + (f", ... ({len(unknown)} in all)"
                                          if len(unknown) > 6 else "")
        raise ConfigError(
            f"{flag} {str(folder)!r} holds files that pneuma-tune does not write ({shown}); "
            f"pick a new or empty {flag} for pneuma-tune {command} (--force does not "
            "move files it did not write)")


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
        A folder of another command's outputs or of files pneuma-tune does not write
        (:func:`check_folder_owner`, ``force`` or not); without ``force``: a
        ``config.toml`` of other settings (naming each key, old -> new), one that is not
        a pneuma-tune config, or run outputs without one.
    """
    run_dir = Path(cfg.out)
    config = run_dir / "config.toml"
    if not run_dir.is_dir():
        return FolderCheck(run_dir, "new")
    check_folder_owner(run_dir, "run")
    differences: list[tuple[str, Any, Any]] = []
    if config.is_file():
        try:
            values = load_toml(config)
            if not values:  # not a run's: a run writes every setting
                raise ConfigError(f"{config} is empty")
            differences = settings_diff(values, cfg)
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
