"""numba_threads: the thread count inside the block, and restored after it."""

from __future__ import annotations

import numba
import pytest

from pneuma_gym.parallel import numba_threads


def test_sets_and_restores_the_thread_count() -> None:
    before = numba.get_num_threads()
    with numba_threads(1) as inside:
        assert inside == 1 == numba.get_num_threads()
    assert numba.get_num_threads() == before


def test_restores_when_the_block_raises() -> None:
    before = numba.get_num_threads()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    try:
        with pytest.raises(RuntimeError, match="boom"), numba_threads(1):
            assert numba.get_num_threads() == 1
            raise RuntimeError("boom")
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    finally:
        numba.set_num_threads(before)


def test_none_leaves_the_count_and_out_of_range_counts_are_clipped() -> None:
    cores = numba.config.NUMBA_NUM_THREADS
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        with numba_threads(None) as inside:
            assert inside == 1
        with numba_threads(cores + 5) as inside:
            assert inside == cores
        with numba_threads(0) as inside:
            assert inside == 1
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)
