"""Faults on the distributed path of ``pneuma-tune run --dask-scheduler`` (issue 13).

Run with ``python reliability/dask_faults.py [--rounds N]`` (about 20 s per round on the
shared 2-core machine; 5 rounds took 1 min 53 s). On one loopback cluster (a ``dask scheduler``
and a ``dask worker --nworkers 2 --nthreads 1`` process, nannies included, on
127.0.0.1), each round runs two studies of 24 candidates in batches of 8, each with one
fault injected into its second batch:

* cmaes, with one worker process SIGKILLed while the scheduler has tasks of the batch on
  it (its nanny restarts it; the scheduler reruns its tasks elsewhere);
* tpe (ask and tell: the batch's trials RUNNING through the outage), with the scheduler
  SIGKILLed mid-batch and a new scheduler, with new workers, started on the same address
  (the workers of a lost scheduler close themselves);

and compares each disturbed study with a local run of the same configuration. It prints
one line per fault and, as its last lines::

    faults_injected=<worker kills + scheduler restarts>
    trials_lost=<trials of the budget missing from the disturbed studies, summed>
    trials_duplicated=<trial numbers or gain vectors stored twice, summed>
    histories_identical=<disturbed studies whose history.csv equals the local run's>/<all>
    tasks_rerun=<tasks the scheduler took from the killed workers and ran again, summed>
    worker_kill_extra_s=<max over rounds: faulted batch's wall time minus the median
                        undisturbed batch's>
    scheduler_restart_recovery_s=<max over rounds: from the new scheduler answering to the
                                 faulted batch's return>
    gone_stopped_after_s=<a scheduler killed for good, --dask-timeout 3: s from the kill
                         to the ClusterError>
    gone_states=<trial states of that study then (its lost batch FAIL, none RUNNING)>

After the rounds, that study is resumed on a new cluster; its trials lost and
duplicated are added to the totals.

The tests (tests/test_dask_faults.py) use the same cluster and fault injection.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import optuna

import tuning.objective
from tuning.config import TuneConfig
from tuning.objective import close_client
from tuning.run import RunResult, tune

ROOT = Path(__file__).resolve().parents[1]
#: generous: the machine may be loaded (2 cores shared with other work)
START_TIMEOUT_S = 120.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ProcessCluster:
    """A Dask scheduler and nanny-managed worker processes on 127.0.0.1, as subprocesses
    that can be SIGKILLed and restarted on the same address.

    Parameters
    ----------
    log_dir : pathlib.Path
        Folder for the processes' output (``scheduler-<i>.log``, ``workers-<i>.log``).
    n_workers : int
        Worker processes (one thread each), all under one ``dask worker`` process.
    """

    def __init__(self, log_dir: Path, n_workers: int = 2) -> None:
        self.log_dir, self.n_workers = log_dir, n_workers
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler: subprocess.Popen | None = None
        self.worker_procs: list[subprocess.Popen] = []
        self.worker_pids: set[int] = set()  # every worker process seen (for cleanup)
        self.monitor: Any = None  # a Client of the test, not of the run
        self._n_started = 0
        self.env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}

    def _spawn(self, args: list[str], name: str) -> subprocess.Popen:
        log = (self.log_dir / f"{name}-{self._n_started}.log").open("w")
        try:
            return subprocess.Popen([sys.executable, "-m", *args], stdout=log,
                                    stderr=subprocess.STDOUT, env=self.env, cwd=ROOT)
        finally:
            log.close()

    def start(self) -> None:
        """Start a scheduler on :attr:`address` and the workers; return once every
        worker has registered (RuntimeError after :data:`START_TIMEOUT_S`)."""
        from distributed import Client

        self._n_started += 1
        self.scheduler = self._spawn(
            ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
             str(self.port), "--no-dashboard"], "scheduler")
        self.worker_procs.append(self._spawn(
            ["distributed.cli.dask_worker", self.address, "--nworkers", str(self.n_workers),
             "--nthreads", "1", "--no-dashboard", "--death-timeout",
             str(int(START_TIMEOUT_S))], "workers"))
        self.monitor = Client(self.address, timeout=START_TIMEOUT_S, set_as_default=False)
        self.monitor.wait_for_workers(self.n_workers, timeout=START_TIMEOUT_S)
        self.worker_pids |= set(self.pids().values())

    def pids(self) -> dict[str, int]:
        """Worker address -> pid of the worker process (not its nanny)."""
        return self.monitor.run(os.getpid)

    def processing(self) -> dict[str, tuple]:
        """Worker address -> keys of the tasks the scheduler has assigned to it."""
        return self.monitor.processing()

    def tasks_taken_from_lost_workers(self) -> int:
        """How many times the scheduler took a task of the objective away from a worker
        that died while it had it (processing -> released on the worker's cleanup),
        since this scheduler started: each such task is then run again elsewhere."""
        def count(dask_scheduler: Any) -> int:
            return sum(1 for key, start, finish, _, stimulus, *_ in dask_scheduler.transition_log
                       if "_evaluate_chunk" in str(key) and start == "processing"
                       and finish == "released" and "worker-cleanup" in str(stimulus))

        return self.monitor.run_on_scheduler(count)

    def kill_scheduler(self) -> None:
        """SIGKILL the scheduler (its workers then close themselves)."""
        assert self.scheduler is not None
        self.scheduler.kill()
        self.scheduler.wait(timeout=30)
        self._close_monitor()

    def restart(self, timeout: float = START_TIMEOUT_S) -> float:
        """After :meth:`kill_scheduler`: start a new scheduler on the same address and new
        workers (as :meth:`start`), then check that the old ``dask worker`` process has
        exited by itself (the workers of a lost scheduler close); RuntimeError if it
        has not after ``timeout`` s. Returns when the new cluster had its workers
        (time.monotonic())."""
        old = list(self.worker_procs)
        self.start()
        up_at = time.monotonic()
        for p in old:
            try:
                p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                raise RuntimeError(f"dask worker process {p.pid} outlived its scheduler "
                                   f"by {timeout:g} s") from None
        return up_at

    def _close_monitor(self) -> None:
        if self.monitor is not None:
            close_client(self.monitor, quiet=True)  # its scheduler may be dead
            self.monitor = None

    def stop(self) -> None:
        """SIGKILL every process this cluster started, by pid (nothing of it is kept)."""
        if self.monitor is not None:
            with contextlib.suppress(Exception):
                self.worker_pids |= set(self.pids().values())
        self._close_monitor()
        procs = [p for p in (self.scheduler, *self.worker_procs) if p is not None]
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)
        for pid in self.worker_pids:  # the worker processes under the nannies
            cmdline = Path(f"/proc/{pid}/cmdline")
            with contextlib.suppress(OSError):
                if sys.executable.encode() in cmdline.read_bytes():
                    os.kill(pid, signal.SIGKILL)


@contextlib.contextmanager
def process_cluster(log_dir: Path, n_workers: int = 2) -> Iterator[ProcessCluster]:
    """A started :class:`ProcessCluster`, stopped on exit."""
    cluster = ProcessCluster(log_dir, n_workers)
    try:
        cluster.start()
        yield cluster
    finally:
        cluster.stop()


@dataclasses.dataclass
class BatchLog:
    """When the run's batches ran: ``spans`` (start, end) in time.monotonic() s, and
    ``current`` the number of the batch in flight (-1 between batches)."""

    spans: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    current: int = -1
    started: threading.Event = dataclasses.field(default_factory=threading.Event)

    def batch_at(self, t: float) -> int | None:
        """Index of the batch in flight at time ``t`` (None if none was)."""
        return next((i for i, (a, b) in enumerate(self.spans) if a <= t <= b), None)


@contextlib.contextmanager
def logged_batches() -> Iterator[BatchLog]:
    """Record the start and end of every Dask batch of the runs made inside."""
    log = BatchLog()
    original = tuning.objective.Objective._dask

    def _dask(self: tuning.objective.Objective, z: np.ndarray) -> Any:
        start = time.monotonic()
        log.current = len(log.spans)
        log.started.set()
        try:
            return original(self, z)
        finally:
            log.spans.append((start, time.monotonic()))
            log.current = -1

    tuning.objective.Objective._dask = _dask  # type: ignore[method-assign]
    try:
        yield log
    finally:
        tuning.objective.Objective._dask = original  # type: ignore[method-assign]


def _poll(condition: Callable[[], bool], alive: Callable[[], bool], timeout: float,
          what: str) -> None:
    """Wait until ``condition()`` holds (checked every 5 ms); RuntimeError naming
    ``what`` after ``timeout`` s or once ``alive()`` is false (the run ended)."""
    t0 = time.monotonic()
    while not condition():
        if not alive():
            raise RuntimeError(f"the run ended before {what}")
        if time.monotonic() - t0 > timeout:
            raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.005)


def kill_worker_mid_batch(cluster: ProcessCluster, log: BatchLog, batch: int,
                          alive: Callable[[], bool]) -> float:
    """SIGKILL a worker process while it evaluates a task of batch ``batch`` (or later).

    The victim is SIGSTOPped first and killed only if the scheduler still has a task of
    that batch on it and the driver is still inside the batch (a stopped worker returns
    nothing, so the batch cannot end in between); otherwise it is resumed and the next
    moment is tried. ``alive()`` tells whether the run still runs. Returns the time of
    the kill (time.monotonic()).
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        _poll(lambda: log.current >= batch, alive, START_TIMEOUT_S, f"batch {batch}")
        seen = log.current
        busy = [w for w, keys in cluster.processing().items() if keys]
        if not busy:
            time.sleep(0.005)
            continue
        pid = cluster.pids()[busy[0]]
        os.kill(pid, signal.SIGSTOP)
        try:
            if cluster.processing().get(busy[0]) and log.current == seen:
                os.kill(pid, signal.SIGKILL)
                return time.monotonic()
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
    raise RuntimeError("never caught a worker evaluating a batch")


def kill_scheduler_mid_batch(cluster: ProcessCluster, log: BatchLog, batch: int,
                             alive: Callable[[], bool]) -> float:
    """SIGKILL the scheduler while batch ``batch`` (or a later one) has tasks on it.

    Like :func:`kill_worker_mid_batch`: the scheduler is SIGSTOPped, and killed only if
    the driver is still inside the batch whose tasks were seen. Returns the time of the
    kill (time.monotonic())."""
    assert cluster.scheduler is not None
    pid = cluster.scheduler.pid
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        _poll(lambda: log.current >= batch, alive, START_TIMEOUT_S, f"batch {batch}")
        seen = log.current
        if not any(cluster.processing().values()):
            time.sleep(0.005)
            continue
        os.kill(pid, signal.SIGSTOP)
        if log.current == seen:
            t = time.monotonic()
            cluster.kill_scheduler()
            return t
        os.kill(pid, signal.SIGCONT)
    raise RuntimeError("never caught the scheduler with a batch in flight")


@dataclasses.dataclass
class FaultRun:
    """A run disturbed by one fault, and what it left."""

    kind: str  # "worker", "scheduler" or "scheduler-gone"
    result: RunResult | None
    error: BaseException | None
    log: BatchLog
    killed_at: float
    #: when the new scheduler had its workers (scheduler faults), else nan
    back_at: float = float("nan")
    #: tasks the scheduler took from the killed worker and ran again (worker faults)
    rerun_tasks: int = 0

    @property
    def faulted_batch(self) -> int:
        """Index of the batch the fault hit."""
        i = self.log.batch_at(self.killed_at)
        assert i is not None, "the fault hit no batch"
        return i

    @property
    def faulted_batch_s(self) -> float:
        """Wall time of the batch the fault hit (s)."""
        a, b = self.log.spans[self.faulted_batch]
        return b - a

    @property
    def undisturbed_batch_s(self) -> float:
        """Median wall time of the other batches but the first (s; the first compiles)."""
        others = [b - a for i, (a, b) in enumerate(self.log.spans)
                  if i not in (0, self.faulted_batch)]
        return float(np.median(others)) if others else float("nan")

    @property
    def recovery_s(self) -> float:
        """Worker kill: the faulted batch's wall time minus an undisturbed batch's
        (the extra time the kill cost; noise can make it negative).
        Scheduler restart: from the new scheduler with its workers to the faulted
        batch's return."""
        if self.kind == "worker":
            return self.faulted_batch_s - self.undisturbed_batch_s
        return self.log.spans[self.faulted_batch][1] - self.back_at


def run_with_fault(cfg: TuneConfig, cluster: ProcessCluster, kind: str,
                   batch: int = 1) -> FaultRun:
    """Run ``tune(cfg)`` (figures off) on ``cluster`` in a thread and inject one fault
    into batch ``batch``: ``"worker"`` (SIGKILL a worker mid-task), ``"scheduler"``
    (SIGKILL the scheduler, then start a new one and new workers on the same address) or
    ``"scheduler-gone"`` (SIGKILL the scheduler for good).

    Returns
    -------
    FaultRun
        The run's result (or the exception it raised), its batches and the fault times.
    """
    cfg = dataclasses.replace(cfg, dask_scheduler=cluster.address)
    out: dict[str, Any] = {}

    def target() -> None:
        try:
            out["result"] = tune(cfg, figures=False)
        except BaseException as exc:  # handed to the caller
            out["error"] = exc

    with logged_batches() as log:
        thread = threading.Thread(target=target, name=f"tune-{kind}-fault")
        thread.start()
        back_at = float("nan")
        rerun = cluster.tasks_taken_from_lost_workers() if kind == "worker" else 0
        try:
            if kind == "worker":
                killed_at = kill_worker_mid_batch(cluster, log, batch, thread.is_alive)
            elif kind in ("scheduler", "scheduler-gone"):
                killed_at = kill_scheduler_mid_batch(cluster, log, batch, thread.is_alive)
                if kind == "scheduler":
                    back_at = cluster.restart()
            else:
                raise ValueError(f"kind {kind!r}: use 'worker', 'scheduler' or "
                                 "'scheduler-gone'")
        finally:
            thread.join(timeout=10 * START_TIMEOUT_S)
        if thread.is_alive():
            raise RuntimeError(f"the run did not end after the {kind} fault")
    if kind == "worker":
        rerun = cluster.tasks_taken_from_lost_workers() - rerun
    return FaultRun(kind, out.get("result"), out.get("error"), log, killed_at, back_at,
                    rerun)


def study_trials(cfg: TuneConfig) -> list[optuna.trial.FrozenTrial]:
    """Every trial of ``cfg``'s study (journal in its run folder), in trial order."""
    from tuning.journal import journal_storage

    storage = journal_storage(Path(cfg.out) / "study.journal")
    return optuna.load_study(study_name=cfg.name, storage=storage).get_trials(deepcopy=False)


def lost_and_duplicated(cfg: TuneConfig) -> tuple[int, int, dict[str, int]]:
    """(trials of the budget missing, trials stored twice, count per trial state) of the
    study of ``cfg``: duplicates are repeated trial numbers or repeated gain vectors."""
    trials = study_trials(cfg)
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    numbers = [t.number for t in complete]
    params = [tuple(sorted(t.params.items())) for t in complete]
    dup = (len(numbers) - len(set(numbers))) + (len(params) - len(set(params)))
    states = {s.name: sum(t.state == s for t in trials) for s in optuna.trial.TrialState}
    return max(0, cfg.budget - len(complete)), dup, states


def heave_scenario(folder: Path, duration_s: float) -> Path:
    """A ``paper-heave`` scenario file cut (or stretched) to ``duration_s`` s: the
    length sets how long a candidate takes (~1 ms per simulated second, --fast)."""
    path = folder / f"heave-{duration_s:g}s.toml"
    path.write_text(f'type = "named"\nscenario = "paper-heave"\nduration_s = {duration_s}\n')
    return path


def fault_config(folder: Path, optimizer: str, name: str, duration_s: float = 20.0,
                 budget: int = 24, batch: int = 8) -> TuneConfig:
    """The study the faults are injected into: ``budget`` candidates in batches of
    ``batch`` (4 chunks on 2 workers), each ~0.05 s with the default ``duration_s``."""
    return TuneConfig(optimizer=optimizer, budget=budget, batch=batch, seed=3, fast=True,
                      progress=False, warm_start="none", workers=2,
                      scenarios=[str(heave_scenario(folder, duration_s))],
                      study_name=name, out=str(folder / name), dask_timeout=120.0)


def main(argv: list[str] | None = None) -> int:
    """Inject ``--rounds`` worker kills and scheduler restarts; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="rounds (default 3)")
    args = parser.parse_args(argv)
    lost = dup = identical = runs = rerun_total = 0
    worker_rec: list[float] = []
    sched_rec: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        with process_cluster(folder) as cluster:
            for r in range(args.rounds):
                for kind, optimizer in (("worker", "cmaes"), ("scheduler", "tpe")):
                    cfg = fault_config(folder, optimizer, f"{kind}-{r}")
                    local = dataclasses.replace(cfg, out=str(folder / f"{kind}-{r}-local"),
                                                dask_scheduler="")
                    tune(local, figures=False)
                    fault = run_with_fault(cfg, cluster, kind)
                    if fault.error is not None:
                        raise fault.error
                    n_lost, n_dup, states = lost_and_duplicated(cfg)
                    same = ((Path(cfg.out) / "history.csv").read_text()
                            == (Path(local.out) / "history.csv").read_text())
                    lost, dup, runs = lost + n_lost, dup + n_dup, runs + 1
                    identical += same
                    (worker_rec if kind == "worker" else sched_rec).append(fault.recovery_s)
                    rerun_total += fault.rerun_tasks
                    rerun = f", {fault.rerun_tasks} tasks rerun" if kind == "worker" else ""
                    print(f"round {r} {kind} fault in batch {fault.faulted_batch}{rerun}: "
                          f"lost {n_lost}, duplicated {n_dup}, states {states}, history "
                          f"{'identical' if same else 'DIFFERENT'}, faulted batch "
                          f"{fault.faulted_batch_s:.2f} s (undisturbed "
                          f"{fault.undisturbed_batch_s:.2f} s), recovery "
                          f"{fault.recovery_s:.2f} s", flush=True)
            gone = _gone_and_resumed(folder, cluster)
            lost, dup = lost + gone["lost"], dup + gone["duplicated"]
    print(f"faults_injected={runs}")
    print(f"trials_lost={lost}")
    print(f"trials_duplicated={dup}")
    print(f"histories_identical={identical}/{runs}")
    print(f"tasks_rerun={rerun_total}")
    print(f"worker_kill_extra_s={max(worker_rec):.2f}")
    print(f"scheduler_restart_recovery_s={max(sched_rec):.2f}")
    print(f"gone_stopped_after_s={gone['stopped_after_s']:.2f}")
    print(f"gone_states={gone['states']}")
    ok = gone["states"]["RUNNING"] == 0 and gone["error"]
    return 0 if lost == dup == 0 and identical == runs and ok else 1


def _gone_and_resumed(folder: Path, cluster: ProcessCluster) -> dict[str, Any]:
    """A tpe study whose scheduler dies for good in batch 1 (--dask-timeout 3), then
    resumed on a new cluster: stop time after the kill, the states after the stop, and
    the trials lost or duplicated after the resume."""
    from tuning.config import ClusterError

    cfg = dataclasses.replace(fault_config(folder, "tpe", "gone"), dask_timeout=3.0)
    fault = run_with_fault(cfg, cluster, "scheduler-gone")
    stopped = fault.log.spans[fault.faulted_batch][1] - fault.killed_at
    _, _, states = lost_and_duplicated(cfg)
    error = isinstance(fault.error, ClusterError)
    print(f"scheduler gone in batch {fault.faulted_batch} (--dask-timeout 3): stopped "
          f"{stopped:.2f} s after the kill with {type(fault.error).__name__}: "
          f"{fault.error}; states {states}", flush=True)
    cluster.restart()
    tune(dataclasses.replace(cfg, dask_scheduler=cluster.address), figures=False)
    lost, dup, resumed = lost_and_duplicated(cfg)
    print(f"resumed on a new cluster: lost {lost}, duplicated {dup}, states {resumed}",
          flush=True)
    return {"stopped_after_s": stopped, "states": states, "error": error, "lost": lost,
            "duplicated": dup}


if __name__ == "__main__":
    sys.exit(main())
