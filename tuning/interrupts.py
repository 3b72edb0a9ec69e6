"""SIGTERM handled as Ctrl-C: what finished is written, and the exit status says which.

``pneuma-tune`` installs :func:`sigterm_as_interrupt` around every command: the first
SIGTERM raises :class:`KeyboardInterrupt` where the process is, exactly as Ctrl-C does, so
every command's Ctrl-C path runs (a run writes ``best_gains.json``, ``history.csv`` and its
figures from the finished evaluations, marks its unfinished batch FAIL and sets its status
to ``interrupted``). The handler then restores the default action: a second SIGTERM ends
the process at once (its folder then reads "killed", :func:`tuning.run_folder.read_status`).
The exit status is :data:`SIGINT_STATUS` (130) after Ctrl-C and :data:`SIGTERM_STATUS`
(143, 128 + 15, what a shell reports for a process ended by SIGTERM) after SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: exit status after Ctrl-C (128 + SIGINT)
SIGINT_STATUS = 130
#: exit status after SIGTERM (128 + SIGTERM)
SIGTERM_STATUS = 143

_received: list[int] = []


def _on_sigterm(signum: int, frame: object) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process
    _received.append(signum)
    raise KeyboardInterrupt


def terminated() -> bool:
    """Whether the interruption being handled came from SIGTERM (not Ctrl-C)."""
    return bool(_received)


def cause() -> str:
    """What interrupted the command: ``"SIGTERM"`` or ``"Ctrl-C"`` (for status files and
    messages)."""
    return "SIGTERM" if terminated() else "Ctrl-C"


def exit_status() -> int:
    """The exit status of an interrupted command: 143 after SIGTERM, 130 after Ctrl-C."""
    return SIGTERM_STATUS if terminated() else SIGINT_STATUS


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt (once; see the module docstring).

    Outside the main thread (where Python cannot set handlers) the block runs unchanged.
    The previous handler is restored on leaving.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


__all__ = ["SIGINT_STATUS", "SIGTERM_STATUS", "cause", "exit_status", "sigterm_as_interrupt",
           "terminated"]
