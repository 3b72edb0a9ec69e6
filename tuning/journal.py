"""The study journal's lock: one the operating system releases when its process dies.

optuna's :class:`~optuna.storages.journal.JournalFileBackend` serialises appends with a
lock *file* by default (``study.journal.lock``, made by ``symlink``), which nobody removes
when the process holding it is killed. The symlink it makes points at the journal's path
*as given*, so for a relative ``--out`` (``runs/coop``) it dangles; optuna's wait loop then
never reaches its 30 s grace period and retries without sleeping, at 100 % CPU, forever.

:class:`JournalFlock` replaces it: an exclusive ``fcntl.flock`` on the journal file itself,
held only while one append is written. The kernel drops a flock when the last descriptor of
its holder is closed, which includes the process dying by SIGKILL, so a killed command never
blocks the next, and the appends of two processes (run workers sharing a study, ``show``
while a run is going) still never interleave. Every journal pneuma-tune opens goes through
:func:`journal_storage`.

A ``study.journal.lock`` left by an earlier version (or by optuna's default lock) is removed
by :func:`clear_stale_lock` with one line on stderr once it has not changed for
:data:`STALE_LOCK_S` s (an append holds it for milliseconds); a fresher one is left alone.
Nothing of pneuma-tune waits for that file any more either way. flock works on local file
systems and on NFS v3 and later through the lock manager (Linux emulates flock with
``fcntl`` locks there); a journal on a file system without locks needs ``--storage``.

:class:`JournalFile` is optuna's backend with one change: optuna forces every append to
the disk (``fsync``), four to six per trial, which took a tenth of a short study's time.
A killed process loses nothing without it (what ``write`` handed to the kernel outlives
the process), other processes on the machine read the append at once, and on NFS the
``close`` after each append sends it to the server. The fsync guards against a power cut
or a crash of the operating system only; :class:`JournalFile` syncs at most once every
:data:`SYNC_INTERVAL_S` s, so such a crash can cost the last second of trials, which
the resumed study runs again (a torn last line is skipped by optuna's reader).
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.storages.journal._file import BaseJournalFileLock  # not re-exported (5.x)

#: the lock file of optuna's default lock (and of earlier pneuma-tune versions)
LEGACY_LOCK_SUFFIX = ".lock"
#: s without change after which a legacy lock file counts as left by a dead process
STALE_LOCK_S = 10.0
#: s between two fsyncs of a journal by one process (the appends between are written at once)
SYNC_INTERVAL_S = 1.0


class JournalFlock(BaseJournalFileLock):
    """An exclusive ``flock`` on the journal file, taken around each append.

    The descriptor is opened on :meth:`acquire` and closed on :meth:`release`, so no file
    stays open between appends and a dead holder's lock goes with its descriptors.

    Parameters
    ----------
    journal : str or pathlib.Path
        The journal file (created if missing).
    """

    def __init__(self, journal: str | Path) -> None:
        self.path = str(journal)
        self._fd: int | None = None

    def acquire(self) -> bool:
        """Block until this process holds the lock.

        Returns
        -------
        bool
            True (optuna's interface).
        """
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except BaseException:  # Ctrl-C or SIGTERM while waiting: nothing is held
            os.close(fd)
            raise
        self._fd = fd
        return True

    def release(self) -> None:
        """Release the lock (closing the descriptor releases it too)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)


def clear_stale_lock(journal: str | Path, stale_after_s: float = STALE_LOCK_S) -> bool:
    """Remove a ``<journal>.lock`` left by a killed process of an earlier version.

    The lock file of optuna's default lock carries no owner, so it is judged by its age:
    one that has not changed for ``stale_after_s`` s is stale (an append holds it for
    milliseconds). The removal is announced in one line on stderr.

    Parameters
    ----------
    journal : str or pathlib.Path
        The journal file.
    stale_after_s : float
        Age (s, of the lock file's own modification time) from which it is removed.

    Returns
    -------
    bool
        Whether a lock file was removed.
    """
    lock = Path(str(journal) + LEGACY_LOCK_SUFFIX)
    try:
        age = time.time() - lock.lstat().st_mtime  # lstat: the link itself, even dangling
    except OSError:
        return False
    if age < stale_after_s:
        return False
    try:
        lock.unlink()
    except FileNotFoundError:
        return False
    except OSError as exc:
        print(f"pneuma-tune: cannot remove the stale lock file {lock} "
              f"({exc.strerror or exc}); pneuma-tune no longer uses it", file=sys.stderr)
        return False
    print(f"pneuma-tune: removed the stale lock file {lock} ({age:.0f} s old, left by a "
          "killed process of an earlier version; journals are now locked with flock)",
          file=sys.stderr, flush=True)
    return True


class JournalFile(JournalFileBackend):
    """optuna's journal file backend, locked by :class:`JournalFlock`, whose appends are
    written at once and synced to the disk at most every ``sync_interval_s`` s.

    Parameters
    ----------
    journal : str or pathlib.Path
        The journal file (created if missing).
    sync_interval_s : float
        Least time between two fsyncs of this backend, s (0: after every append, as
        optuna's own backend).
    """

    def __init__(self, journal: str | Path, sync_interval_s: float = SYNC_INTERVAL_S) -> None:
        self._flock = JournalFlock(journal)
        super().__init__(str(journal), lock_obj=self._flock)
        self.path = str(journal)
        self.sync_interval_s = sync_interval_s
        self._last_sync = -float("inf")

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        """Append ``logs`` (one JSON line each, as optuna writes them) under the lock."""
        text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
        self._flock.acquire()
        try:
            with open(self.path, "ab") as f:
                f.write(text.encode("utf-8"))
                f.flush()
                now = time.monotonic()
                if now - self._last_sync >= self.sync_interval_s:
                    os.fsync(f.fileno())
                    self._last_sync = now
        finally:
            self._flock.release()


def journal_backend(journal: str | Path) -> JournalFile:
    """The journal file backend of ``journal``: a :class:`JournalFile` (after
    :func:`clear_stale_lock`); the file is created if missing."""
    clear_stale_lock(journal)
    return JournalFile(journal)


def journal_storage(journal: str | Path) -> JournalStorage:
    """An optuna storage on the journal file ``journal``, locked by :class:`JournalFlock`.

    Parameters
    ----------
    journal : str or pathlib.Path
        The journal file (``<run folder>/study.journal``); created if missing.

    Returns
    -------
    optuna.storages.JournalStorage
        The storage.
    """
    return JournalStorage(journal_backend(journal))


__all__ = [
    "STALE_LOCK_S",
    "SYNC_INTERVAL_S",
    "JournalFile",
    "JournalFlock",
    "clear_stale_lock",
    "journal_backend",
    "journal_storage",
]
