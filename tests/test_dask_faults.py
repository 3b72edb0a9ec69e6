"""Faults on the distributed path: a Dask worker killed mid-batch, the scheduler restarted
mid-batch, and a scheduler that never comes back, during ``pneuma-tune run``.

The cluster is real: a ``dask scheduler`` and a ``dask worker --nworkers 2`` process
(nannies included) on 127.0.0.1, started by ``reliability/dask_faults.py``, which also
injects the faults (the victim is SIGSTOPped first, so the kill is known to land while a
batch is in flight) and reproduces the figures of docs/reliability.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import sys
import time
import types
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import optuna
import pytest

from pneuma_gym.errors import ScenarioError
from pneuma_gym.evaluation import PARTS
from reliability.dask_faults import (
    START_TIMEOUT_S,
    ProcessCluster,
    fault_config,
    free_port,
    lost_and_duplicated,
    process_cluster,
    run_with_fault,
    study_trials,
)
from tuning.cli import main
from tuning.config import ClusterError, TuneConfig
from tuning.objective import BatchResult, Objective
from tuning.run import tune

PNEUMA_TUNE = Path(sys.executable).with_name("pneuma-tune")
COMPLETE = optuna.trial.TrialState.COMPLETE
RUNNING = optuna.trial.TrialState.RUNNING
FAIL = optuna.trial.TrialState.FAIL


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProcessCluster]:
    with process_cluster(tmp_path_factory.mktemp("dask-logs")) as c:
        yield c


@pytest.fixture
def up(cluster: ProcessCluster) -> ProcessCluster:
    """The module's cluster with its two workers (restarted if a test killed it)."""
    assert cluster.scheduler is not None
    if cluster.scheduler.poll() is not None:
        cluster.restart()
    cluster.monitor.wait_for_workers(cluster.n_workers, timeout=START_TIMEOUT_S)
    return cluster


def _local(cfg: TuneConfig) -> TuneConfig:
    """The same study, evaluated in this process (the undisturbed reference)."""
    local = dataclasses.replace(cfg, dask_scheduler="", out=cfg.out + "-local")
    tune(local, figures=False)
    return local


def _assert_every_trial_once_and_complete(cfg: TuneConfig) -> None:
    lost, duplicated, states = lost_and_duplicated(cfg)
    assert (lost, duplicated) == (0, 0), states
    assert [t.number for t in study_trials(cfg)] == list(range(cfg.budget))
    assert states["COMPLETE"] == cfg.budget == sum(states.values()), states


def _history(cfg: TuneConfig) -> str:
    return (Path(cfg.out) / "history.csv").read_text()


@pytest.mark.slow
def test_a_worker_killed_mid_batch_loses_and_duplicates_no_trial(
        up: ProcessCluster, tmp_path: Path) -> None:
    """The nanny restarts the worker and the scheduler reruns its tasks elsewhere: the
    study completes its budget, each trial once, and equals an undisturbed local run."""
    cfg = fault_config(tmp_path, "cmaes", "worker-kill")
    local = _local(cfg)
    pids = set(up.pids().values())
    fault = run_with_fault(cfg, up, "worker")
    assert fault.error is None, fault.error
    assert fault.log.batch_at(fault.killed_at) is not None, "the kill hit no batch"
    assert fault.rerun_tasks >= 1  # it held tasks of the batch, run again elsewhere
    # the start point (CMA-ES's centre, evaluated first on its own), then the batches
    assert len(fault.log.spans) == 1 + -(-(cfg.budget - 1) // cfg.batch)
    up.monitor.wait_for_workers(up.n_workers, timeout=START_TIMEOUT_S)
    assert len(set(up.pids().values()) - pids) == 1  # its nanny restarted the killed one
    _assert_every_trial_once_and_complete(cfg)
    assert _history(cfg) == _history(local)
    assert fault.result is not None and fault.result.n_evaluations == cfg.budget


@pytest.mark.slow
def test_a_scheduler_restarted_mid_batch_loses_and_duplicates_no_trial(
        up: ProcessCluster, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The scheduler is SIGKILLed mid-batch (its workers close themselves) and a new one
    with new workers comes up on the same address: the run reconnects, resubmits what had
    not come back, and its study equals an undisturbed local run's (tpe: ask and tell,
    the batch's trials RUNNING through the outage)."""
    cfg = fault_config(tmp_path, "tpe", "scheduler-restart")
    local = _local(cfg)
    with caplog.at_level(logging.WARNING, logger="tuning.objective"):
        fault = run_with_fault(cfg, up, "scheduler")
    assert fault.error is None, fault.error
    assert "lost the Dask scheduler" in caplog.text  # the run did see the outage
    assert fault.log.batch_at(fault.killed_at) is not None, "the kill hit no batch"
    batch_end = fault.log.spans[fault.faulted_batch][1]
    assert batch_end > fault.back_at  # the faulted batch came back from the new cluster
    _assert_every_trial_once_and_complete(cfg)
    assert _history(cfg) == _history(local)


@pytest.mark.slow
def test_a_scheduler_that_does_not_come_back_stops_the_run_resumably(
        up: ProcessCluster, tmp_path: Path) -> None:
    """With the scheduler gone for good, the run stops after --dask-timeout s with a
    ClusterError naming the address and the timeout; the lost batch's trials are FAIL (not
    RUNNING), the finished ones are in history.csv, and running the same configuration on
    a new cluster completes the budget with no trial lost or stored twice."""
    cfg = dataclasses.replace(fault_config(tmp_path, "tpe", "gone"), dask_timeout=3.0)
    fault = run_with_fault(cfg, up, "scheduler-gone")
    assert isinstance(fault.error, ClusterError), fault.error
    assert str(fault.error).startswith(
        f"no Dask scheduler answered at {up.address!r} for 3 s (--dask-timeout")
    k = fault.faulted_batch  # 1, or 2 if batch 1 was missed
    assert fault.log.spans[-1] == fault.log.spans[k]  # the run ended with it
    stopped_after = fault.log.spans[k][1] - fault.killed_at
    assert 3.0 <= stopped_after < 3.0 + 30.0
    states = [t.state for t in study_trials(cfg)]
    assert states == [COMPLETE] * (k * cfg.batch) + [FAIL] * cfg.batch  # none RUNNING
    rows = _history(cfg).splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(k * cfg.batch))
    assert (Path(cfg.out) / "best_gains.json").is_file()

    up.restart()
    res = tune(dataclasses.replace(cfg, dask_scheduler=up.address), figures=False)
    assert res.n_evaluations == cfg.budget
    lost, duplicated, counts = lost_and_duplicated(cfg)
    assert (lost, duplicated) == (0, 0), counts
    assert counts["COMPLETE"] == cfg.budget and counts["FAIL"] == cfg.batch, counts
    assert counts["RUNNING"] == 0, counts
    assert len(_history(cfg).splitlines()) == 1 + cfg.budget


@pytest.mark.slow
def test_an_evaluation_error_on_a_worker_is_raised_not_retried(up: ProcessCluster) -> None:
    """Only the cluster's faults are retried: the evaluation's own error (here a scenario
    file the worker cannot read) comes back at once, as a local run raises it."""
    objective = Objective("cooperative", scenarios=("/nonexistent/heave.toml",),
                          dask_scheduler=up.address, dask_timeout=120.0)
    t0 = time.monotonic()
    try:
        with pytest.raises(ScenarioError, match="does not exist"):
            objective([[0.0] * objective.gain_layout.size])
    finally:
        objective.close()
    assert time.monotonic() - t0 < 60.0


def test_no_scheduler_at_the_address_is_one_line_status_1_and_a_resumable_study(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Nothing listens at the address: the run waits --dask-timeout s, fails its first
    batch (FAIL, not RUNNING) and exits with status 1 and one line."""
    address = f"127.0.0.1:{free_port()}"
    out = tmp_path / "run"
    argv = ["run", "--optimizer", "random", "--budget", "4", "--batch", "2", "--fast",
            "--no-progress", "--study-name", "s", "--out", str(out),
            "--dask-scheduler", address, "--dask-timeout", "1"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"pneuma-tune: error: no Dask scheduler answered at '{address}' for 1 s" in err
    assert "Traceback" not in err
    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(out / "study.journal")))
    states = [t.state for t in optuna.load_study(study_name="s", storage=storage).trials]
    assert states == [FAIL, FAIL]
    assert not (out / "history.csv").exists()  # nothing finished, nothing to write


@pytest.mark.slow
def test_a_client_lost_between_batches_is_replaced(up: ProcessCluster) -> None:
    """A client that gave up reconnecting by itself between two batches (closed) is
    replaced by a new one at the next batch, which gives the same costs."""
    objective = Objective("cooperative", scenarios=("paper-single-0.5",),
                          dask_scheduler=up.address, dask_timeout=60.0)
    z = [[0.0] * objective.gain_layout.size, [0.5] * objective.gain_layout.size]
    try:
        first = objective(z)
        old = objective._client
        old.close()  # what a client does when its scheduler stays away past its timeout
        second = objective(z)
        assert objective._client is not old and objective._client.status == "running"
    finally:
        objective.close()
    np.testing.assert_array_equal(first.cost, second.cost)


class _FakeFuture:
    """A finished Dask future: a result, or an exception (``status`` "error")."""

    def __init__(self, outcome: object) -> None:
        self.outcome = outcome
        self.status = "error" if isinstance(outcome, BaseException) else "finished"

    def exception(self) -> BaseException:
        assert isinstance(self.outcome, BaseException)
        return self.outcome

    def result(self) -> object:
        if isinstance(self.outcome, BaseException):
            raise self.outcome
        return self.outcome


class _FakeClient:
    """Hands out futures whose outcomes are popped from ``outcomes`` in order."""

    def __init__(self, outcomes: list[object], workers: dict[str, int]) -> None:
        self.outcomes, self.workers, self.submitted = outcomes, workers, 0
        self.status = "running"

    def submit(self, *args: object, **kwargs: object) -> _FakeFuture:
        self.submitted += 1
        return _FakeFuture(self.outcomes.pop(0))

    def nthreads(self) -> dict[str, int]:
        return self.workers

    def wait_for_workers(self, n: int, timeout: float) -> None:
        assert len(self.workers) >= n

    def as_current(self) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()


def _fake_objective(monkeypatch: pytest.MonkeyPatch, client: _FakeClient,
                    timeout_s: float) -> Objective:
    import distributed

    def wait(fs: list[_FakeFuture], timeout: float, return_when: str) -> tuple:
        if not client.workers:
            raise TimeoutError
        return set(fs), set()

    monkeypatch.setattr(distributed, "wait", wait)
    objective = Objective("cooperative", dask_scheduler="127.0.0.1:1", dask_timeout=timeout_s)
    objective._client = client
    return objective


def _killed() -> BaseException:
    from distributed import KilledWorker

    return KilledWorker("_evaluate_chunk-x", types.SimpleNamespace(address="tcp://w"), 3)


def _ok(n: int) -> BatchResult:
    return BatchResult(cost=np.arange(n, dtype=float), failed=np.zeros(n, dtype=bool),
                       parts={k: np.zeros(n) for k in PARTS})


def test_a_chunk_that_killed_its_workers_is_resubmitted_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """KilledWorker (the scheduler already tried allowed-failures + 1 workers): the chunk
    is resubmitted once; a second KilledWorker of the same chunk is a ClusterError."""
    z = np.zeros((2, 4))
    client = _FakeClient([_ok(1), _killed(), _ok(1)], {"w": 1})
    res = _fake_objective(monkeypatch, client, 60.0)._dask(z)
    assert client.submitted == 3
    np.testing.assert_array_equal(res.cost, [0.0, 0.0])
    client = _FakeClient([_ok(1), _killed(), _killed()], {"w": 1})
    with pytest.raises(ClusterError, match="killed every Dask worker"):
        _fake_objective(monkeypatch, client, 60.0)._dask(z)


def test_a_scheduler_without_workers_for_the_timeout_is_a_cluster_error(
        monkeypatch: pytest.MonkeyPatch) -> None:
    client = _FakeClient([_ok(1)], {})
    objective = _fake_objective(monkeypatch, client, 0.2)
    objective._connected = lambda budget_s: client  # type: ignore[method-assign]
    with pytest.raises(ClusterError, match=r"had no worker for 0.2 s \(--dask-timeout\)"):
        objective._dask(np.zeros((1, 4)))
