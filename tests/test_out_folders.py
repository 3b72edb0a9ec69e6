"""Whose an ``--out`` folder is: ``pneuma-tune run``, ``fit``, ``bench`` and ``compare``
refuse a folder that holds another command's outputs or only files no command writes,
naming what is there, with or without ``--force``, and write nothing into it (a run never
adds its study to a fit's journal)."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import optuna
import pytest

import tuning.bench
import tuning.fit
import tuning.search
from pneuma_gym import scenarios, simulate
from tuning.config import ConfigError
from tuning.run_folder import (
    COMMAND_FILES,
    check_folder_owner,
    folder_owners,
    journal_study_names,
)

COMMANDS = ("run", "fit", "bench", "compare")


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def _journal(path: Path, name: str) -> None:
    """A real optuna journal holding one study named ``name``."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.create_study(study_name=name,
                        storage=JournalStorage(JournalFileBackend(str(path))))


def _folder(tmp_path: Path, kind: str) -> Path:
    """A folder as ``kind`` leaves it: one of COMMANDS, or ``"unrelated"`` files."""
    folder = tmp_path / kind
    folder.mkdir()
    if kind == "run":
        (folder / "config.toml").write_text('controller = "pid"\n')
        _journal(folder / "study.journal", "pid-shared-paper-heave-paper-rig-k0-cmaes-s0")
        (folder / "history.csv").write_text("trial,J\n")
    elif kind == "fit":
        (folder / "fit_config.toml").write_text('plant = "paper-rig"\n')
        _journal(folder / "study.journal", "fit-open-loop-rig-paper-rig-cmaes-s0")
    elif kind == "bench":
        (folder / "runs").mkdir()
        (folder / "benchmark.md").write_text("# benchmark\n")
    elif kind == "compare":
        (folder / "pid").mkdir()
        (folder / "compare.md").write_text("# compare\n")
    else:
        (folder / "photo.jpg").write_bytes(b"\xff\xd8")
        (folder / "data.csv").write_text("a,b\n")
    return folder


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("kind", [*COMMANDS, "unrelated"])
def test_a_folder_of_other_outputs_is_refused_naming_what_is_there(
        tmp_path: Path, command: str, kind: str) -> None:
    folder = _folder(tmp_path, kind)
    if kind == command:
        check_folder_owner(folder, command)  # its own: the command's own checks decide
        (folder / "my-notes.txt").write_text("mine\n")  # a user's file beside them stays
        check_folder_owner(folder, command)
        return
    with pytest.raises(ConfigError) as exc:
        check_folder_owner(folder, command)
    msg = str(exc.value)
    assert msg.startswith(f"--out {str(folder)!r} holds ")
    assert f"pick a{' new or empty' if kind == 'unrelated' else 'nother'} --out" in msg
    assert "\n" not in msg
    if kind == "unrelated":
        assert "files that pneuma-tune does not write (data.csv, photo.jpg)" in msg
    else:
        kinds = {"run": "a tuning run", "fit": "a plant fit", "bench": "a benchmark",
                 "compare": "a controller comparison"}
        present = sorted(p.name for p in folder.iterdir())
        assert f"holds {kinds[kind]} (pneuma-tune {kind}: {', '.join(present)})" in msg
        assert "never another command's" in msg


def test_a_lone_journal_belongs_to_the_command_of_its_studies(tmp_path: Path) -> None:
    """A study journal alone is a run's or a fit's by its study names (a fit's start with
    fit-); one with no study (empty, or made elsewhere and unreadable) is either's."""
    fit_journal = tmp_path / "fit-journal"
    fit_journal.mkdir()
    _journal(fit_journal / "study.journal", "fit-open-loop-rig-paper-rig-cmaes-s0")
    assert journal_study_names(fit_journal / "study.journal") == [
        "fit-open-loop-rig-paper-rig-cmaes-s0"]
    assert folder_owners(fit_journal)[0] == {"fit": ["study.journal"]}
    with pytest.raises(ConfigError, match=r"holds a plant fit \(pneuma-tune fit: "
                                          r"study\.journal\); pick another --out"):
        check_folder_owner(fit_journal, "run")
    check_folder_owner(fit_journal, "fit")
    run_journal = tmp_path / "run-journal"
    run_journal.mkdir()
    _journal(run_journal / "study.journal", "cooperative-shared-x")
    with pytest.raises(ConfigError, match="holds a tuning run"):
        check_folder_owner(run_journal, "fit")
    check_folder_owner(run_journal, "run")
    empty = tmp_path / "empty-journal"
    empty.mkdir()
    (empty / "study.journal").write_bytes(b"")
    (empty / ".DS_Store").write_bytes(b"\x00")  # hidden names are nobody's
    (empty / "previous-1").mkdir()  # nor what --force moved aside
    assert folder_owners(empty) == ({"run": ["study.journal"], "fit": ["study.journal"]}, [])
    for command in ("run", "fit"):
        check_folder_owner(empty, command)
    assert set(COMMAND_FILES["run"]) & set(COMMAND_FILES["fit"]) == {
        "study.journal", "study.journal.lock"}


def _call(argv: list[str]) -> tuple[int, str]:
    from tuning.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


class _HeavyError(Exception):
    pass


def _heavy(*args: object, **kwargs: object) -> None:
    raise _HeavyError


@pytest.fixture
def rig_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short measured log (1 s of paper-heave on paper-rig)."""
    path = tmp_path_factory.mktemp("log") / "rig.csv"
    ro = simulate("cooperative", scenario=scenarios.get_scenario("paper-heave",
                                                                 duration_s=1.0), seed=1)
    ro.save_csv(path, measured=True)
    return path


@pytest.mark.parametrize("force", [False, True])
def test_each_command_refuses_another_commands_folder_and_writes_nothing(
        tmp_path: Path, rig_log: Path, monkeypatch: pytest.MonkeyPatch, force: bool) -> None:
    """Through the command line: run on a fit, fit on a run, bench and compare on either
    and on unrelated files: exit 2, one line naming the folder and what it holds, the
    folder byte for byte as it was; --force changes none of it."""
    monkeypatch.setattr(tuning.search.Search, "run", _heavy)
    monkeypatch.setattr(tuning.bench, "tune_all", _heavy)
    monkeypatch.setattr(tuning.fit, "open_study", _heavy)
    folders = {kind: _folder(tmp_path, kind) for kind in ("run", "fit", "unrelated")}
    cases = [
        (["run", "--out", str(folders["fit"]), "--budget", "2", "--no-progress"],
         "holds a plant fit (pneuma-tune fit: fit_config.toml, study.journal)"),
        (["fit", "--log", str(rig_log), "--out", str(folders["run"]), "--no-progress"],
         "holds a tuning run (pneuma-tune run: config.toml, history.csv, study.journal)"),
        (["bench", "--out", str(folders["run"]), "--no-progress"], "holds a tuning run"),
        (["compare", "--out", str(folders["fit"]), "--budget", "2", "--no-progress"],
         "holds a plant fit"),
        (["run", "--out", str(folders["unrelated"]), "--budget", "2", "--no-progress"],
         "holds files that pneuma-tune does not write (data.csv, photo.jpg)"),
        (["fit", "--log", str(rig_log), "--out", str(folders["unrelated"]),
          "--no-progress"], "holds files that pneuma-tune does not write"),
        (["bench", "--out", str(folders["fit"]), "--no-progress"], "holds a plant fit"),
    ]
    before = {kind: _snapshot(f) for kind, f in folders.items()}
    for argv, says in cases:
        code, err = _call([*argv, "--force"] if force else argv)
        assert code == 2, (argv, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert says in err and argv[argv.index("--out") + 1] in err, (argv, err)
    assert {kind: _snapshot(f) for kind, f in folders.items()} == before
