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
"""

from __future__ import annotations

import fcntl
import os
import sys
import time
from pathlib import Path

from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.storages.journal._file import BaseJournalFileLock  # not re-exported (5.x)

#: the lock file of optuna's default lock (and of earlier pneuma-tune versions)
LEGACY_LOCK_SUFFIX = ".lock"
#: s without change after which a legacy lock file counts as left by a dead process
STALE_LOCK_S = 10.0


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


def journal_backend(journal: str | Path) -> JournalFileBackend:
    """The journal file backend of ``journal`` with :class:`JournalFlock` (after
    :func:`clear_stale_lock`); the file is created if missing."""
    clear_stale_lock(journal)
    return JournalFileBackend(str(journal), lock_obj=JournalFlock(journal))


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
    "JournalFlock",
    "clear_stale_lock",
    "journal_backend",
    "journal_storage",
]
