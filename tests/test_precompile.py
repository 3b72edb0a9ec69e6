"""``python -m pneuma_gym.precompile``: it reaches every kernel the library calls, and the
library reaches each of the large kernels with one argument type only (a second type
would be a second compile of about a minute from a clean checkout)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from pneuma_gym.kernel_cache import kernel_array
from pneuma_gym.precompile import main, precompile

#: the kernels the library calls from Python, by module
KERNELS = {
    "pneuma_gym.rollout_kernel": ("closed_loop", "closed_loop_batch",
                                  "closed_loop_batch_continue"),
    "pneuma_gym.fitting.kernels": ("closed_loop_batch_recorded",),
    "pneuma_gym.plant.openloop": ("_run_batch",),
    "pneuma_gym.stepping": ("_tick", "_read"),
    "pneuma_gym.envs.interval_math": ("observe_rows", "finish_rows"),
}

_SIGNATURES = """
import importlib, json, sys
from pneuma_gym.precompile import precompile
precompile(jobs=1)
import pneuma_gym, numpy as np
from pneuma_gym.plant.openloop import simulate_open_loop
from pneuma_gym.scenarios import get_scenario
# a user's read-only command table, a scenario's read-only demand
u = np.zeros((10, 3)); u.setflags(write=False)
simulate_open_loop(u, "paper-rig")
pneuma_gym.simulate("pid", scenario=get_scenario("roll", duration_s=0.1))
kernels = json.loads(sys.argv[1])
print(json.dumps({name: [str(sig) for sig in
                         getattr(importlib.import_module(module), name).signatures]
                  for module, names in kernels.items() for name in names}))
"""


@pytest.mark.slow  # a fresh interpreter loads every kernel from the cache: about 10 s
def test_every_kernel_is_reached_and_never_with_a_read_only_array() -> None:
    """A kernel is compiled once per argument type, and numba types a read-only array
    apart from a writable one: each path of the library must hand the kernels the same
    types (inside the kernels, ``closed_loop`` passes ``record_every`` on as an int64 for
    the same reason). ``closed_loop`` has two entry types, the records
    (:mod:`pneuma_gym.rollout`) and plain tuples (the environments); it only unpacks them
    for the tick loop, which sees one type."""
    done = subprocess.run([sys.executable, "-c", _SIGNATURES, json.dumps(KERNELS)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    signatures = json.loads(done.stdout.splitlines()[-1])
    assert all(signatures.values()), signatures  # every kernel reached
    assert not [s for sigs in signatures.values() for s in sigs if "readonly" in s], signatures
    counts = {name: len(sigs) for name, sigs in signatures.items()}
    assert counts == {**dict.fromkeys(counts, 1), "closed_loop": 2}, counts


def test_kernel_array_copies_only_what_the_kernels_could_not_take() -> None:
    a = np.zeros((4, 3))
    assert kernel_array(a) is a
    ro = np.zeros((4, 3))
    ro.setflags(write=False)
    for other in (ro, np.zeros((3, 4)).T, np.zeros((4, 3), dtype=np.float32)):
        got = kernel_array(other)
        assert got is not other and got.flags.writeable and got.flags.c_contiguous
        assert got.dtype == np.float64 and np.array_equal(got, other)
    assert not ro.flags.writeable  # the caller's array is left as it was


def test_bad_jobs_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--jobs", "0"])
    assert exit_info.value.code == 2
    assert "--jobs: 0 must be >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="jobs must be >= 1, got 0"):
        precompile(jobs=0)
