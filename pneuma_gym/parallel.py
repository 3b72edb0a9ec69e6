"""How many threads numba's parallel kernels use, set for a block and then restored."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numba


@contextmanager
def numba_threads(threads: int | None) -> Iterator[int]:
    """Run the block with ``threads`` numba worker threads; restore the previous count
    after it, also when it raises.

    Parameters
    ----------
    threads
        Worker threads; clipped to 1..``numba.config.NUMBA_NUM_THREADS`` (the cores numba
        started with). None leaves the current count as it is.

    Yields
    ------
    int
        The thread count in force inside the block.
    """
    old = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield numba.get_num_threads()
    finally:
        numba.set_num_threads(old)
