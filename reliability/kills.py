"""Kill ``pneuma-tune run``, ``bench`` and ``fit`` at random points; time what comes next.

Run with ``python reliability/kills.py [--n N]`` from the repository root. Each command
(``run`` with every optimiser in turn, ``bench --suite quick``, ``fit`` on a synthetic rig
log) is started as its own process on a folder and killed ``N`` times (default 10), with
SIGKILL and SIGTERM alternately, at one of two kinds of point, alternately:

* ``random``: a uniform delay of 1 to ``--max-delay`` s after the start (imports,
  compiling, the search, the figures: wherever the process is then);
* ``in-write``: while it holds the journal's lock, i.e. in the middle of appending to
  ``study.journal``, a uniform 0 to ``--max-delay`` s after its first append (the process
  is stopped with SIGSTOP, checked in ``/proc/locks`` for a flock of its own, or for a
  ``study.journal.lock`` file of optuna's default lock, and killed there; otherwise
  continued and stopped again a moment later).

After each kill, on the folder (for ``bench``, the study folder written last):

* ``show`` and ``export`` (not for ``fit``: its folder is not a run folder) must exit by
  themselves within ``--limit`` s (default 10) with status 0 (``export`` may say there is
  no finished evaluation yet: status 2, that message). Each runs in a process of its own,
  forked from one that imported pneuma-tune once (:class:`Warm`), so that the time is the
  command's work (the journal, its lock) and not the imports every fresh process pays
  first (2-3 s on a quiet machine, up to 12 s on a loaded one); those are measured apart
  at the end on undisturbed folders (:func:`baseline`);
* every journal must be readable, and its complete trials a superset of those before
  the kill, each unchanged (nothing finished is lost);
* the same command (the resume), a fresh process, must write to its journal (it got the
  lock: what a lock left behind used to block for ever) and store a complete trial more
  than at the kill (or end with status 0), each within 12 x ``--limit`` s; both times are
  reported (they include its imports and the warm-up). That resume is the next process
  killed on the folder; when one finishes its budget a new folder is started.
* after SIGTERM the process must exit with status 143 (130 is Ctrl-C's) and, for ``run``,
  leave ``run_status.json`` ``interrupted`` with ``best_gains.json`` once a trial has
  finished (a SIGTERM that comes before the command installed its handler, during the
  imports, ends it with -15: counted apart, not a failure).

Finally the last ``run`` folder of each optimiser is resumed to its budget; for the
optimisers that replay from the start on a resume (cmaes, de, nelder-mead) the study must
then hold exactly the trials, gains and costs, of an undisturbed run of the same command.
It prints one line per kill and a table per command and signal; exit status 0 when every
check held, 1 otherwise, 2 on bad options.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OPTIMIZERS = ("cmaes", "tpe", "random", "de", "nelder-mead", "nsga2")
COMMANDS = ("run", "bench", "fit")
#: the kinds of kill point (see the module docstring)
POINTS = ("random", "in-write")
#: ``export`` of a folder with no finished evaluation: status 2 and this
NOTHING_YET = "no finished evaluation"

Snapshot = dict[tuple[str, int], tuple[tuple[float, ...], tuple[float, ...]]]


@dataclasses.dataclass
class Kill:
    """One kill and what followed it. Times in s; None: not measured (n/a)."""

    command: str
    variant: str
    signal: str
    point: str
    trials_at_kill: int
    exit_status: int | None
    show_s: float | None
    export_s: float | None
    resume_s: float | None
    progress_s: float | None
    lost: int
    problems: list[str]

    @property
    def ok(self) -> bool:
        """Whether every check held."""
        return not self.problems


def journals(folder: Path) -> list[Path]:
    """Every ``study.journal`` under ``folder``."""
    return sorted(folder.rglob("study.journal")) if folder.exists() else []


def snapshot(folder: Path) -> Snapshot:
    """(journal, trial number) -> (params, values) of every complete trial under
    ``folder``, read as a third process would (without taking any lock).

    Raises
    ------
    RuntimeError
        A journal that optuna cannot read, naming it.
    """
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    out: Snapshot = {}
    for journal in journals(folder):
        st = journal.stat()
        if st.st_size == 0:
            continue
        key = (str(journal), st.st_size, st.st_mtime_ns)
        if key in _READ:  # unchanged since the last read
            out.update(_READ[key])
            continue
        mine: Snapshot = {}
        try:
            storage = JournalStorage(JournalFileBackend(str(journal)))
            for summary in optuna.get_all_study_summaries(storage):
                study = optuna.load_study(study_name=summary.study_name, storage=storage)
                for t in study.get_trials(deepcopy=False,
                                          states=(optuna.trial.TrialState.COMPLETE,)):
                    mine[(str(journal), t.number)] = (
                        tuple(t.params[k] for k in sorted(t.params)), tuple(t.values))
        except Exception as exc:  # what a reader would meet
            raise RuntimeError(f"{journal} is unreadable: {type(exc).__name__}: {exc}") \
                from None
        _READ[key] = mine
        out.update(mine)
    return out


#: (journal, size, mtime) -> its complete trials, so that unchanged journals are not reread
_READ: dict[tuple[str, int, int], Snapshot] = {}


def holds_journal_lock(pid: int, folder: Path) -> bool:
    """Whether process ``pid`` holds a flock (``/proc/locks``), or a ``study.journal.lock``
    file of optuna's default lock exists in ``folder`` or a folder below."""
    try:
        for line in Path("/proc/locks").read_text().splitlines():
            f = line.split()
            if len(f) > 4 and f[1] == "FLOCK" and f[4] == str(pid):
                return True
    except OSError:
        pass
    return (folder / "study.journal.lock").exists() or any(
        folder.glob("*/*/study.journal.lock"))


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "X"


def kill_in_write(p: subprocess.Popen, folder: Path, sig: int, give_up_s: float) -> bool:
    """Send ``sig`` to ``p`` while it holds the journal lock: ``/proc/locks`` is watched
    until ``p`` shows up holding it, then ``p`` is stopped (SIGSTOP), checked again and
    sent ``sig`` (and continued, so that a SIGTERM is handled); if it let go meanwhile
    it is continued and watched again. False if ``p`` ended or was never caught within
    ``give_up_s`` s (it is left running)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < give_up_s and p.poll() is None:
        if not holds_journal_lock(p.pid, folder):
            time.sleep(0.0005)
            continue
        os.kill(p.pid, signal.SIGSTOP)
        while _state(p.pid) not in ("T", "t", "X", "Z"):
            time.sleep(0.0005)
        if holds_journal_lock(p.pid, folder):
            os.kill(p.pid, sig)
            os.kill(p.pid, signal.SIGCONT)
            return True
        os.kill(p.pid, signal.SIGCONT)
    return False


#: the fork server of :class:`Warm`: imports pneuma-tune once, then forks one child per
#: command (a process of its own: own pid, own descriptors and locks), and reports
#: "<child pid>" when it starts and "<exit status>" when it ends
WARM_SERVER = """
import json, os, sys
import tuning.cli, tuning.show, tuning.run_folder, tuning.journal
print("ready", flush=True)
for line in sys.stdin:
    argv, err = json.loads(line)
    pid = os.fork()
    if pid == 0:
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 2)
        os._exit(tuning.cli.main(argv))
    print(pid, flush=True)
    print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
"""


class Warm:
    """Runs ``pneuma-tune`` commands in processes forked from one that imported it
    already: their wall time is the command's own work (reading the journal, waiting for
    its lock), not the ~2-12 s of imports that every fresh process pays first (measured
    apart by :func:`baseline`)."""

    def __init__(self, work: Path) -> None:
        self.work = work
        self.proc = subprocess.Popen([sys.executable, "-c", WARM_SERVER], text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     env=child_env())
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the fork server did not start")

    def run(self, argv: list[str], limit: float) -> tuple[float, int | None, str]:
        """(wall s, exit status or None if still running after 4 x ``limit`` s and
        killed, stderr) of ``pneuma-tune argv`` in a forked process."""
        import select

        assert self.proc.stdin is not None and self.proc.stdout is not None
        err = self.work / "warm.stderr"
        t0 = time.perf_counter()
        self.proc.stdin.write(json.dumps([argv, str(err)]) + "\n")
        self.proc.stdin.flush()
        child = int(self.proc.stdout.readline())
        ready, _, _ = select.select([self.proc.stdout], [], [], 4 * limit)
        status: int | None = None
        if not ready:
            os.kill(child, signal.SIGKILL)
        status = int(self.proc.stdout.readline())
        wall = time.perf_counter() - t0
        text = err.read_text() if err.exists() else ""
        return wall, (status if ready else None), text

    def close(self) -> None:
        """End the fork server."""
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


_WARM: list[Warm] = []


def timed(argv: list[str], limit: float, fresh: bool = False) -> tuple[float, int | None, str]:
    """Run ``pneuma-tune argv`` (in a process forked by :class:`Warm` when one is running,
    unless ``fresh``); (wall s, exit status or None if still running after 4 x ``limit`` s
    and killed, stderr)."""
    if _WARM and not fresh:
        return _WARM[0].run(argv, limit)
    t0 = time.perf_counter()
    p = subprocess.Popen(command(argv), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, env=child_env())
    try:
        _, err = p.communicate(timeout=4 * limit)
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
        return time.perf_counter() - t0, None, err
    return time.perf_counter() - t0, p.returncode, err


def command(argv: list[str]) -> list[str]:
    """The ``pneuma-tune`` command line, run by this Python on this checkout."""
    return [sys.executable, "-m", "tuning.cli", *argv]


def child_env() -> dict[str, str]:
    """The environment of the commands: this checkout first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    return env


def journal_bytes(folder: Path) -> int:
    """Total size of the journals under ``folder``, bytes."""
    return sum(j.stat().st_size for j in journals(folder))


def wait_for_progress(p: subprocess.Popen, folder: Path, before: int, size: int,
                      limit: float) -> tuple[float | None, float | None]:
    """(s until ``p`` first wrote to a journal, s until it stored a complete trial beyond
    ``before``); an end with status 0 counts as both (a resume of a finished study only
    writes its outputs again). None: not within 12 x ``limit`` s, or it ended
    otherwise."""
    t0 = time.perf_counter()
    wrote = None
    while time.perf_counter() - t0 < 12 * limit:
        if p.poll() is not None:
            done = time.perf_counter() - t0
            return (wrote or done, done) if p.returncode == 0 else (wrote, None)
        if wrote is None and journal_bytes(folder) > size:
            wrote = time.perf_counter() - t0
        if wrote is not None:
            try:
                if len(snapshot(folder)) > before:
                    return wrote, time.perf_counter() - t0
            except RuntimeError:
                pass  # a journal being created: read again
        time.sleep(0.1)
    return wrote, None


@dataclasses.dataclass
class Target:
    """One command on its folder: how to start it and where to read it."""

    name: str
    variant: str
    argv: list[str]
    folder: Path
    #: the run folder that show/export read (None: not a run folder, as fit's)
    run_folder: Callable[[], Path | None]

    def start(self) -> subprocess.Popen:
        """Start (or resume) the command."""
        return subprocess.Popen(command(self.argv), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, env=child_env())


def _latest_run_folder(folder: Path) -> Path | None:
    configs = sorted(folder.rglob("config.toml"), key=lambda p: p.stat().st_mtime)
    return configs[-1].parent if configs else None


def make_target(name: str, variant: str, work: Path, k: int, budget: int,
                rig_log: Path, figures: bool = True) -> Target:
    """The command ``name`` (``variant``: its optimiser for run) in a new folder; run and
    fit with ``--no-figures`` unless ``figures``."""
    folder = work / f"{name}-{variant}-{k}"
    drawn = [] if figures else ["--no-figures"]
    if name == "run":
        argv = ["run", "--optimizer", variant, "--budget", str(budget), "--batch", "4",
                "--fast", "--no-progress", "--workers", "1", "--scenarios",
                str(work / "short.toml"), "--out", str(folder), *drawn]
        return Target(name, variant, argv, folder, lambda: folder)
    if name == "bench":
        argv = ["bench", "--suite", "quick", "--no-progress", "--out", str(folder)]
        return Target(name, variant, argv, folder, lambda: _latest_run_folder(folder))
    argv = ["fit", "--log", str(rig_log), "--out", str(folder), "--budget", str(budget),
            "--batch", "12", "--params", "branches[*].null_offset", "--no-progress",
            "--no-polish", *drawn]
    return Target(name, variant, argv, folder, lambda: None)


def prepare_inputs(work: Path) -> Path:
    """The short scenario of the runs and the rig log of the fits; returns the log."""
    (work / "short.toml").write_text('type = "named"\nscenario = "paper-heave"\n'
                                     "duration_s = 0.5\n")
    import pneuma_gym

    log = work / "rig.csv"
    ro = pneuma_gym.simulate("cooperative", scenario="paper-heave", seed=1)
    ro.save_csv(log, measured=True)
    return log


def check_after(target: Target, kill: Kill, before: Snapshot, limit: float) -> Snapshot:
    """show, export and the journals after a kill; fills ``kill``; the new snapshot."""
    try:
        now = snapshot(target.folder)
    except RuntimeError as exc:
        kill.problems.append(str(exc))
        return before
    changed = [key for key, v in before.items() if now.get(key) != v]
    kill.lost = len(changed)
    if changed:
        kill.problems.append(f"{len(changed)} finished trials lost or changed")
    run_folder = target.run_folder()
    if run_folder is not None and (run_folder / "config.toml").is_file():
        wall, rc, err = timed(["show", str(run_folder)], limit)
        kill.show_s = wall
        if rc != 0 or wall > limit:
            kill.problems.append(f"show: status {rc} after {wall:.1f} s: "
                                 f"{err.strip()[-200:]}")
        wall, rc, err = timed(["export", str(run_folder)], limit)
        kill.export_s = wall
        if not (rc == 0 or (rc == 2 and NOTHING_YET in err)) or wall > limit:
            kill.problems.append(f"export: status {rc} after {wall:.1f} s: "
                                 f"{err.strip()[-200:]}")
    return now


def check_status(target: Target, kill: Kill, pid: int, trials: int) -> None:
    """``run_status.json`` of a run after its process ended: never "running" as read
    (:func:`tuning.run_folder.read_status`); after SIGTERM, if this process wrote it,
    ``interrupted`` by SIGTERM, with ``best_gains.json`` once a trial has finished."""
    if target.name != "run":
        return
    from tuning.run_folder import read_status

    status = read_status(target.folder) or {}
    if status.get("state") == "running":
        kill.problems.append(f"run_status.json says running for the gone process {pid}")
    if kill.signal != "SIGTERM" or kill.exit_status != 143 or status.get("pid") != pid:
        return  # a SIGTERM before the run wrote its status leaves the last one's
    if status.get("state") != "interrupted" or status.get("signal") != "SIGTERM":
        kill.problems.append(f"run_status.json after SIGTERM: {status.get('state')!r}")
    if trials and not (target.folder / "best_gains.json").is_file():
        kill.problems.append("no best_gains.json after SIGTERM")


def check_sigterm(kill: Kill) -> None:
    """The exit status after SIGTERM: 143 (-15: it came before the handler)."""
    if kill.exit_status == -signal.SIGTERM:
        kill.point += " (before the handler)"
    elif kill.exit_status != 143:
        kill.problems.append(f"exit status {kill.exit_status} after SIGTERM (expected 143)")


def kill_one(target: Target, p: subprocess.Popen, sig: int, point: str,
             max_delay: float) -> tuple[bool, str]:
    """Send ``sig`` to ``p`` at a ``point``; whether it was sent and the point's name."""
    if point == "in-write":
        # from a random moment after the process first wrote to the journal (its start
        # is the random points' business): the appends of the search, not only the first
        size, t0 = journal_bytes(target.folder), time.monotonic()
        while p.poll() is None and journal_bytes(target.folder) <= size and \
                time.monotonic() - t0 < 60:
            time.sleep(0.05)
        deadline = time.monotonic() + random.uniform(0.0, max_delay)
        while time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.02)
        if kill_in_write(p, target.folder, sig, give_up_s=4 * max_delay):
            return True, point
    deadline = time.monotonic() + random.uniform(1.0, max_delay)
    while time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.02)
    if p.poll() is not None:
        return False, point
    os.kill(p.pid, sig)
    return True, "random" if point == "random" else "random (no write caught)"


def run_command(name: str, variants: list[str], n: int, work: Path, budget: int,
                rig_log: Path, max_delay: float, limit: float,
                say: Callable[[str], None], points: tuple[str, ...] = POINTS,
                figures: bool = True) -> tuple[list[Kill], list[Target]]:
    """``n`` kills of command ``name``, cycling through ``variants``; SIGKILL and SIGTERM
    alternately, each kind of point in ``points`` for two kills in turn; ``figures``
    False runs run and fit with ``--no-figures`` (no kill lands while they draw)."""
    kills: list[Kill] = []
    targets: dict[str, Target] = {}
    procs: dict[str, subprocess.Popen] = {}
    snaps: dict[str, Snapshot] = {}
    try:
        _kill_loop(name, variants, n, work, budget, rig_log, max_delay, limit, say, points,
                   kills, targets, procs, snaps, figures)
    finally:
        for p in procs.values():  # what is left running: stopped as Ctrl-C would
            p.send_signal(signal.SIGTERM)
            p.communicate(timeout=120)
    return kills, list(targets.values())


def _kill_loop(name: str, variants: list[str], n: int, work: Path, budget: int,
               rig_log: Path, max_delay: float, limit: float, say: Callable[[str], None],
               points: tuple[str, ...], kills: list[Kill], targets: dict[str, Target],
               procs: dict[str, subprocess.Popen], snaps: dict[str, Snapshot],
               figures: bool = True) -> None:
    """The loop of :func:`run_command` (its lists and dicts filled in place)."""
    folders = 0
    i = 0
    while len(kills) < n:
        variant = variants[i % len(variants)]
        i += 1
        if variant not in targets:
            targets[variant] = make_target(name, variant, work, folders, budget, rig_log,
                                           figures)
            folders += 1
            snaps[variant] = {}
        target = targets[variant]
        p = procs.get(variant) or target.start()
        procs[variant] = p  # ended by run_command if this script is stopped
        sig = (signal.SIGKILL, signal.SIGTERM)[len(kills) % 2]
        point = points[(len(kills) // 2) % len(points)]
        sent, point = kill_one(target, p, sig, point, max_delay)
        if not sent:  # it finished first: a new folder next time
            p.communicate()
            del targets[variant], procs[variant]
            continue
        try:
            _, err = p.communicate(timeout=max(60.0, 6 * limit))
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
            err += " (did not exit within 60 s of the signal)"
        del procs[variant]
        trials_now = len(snapshot(target.folder)) if target.folder.exists() else 0
        kill = Kill(name, variant, signal.Signals(sig).name, point, trials_now,
                    p.returncode, None, None, None, None, 0, [])
        if sig == signal.SIGTERM:
            check_sigterm(kill)
        check_status(target, kill, p.pid, trials_now)
        if kill.problems:
            kill.problems.append(err.strip()[-300:])
        snaps[variant] = check_after(target, kill, snaps[variant], limit)
        size = journal_bytes(target.folder)
        resume = procs[variant] = target.start()  # the next process killed on the folder
        kill.resume_s, kill.progress_s = wait_for_progress(
            resume, target.folder, len(snaps[variant]), size, limit)
        if kill.resume_s is None:  # a fresh process: its imports come first
            kill.problems.append(f"the resume did not write to its journal within "
                                 f"{12 * limit:g} s")
        if kill.progress_s is None:
            kill.problems.append(f"the resume stored no new trial (or did not end with "
                                 f"status 0) within {12 * limit:g} s")
        if resume.poll() is not None:
            resume.communicate()
            del targets[variant], procs[variant]  # finished: a new folder next time
        kills.append(kill)
        say(_line(kill))


def baseline(folders: list[Path], limit: float) -> list[float]:
    """Wall times (s) of ``show`` and ``export`` on undisturbed, finished run folders: the
    floor of every figure above (the commands' imports)."""
    times = []
    for folder in folders:
        for argv in (["show", str(folder)], ["export", str(folder)]):
            times.append(timed(argv, limit, fresh=True)[0])
    return times


#: optimisers that replay from the start on a resume: a killed and resumed study holds
#: exactly the trials of an undisturbed one
REPLAYED = ("cmaes", "de", "nelder-mead")


def _vectors(folder: Path) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    return sorted(snapshot(folder).values())


def finish_runs(targets: list[Target], budget: int, say: Callable[[str], None]) -> list[str]:
    """Resume each run folder to its budget; the problems found. A study of a replayed
    optimiser (:data:`REPLAYED`) must then hold exactly the trials (gains and costs) of an
    undisturbed run of the same command; every other one its budget of complete trials."""
    problems = []
    for target in targets:
        p = subprocess.run(command(target.argv), capture_output=True, text=True,
                           env=child_env(), timeout=600)
        got = _vectors(target.folder)
        ok = p.returncode == 0 and (len(got) == budget or target.variant == "nelder-mead")
        same = ""
        if target.variant in REPLAYED:
            clean = target.folder.with_name(target.folder.name + "-undisturbed")
            argv = [a if a != str(target.folder) else str(clean) for a in target.argv]
            subprocess.run(command(argv), capture_output=True, env=child_env(), timeout=600)
            identical = got == _vectors(clean)
            ok = ok and identical
            same = (", the same trials as an undisturbed run" if identical
                    else ", NOT the trials of an undisturbed run")
        say(f"final resume {target.variant:12} status {p.returncode}, {len(got)} trials "
            f"of {budget}{same}: {'ok' if ok else 'FAILED'}")
        if not ok:
            problems.append(f"final resume of {target.folder}: status {p.returncode}, "
                            f"{len(got)} of {budget}{same}; {p.stderr.strip()[-300:]}")
    return problems


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.1f}"


def _line(k: Kill) -> str:
    return (f"{k.command:5} {k.variant:12} {k.signal:7} {k.point:25} trials {k.trials_at_kill:4} "
            f"status {k.exit_status!s:5} show {_fmt(k.show_s):>5} s export "
            f"{_fmt(k.export_s):>5} s resume {_fmt(k.resume_s):>5} s "
            f"(+trial {_fmt(k.progress_s):>5} s): "
            f"{'ok' if k.ok else 'FAILED: ' + '; '.join(k.problems)}")


def summary(kills: list[Kill]) -> str:
    """The table: per command and signal, kills, worst times, lost trials, failures."""
    rows = ["| command | signal | kills | in a journal write | max show s | max export s "
            "| max resume s (journal written) | max resume s (new trial) | trials lost "
            "| failed checks |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in COMMANDS:
        for sig in ("SIGKILL", "SIGTERM"):
            group = [k for k in kills if k.command == name and k.signal == sig]
            if not group:
                continue

            def worst(values: list[float | None]) -> str:
                got = [v for v in values if v is not None]
                return f"{max(got):.1f}" if got else "n/a"

            rows.append(
                f"| {name} | {sig} | {len(group)} | "
                f"{sum(k.point == 'in-write' for k in group)} | "
                f"{worst([k.show_s for k in group])} | {worst([k.export_s for k in group])} "
                f"| {worst([k.resume_s for k in group])} | "
                f"{worst([k.progress_s for k in group])} | {sum(k.lost for k in group)} | "
                f"{sum(not k.ok for k in group)} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=10,
                        help="kills of each command (default 10; SIGKILL and SIGTERM "
                             "alternately)")
    parser.add_argument("--commands", default=",".join(COMMANDS),
                        help="comma-separated, of run, bench, fit (default: all)")
    parser.add_argument("--optimizers", default=",".join(OPTIMIZERS),
                        help="the optimisers of run, in turn (default: all)")
    parser.add_argument("--budget", type=int, default=48,
                        help="evaluations of each run and fit (default 48)")
    parser.add_argument("--limit", type=float, default=10.0,
                        help="s within which show, export and the resume must work "
                             "(default 10)")
    parser.add_argument("--max-delay", type=float, default=8.0,
                        help="longest delay of a random kill after the start, s (default 8)")
    parser.add_argument("--points", default=",".join(POINTS),
                        help="kinds of kill point, two kills each in turn (default: "
                             "random,in-write)")
    parser.add_argument("--seed", type=int, default=0, help="of the kill points (default 0)")
    parser.add_argument("--keep", type=Path, default=None,
                        help="work in this folder and keep it (default: a temporary one)")
    args = parser.parse_args(argv)
    commands = [c for c in args.commands.split(",") if c]
    optimizers = [o for o in args.optimizers.split(",") if o]
    points = tuple(p for p in args.points.split(",") if p)
    for flag, given, valid in (("--commands", commands, COMMANDS),
                               ("--optimizers", optimizers, OPTIMIZERS),
                               ("--points", points, POINTS)):
        bad = [g for g in given if g not in valid]
        if bad or not given:
            print(f"kills.py: error: {flag} {bad[0] if bad else ''!r}: choose from "
                  f"{', '.join(valid)}", file=sys.stderr)
            return 2
    for flag, value, low in (("--n", args.n, 1), ("--budget", args.budget, 8),
                             ("--limit", args.limit, 1.0), ("--max-delay", args.max_delay,
                                                            1.5)):
        if not value >= low:
            print(f"kills.py: error: {flag} {value} must be >= {low}", file=sys.stderr)
            return 2
    random.seed(args.seed)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # cleans up as Ctrl-C
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="kills-") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        rig_log = prepare_inputs(work)
        _WARM.append(Warm(work))
        kills: list[Kill] = []
        problems: list[str] = []
        floor: list[float] = []
        for name in commands:
            variants = optimizers if name == "run" else ["quick" if name == "bench"
                                                         else "null-offsets"]
            done, left = run_command(name, variants, args.n, work, args.budget, rig_log,
                                     args.max_delay, args.limit,
                                     lambda s: print(s, flush=True), points)
            kills += done
            if name == "run":
                problems += finish_runs(left, args.budget, lambda s: print(s, flush=True))
                floor = baseline([t.folder for t in left], args.limit)
        _WARM.pop().close()
    print()
    print(summary(kills))
    failed = sum(not k.ok for k in kills) + len(problems)
    times = [t for k in kills for t in (k.show_s, k.export_s, k.resume_s) if t is not None]
    print(f"\nkills={len(kills)} failed_checks={failed} trials_lost="
          f"{sum(k.lost for k in kills)} worst_s={max(times) if times else float('nan'):.1f}"
          f" median_s={float(np.median(times)) if times else float('nan'):.1f} "
          f"wall_s={time.perf_counter() - t0:.0f}")
    if floor:
        print(f"undisturbed show/export (the floor: imports) on the finished run folders: "
              f"median {np.median(floor):.1f} s, max {max(floor):.1f} s over {len(floor)}")
    for problem in problems:
        print(f"FAILED: {problem}")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
