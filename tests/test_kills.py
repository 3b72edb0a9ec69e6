"""A killed command never blocks the next: the journal's flock, a stale lock file of an
earlier version, SIGTERM handled as Ctrl-C, each command's interrupt message, and a
reduced ``reliability/kills.py`` (SIGKILL and SIGTERM of run, bench and fit)."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import optuna
import pytest
from script_modules import load_script

import tuning.objective
from tuning.cli import main
from tuning.config import TuneConfig
from tuning.journal import SYNC_INTERVAL_S, JournalFile, JournalFlock, clear_stale_lock
from tuning.run_folder import process_started, read_status, write_status
from tuning.search import open_study

ROOT = Path(__file__).resolve().parents[1]
kills = load_script("reliability/kills.py", "reliability_kills")
#: how long a child may take before the test calls it hung (a guard, not a measurement)
HUNG_S = 300


def _child(code: str, *args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _can_lock(path: Path) -> bool:
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    finally:
        os.close(fd)


HOLD = """
import sys, time
from tuning.journal import JournalFlock
lock = JournalFlock(sys.argv[1])
lock.acquire()
print("held", flush=True)
time.sleep(3600)
"""


def test_the_journal_lock_is_exclusive_and_dies_with_its_holder(tmp_path: Path) -> None:
    journal = tmp_path / "study.journal"
    journal.write_text("")
    holder = _child(HOLD, str(journal))
    try:
        assert holder.stdout is not None
        assert holder.stdout.readline() == "held\n"
        assert not _can_lock(journal)  # another process cannot take it
        holder.kill()  # SIGKILL: no handler runs, no file is removed
        holder.wait(timeout=HUNG_S)
    finally:
        if holder.poll() is None:
            holder.kill()
        holder.communicate()
    assert _can_lock(journal)  # the kernel released it with the process
    lock = JournalFlock(journal)
    assert lock.acquire()
    assert not _can_lock(journal)
    lock.release()
    assert _can_lock(journal)
    assert not list(tmp_path.glob("study.journal.*"))  # no lock file, ever


def test_journal_appends_are_read_at_once_and_synced_at_most_once_a_second(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every append reaches the file before append_logs returns (another backend reads it:
    a killed process loses nothing), while fsync, which only guards against a power cut,
    runs once per SYNC_INTERVAL_S instead of after every append."""
    from optuna.storages.journal import JournalFileBackend

    synced: list[int] = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    journal = tmp_path / "study.journal"
    backend = JournalFile(journal)
    logs = [{"op_code": 0, "worker_id": "w", "study_name": f"s{i}"} for i in range(50)]
    start = time.monotonic()
    for i, log in enumerate(logs):
        backend.append_logs([log])
        assert list(JournalFileBackend(str(journal)).read_logs(0)) == logs[:i + 1]
    elapsed = time.monotonic() - start
    assert 1 <= len(synced) <= 1 + elapsed / SYNC_INTERVAL_S
    assert list(backend.read_logs(48)) == logs[48:]
    eager = JournalFile(tmp_path / "eager.journal", sync_interval_s=0.0)
    synced.clear()
    eager.append_logs(logs[:2])
    eager.append_logs(logs[2:3])
    assert len(synced) == 2
    assert _can_lock(journal)  # no lock is held between appends
    assert not list(tmp_path.glob("*.lock"))


def _study_folder(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    cfg = TuneConfig(out=str(out))
    out.mkdir()
    (out / "config.toml").write_text(cfg.to_toml())
    open_study(cfg, out)
    return out


def _pneuma_tune(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "tuning.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=HUNG_S)


def test_a_stale_lock_file_of_an_earlier_version_is_removed_and_blocks_nothing(
        tmp_path: Path) -> None:
    """A ``study.journal.lock`` as optuna's default lock leaves it when killed (a symlink
    to the journal's relative path: dangling, which made optuna spin for ever)."""
    out = _study_folder(tmp_path)
    lock = out / "study.journal.lock"
    os.symlink("run/study.journal", lock)
    old = time.time() - 3600
    os.utime(lock, (old, old), follow_symlinks=False)
    shown = _pneuma_tune("show", "run", cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert "removed the stale lock file run/study.journal.lock" in shown.stderr
    assert "acquire the lock" not in shown.stderr
    assert not os.path.lexists(lock)
    # one that may belong to a live process of an earlier version is left alone, and
    # blocks nobody
    os.symlink("run/study.journal", lock)
    future = time.time() + 3600
    os.utime(lock, (future, future), follow_symlinks=False)
    shown = _pneuma_tune("show", "run", cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert "removed" not in shown.stderr and os.path.lexists(lock)
    assert not clear_stale_lock(out / "study.journal")


def test_show_writes_nothing_to_the_journal(tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    out = _study_folder(tmp_path)
    before = (out / "study.journal").read_bytes()
    assert main(["show", str(out)]) == 0
    assert (out / "study.journal").read_bytes() == before


def test_a_running_status_of_a_gone_or_reused_pid_reads_killed(tmp_path: Path) -> None:
    write_status(tmp_path, "running", budget=10)
    assert read_status(tmp_path)["state"] == "running"  # this process
    status = json.loads((tmp_path / "run_status.json").read_text())
    assert status["pid"] == os.getpid()
    assert status["pid_started"] == process_started(os.getpid())
    # the same pid, but a process that started at another time: the pid was reused
    status["pid_started"] += 1
    (tmp_path / "run_status.json").write_text(json.dumps(status))
    assert read_status(tmp_path)["state"] == "killed"
    gone = subprocess.Popen(["true"])
    gone.wait()
    status.update(pid=gone.pid, pid_started=None)
    (tmp_path / "run_status.json").write_text(json.dumps(status))
    assert read_status(tmp_path)["state"] == "killed"


class _UnhandledSigtermError(Exception):
    pass


@pytest.fixture
def sigterm_guard() -> Iterator[None]:
    """A SIGTERM the command does not handle fails the test instead of ending pytest."""
    def guard(signum: int, frame: object) -> None:
        raise _UnhandledSigtermError

    previous = signal.signal(signal.SIGTERM, guard)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text('type = "named"\nscenario = "paper-heave"\nduration_s = 0.5\n')
    return str(path)


@pytest.mark.slow  # two runs with figures
def test_sigterm_is_handled_as_ctrl_c(tmp_path: Path, scenario: str, sigterm_guard: None,
                                      monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture) -> None:
    original = tuning.objective.Objective.__call__
    calls = []

    def terminated(obj: tuning.objective.Objective, z: np.ndarray):
        calls.append(len(z))
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # handled at the next bytecode
            time.sleep(0.5)  # not reached when handled
        return original(obj, z)

    monkeypatch.setattr(tuning.objective.Objective, "__call__", terminated)
    out = tmp_path / "run"
    argv = ["run", "--optimizer", "tpe", "--scenarios", scenario, "--budget", "16",
            "--batch", "8", "--fast", "--no-progress", "--out", str(out)]
    assert main(argv) == 143
    err = capsys.readouterr().err
    assert "pneuma-tune run: terminated (SIGTERM) after 8 of 16 evaluations; wrote " \
           "best_gains.json, history.csv" in err
    assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL  # the guard is back
    status = read_status(out)
    assert status["state"] == "interrupted" and status["signal"] == "SIGTERM"
    assert (out / "best_gains.json").is_file()
    cfg = TuneConfig(scenarios=[scenario], optimizer="tpe", budget=16, batch=8, fast=True,
                     out=str(out))
    states = [t.state for t in open_study(cfg, out).trials]
    assert optuna.trial.TrialState.RUNNING not in states
    assert states.count(optuna.trial.TrialState.COMPLETE) == 8
    assert main(["show", str(out)]) == 0
    assert "state: interrupted (SIGTERM), 8 of 16 evaluations done" in capsys.readouterr().out
    monkeypatch.setattr(tuning.objective.Objective, "__call__", original)
    assert main(argv) == 0
    assert read_status(out)["state"] == "finished"


@pytest.mark.parametrize(("argv", "target", "expected"), [
    (["show", "{tmp}"], "tuning.show.load_run", "show: interrupted; nothing was changed"),
    (["export", "{tmp}"], "tuning.show.load_run", "export: interrupted; nothing was written"),
    (["list", "plants"], "tuning.show.list_text", "list: interrupted; nothing was changed"),
    (["fit", "--log", "{tmp}/rig.csv", "--out", "{tmp}/fit"], "tuning.cli.resolve_config",
     "fit: interrupted; the finished replays are kept in the study of {tmp}/fit; run the "
     "same command again to resume"),
    (["bench", "--out", "{tmp}/bench"], "tuning.bench_plan.get_plan",
     "bench: interrupted; finished studies and evaluations are kept in {tmp}/bench; run the "
     "same command again to resume"),
    (["compare", "--out", "{tmp}/cmp"], "tuning.cli.resolve_config",
     "compare: interrupted; the finished evaluations of both studies are kept in "
     "{tmp}/cmp/pid and {tmp}/cmp/cooperative"),
    (["run", "--out", "{tmp}/run"], "tuning.cli.resolve_config",
     "run: interrupted; finished evaluations are kept in the study"),
])
def test_each_command_has_its_own_interrupt_message(
        tmp_path: Path, argv: list[str], target: str, expected: str,
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(target, interrupted)
    assert main([a.format(tmp=tmp_path) for a in argv]) == 130
    err = capsys.readouterr().err.strip()
    assert err.startswith("pneuma-tune " + expected.format(tmp=tmp_path)), err
    assert len(err.splitlines()) == 1
    if argv[0] != "run":
        assert "run the same command again to resume)" not in err  # not run's message


def test_kills_script_refuses_bad_options(capsys: pytest.CaptureFixture) -> None:
    assert kills.main(["--commands", "rn"]) == 2
    assert "--commands 'rn': choose from run, bench, fit" in capsys.readouterr().err
    assert kills.main(["--n", "0"]) == 2
    assert "--n 0 must be >= 1" in capsys.readouterr().err


@pytest.fixture(scope="module")
def warm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """The script's fork server: show and export after each kill run in processes forked
    from one that imported pneuma-tune already, as in the script's own runs."""
    kills._WARM.append(kills.Warm(tmp_path_factory.mktemp("warm")))
    try:
        yield
    finally:
        kills._WARM.pop().close()


@pytest.mark.slow
@pytest.mark.parametrize(("command", "variants", "n", "budget", "max_delay"), [
    # run: 32 evaluations (about 3 s of search) and a kill within 2 s of the first write,
    # so that it lands inside an append of the search, not after the search has ended
    ("run", ["cmaes"], 2, 32, 2.0), ("bench", ["quick"], 2, 16, 6.0),
    ("fit", ["null-offsets"], 2, 16, 6.0)])
def test_killed_commands_block_nothing_and_lose_nothing(
        tmp_path: Path, command: str, variants: list[str], n: int, budget: int,
        max_delay: float, warm: None) -> None:
    """SIGKILL and SIGTERM (for run also inside a journal write), then show, export, the
    journals and the resume; the run folder resumed to its budget holds the trials of an
    undisturbed run (CMA-ES replays its generations). run and fit draw no figures here (the
    script's own runs do, and are killed while drawing too). The limit is a guard against
    a hang (the measured times, over every optimiser, are in docs/reliability.md)."""
    rig_log = kills.prepare_inputs(tmp_path)
    lines: list[str] = []
    points = ("in-write", "random") if command == "run" else ("random",)
    done, left = kills.run_command(command, variants, n, tmp_path, budget, rig_log,
                                   max_delay=max_delay, limit=HUNG_S / 4, say=lines.append,
                                   points=points, figures=False)
    assert len(done) == n
    assert {k.signal for k in done} == {"SIGKILL", "SIGTERM"}
    if command == "run":
        assert sum(k.point == "in-write" for k in done) >= 1, lines
    assert all(k.ok for k in done), "\n".join(lines)
    assert sum(k.lost for k in done) == 0
    if command == "run":
        assert kills.finish_runs(left, budget, lines.append) == [], "\n".join(lines)
