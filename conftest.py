"""pytest configuration shared by the tests and the docstring examples.

``--doctest-modules`` (pyproject.toml) would import every module of ``pneuma_gym``,
``tuning`` and ``agents`` to look for examples, ``agents`` with torch and
stable-baselines3 among them. Modules whose source has no ``>>>`` example are not
collected, so only the modules with examples are imported; those share the compiled
kernels (numba's on-disk cache) and the imports with the tests of the same run.

``make test`` runs the suite on parallel workers (pytest-xdist, ``-n auto --dist
loadfile``: each test file on one worker, so a module-scoped fixture is built once). The
workers share numba's on-disk caches in the package's ``__pycache__``: a kernel one worker
compiled loads from disk in the other. The controller process checks those caches against
the kernel sources once, before any worker starts (:func:`pytest_configure`), so no worker
deletes the files another has just written, and then compiles them, once, in two processes
(:mod:`pneuma_gym.precompile`), so that no two workers compile the same kernel at once.

Each worker of a parallel run computes on one thread (``numba.set_num_threads(1)``), and
OpenMP threads sleep instead of spinning while they wait (``OMP_WAIT_POLICY=PASSIVE``, read
when numba's OpenMP layer loads; the commands the tests start inherit it). Two workers
that each ran numba's kernels on every core, with OpenMP's default of spinning between
parallel regions, took twice the CPU time of the same work on one thread each: measured
on a 2-core machine, two concurrent runs of the open-loop fit test took 62 s each, and
30 s each on one thread per worker. torch's default thread count follows
``OMP_NUM_THREADS``, set to 1 alike. Tests that ask for a thread count
(``threads=2``, ``numba_threads``) still get it: ``NUMBA_NUM_THREADS`` is left as it is.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent
PACKAGES = tuple(ROOT / name for name in ("pneuma_gym", "tuning", "agents"))


def pytest_configure(config: pytest.Config) -> None:
    """In the controller of a parallel run (or a plain run), drop numba caches that no longer
    match the kernel sources before any test imports a kernel.

    Parameters
    ----------
    config : pytest.Config
        The run's configuration; an xdist worker has ``config.workerinput`` and skips this
        (its controller has done it).
    """
    if hasattr(config, "workerinput"):
        if config.workerinput.get("workercount", 1) > 1:
            _share_the_cores()
        return
    from pneuma_gym import kernel_cache  # checks on import (invalidate_stale_caches)

    kernel_cache.invalidate_stale_caches()
    if getattr(config.option, "numprocesses", None):
        _compile_before_the_workers(config)


def _compile_before_the_workers(config: pytest.Config) -> None:
    """Compile the kernels once, in two processes, before the workers start.

    From a clean checkout every worker (and every command a test starts before the
    caches are written) would compile the same kernels side by side: the closed-loop
    kernel alone takes about a minute of one core. Where the caches are current this only
    loads them (a few seconds)."""
    from pneuma_gym.precompile import precompile

    try:
        seconds = precompile(jobs=2)
    except Exception as exc:  # the tests that reach the broken kernel say why
        config.stash[_PRECOMPILE] = (f"pneuma_gym.precompile failed ({type(exc).__name__}: "
                                     f"{exc}); the workers compiled the kernels themselves")
    else:
        config.stash[_PRECOMPILE] = (f"numba kernels compiled or loaded in {seconds:.1f} s "
                                     "before the workers started (pneuma_gym.precompile)")


_PRECOMPILE = pytest.StashKey[str]()


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    """Say how long the kernels took to compile (or load) before the workers started."""
    line = config.stash.get(_PRECOMPILE, None)
    if line is not None:
        terminalreporter.write_line(line)


#: the test files that take longest (their sum over tests on 2 workers, measured), heaviest
#: first: a run starts them first (``make test`` passes ``--no-loadscope-reorder``, which
#: keeps this order instead of xdist's order by test count), so that no long file is
#: left alone at the end while the other worker waits
HEAVY_FIRST = ("test_fit.py", "test_bench.py", "test_kills.py", "test_soak.py",
               "test_agents_distributed.py", "test_rig_workflow.py", "test_dask_faults.py",
               "test_tune_ux.py", "test_tuning_search.py", "test_agents.py",
               "test_tutorial.py", "test_agents_benchmark.py", "test_amortized.py",
               "test_readme.py")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put the tests of :data:`HEAVY_FIRST` first, in its order (a stable sort: the order
    within a file, and of every other file, is kept).

    Parameters
    ----------
    items : list of pytest.Item
        The collected tests, reordered in place.
    """
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def _share_the_cores() -> None:
    """One numba thread for this worker's tests, and OpenMP threads that sleep while they
    wait: parallel workers share the cores instead of spinning against each other."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # torch's default intra-op threads
    import numba

    numba.set_num_threads(1)


def pytest_ignore_collect(collection_path: Path) -> bool | None:
    """Skip a package module that has no docstring example (None: let pytest decide).

    Parameters
    ----------
    collection_path : pathlib.Path
        A file or folder pytest is about to collect.

    Returns
    -------
    bool or None
        True for a ``.py`` file under ``pneuma_gym``, ``tuning`` or ``agents`` without
        ``>>>``; None for everything else (the tests are always collected).
    """
    if collection_path.suffix != ".py" or not any(
            collection_path.is_relative_to(package) for package in PACKAGES):
        return None
    return True if ">>>" not in collection_path.read_text() else None


@pytest.fixture
def diverging_plant(monkeypatch: pytest.MonkeyPatch) -> Any:
    """A plant that blows up within milliseconds, for the tests of what a failed run
    returns (a flagged finite cost, the failure penalty, an early stop).

    No valid plant does at the step the solver chooses (docs/reliability.md), so this one
    is a plant with a sub-nanosecond time scale (a 1 mm^3 supply line fed through a
    10 cm^2 orifice) run at the default 1 ms step: the stiffness analysis
    (:func:`~pneuma_gym.plant.integrator.stiffness_factor`) is switched off, so the solver
    neither refines its step nor refuses the plant. It fails in the first control tick.
    """
    import pneuma_gym.plant.integrator as integrator
    from pneuma_gym.params import preset

    # solver_for and check_stiffness look it up here
    monkeypatch.setattr(integrator, "stiffness_factor", lambda packed, solver: integrator.
                        Stiffness(1, 0.0, float("inf"), "", 0, solver.physics_dt))
    return preset("ideal").replace(supply={"line_volume": 1e-9, "feed_area": 1e-3})
