"""Several processes on one study, killed workers, resumption, and Dask evaluation."""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

import tuning.objective
import tuning.search
from pneuma_gym.controllers.gains import layout_for
from tuning.config import TuneConfig
from tuning.run import make_objective, tune
from tuning.search import Search, open_study
from tuning.study_space import GainStudySpace

PNEUMA_TUNE = Path(sys.executable).with_name("pneuma-tune")
COMPLETE = optuna.trial.TrialState.COMPLETE
STUDY = "shared"
BUDGET = 60

Snapshot = dict[int, tuple[tuple[float, ...], float]]


def _short_scenario(folder: Path, duration_s: float = 2.0) -> Path:
    path = folder / "heave-short.toml"
    path.write_text(f'type = "named"\nscenario = "paper-heave"\nduration_s = {duration_s}\n')
    return path


def _snapshot(journal: Path) -> Snapshot:
    """number -> (params, value) of the complete trials, read as a third process would."""
    if not journal.exists():
        return {}
    storage = JournalStorage(JournalFileBackend(str(journal)))
    try:
        study = optuna.load_study(study_name=STUDY, storage=storage)
    except KeyError:  # study not created yet
        return {}
    return {t.number: (tuple(t.params[k] for k in sorted(t.params)), float(t.value))
            for t in study.get_trials(deepcopy=False, states=(COMPLETE,))}


def _trials(journal: Path) -> list[optuna.trial.FrozenTrial]:
    storage = JournalStorage(JournalFileBackend(str(journal)))
    return optuna.load_study(study_name=STUDY, storage=storage).get_trials(deepcopy=False)


#: a ``pneuma-tune`` whose objective, at its ``HOLD_AT``-th batch, writes its pid to the
#: file ``HOLD_MARKER`` and never returns: the process is then inside an evaluation, its
#: batch's trials RUNNING with its pid and host, and holds no lock (the point to kill it)
HOLDING_WORKER = """
import os, sys, time
from pathlib import Path
import tuning.objective
from tuning.cli import main

hold_at, marker = int(os.environ["HOLD_AT"]), Path(os.environ["HOLD_MARKER"])
original, calls = tuning.objective.Objective.__call__, []

def held(obj, z):
    calls.append(len(z))
    if len(calls) == hold_at:
        marker.write_text(str(os.getpid()))
        while True:
            time.sleep(60)
    return original(obj, z)

tuning.objective.Objective.__call__ = held
sys.exit(main(sys.argv[1:]))
"""


def _wait_for_marker(marker: Path, procs: list[subprocess.Popen]) -> None:
    """Until ``marker`` exists: its worker signalled that it holds mid-evaluation (fails
    if every worker ended first; the limit only guards against a hang)."""
    t0 = time.monotonic()
    while not marker.exists():
        if all(p.poll() is not None for p in procs) or time.monotonic() - t0 > 600:
            raise AssertionError(f"{marker.name} never appeared (return codes "
                                 f"{[p.poll() for p in procs]})")
        time.sleep(0.05)


@dataclasses.dataclass
class KilledStudy:
    before_first_kill: Snapshot
    before_second_kill: Snapshot
    final: Snapshot
    final_states: dict[str, int]
    complete_numbers: list[int]
    failed_pids: set[object]
    killed_pids: set[int]
    resume_rc: int
    resume_out: str


@pytest.fixture(scope="module")
def killed_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[KilledStudy]:
    """Two workers on one journal study; SIGKILL one mid-run, later the other; resume.

    Each worker is killed where it signals that it holds in the middle of a batch (worker
    a at its 3rd batch, b at its 8th: 4 + 14 trials of theirs complete), not after a
    sleep: the same trials are in flight at each kill however loaded the machine is."""
    folder = tmp_path_factory.mktemp("killed")
    out = folder / "run"
    journal = out / "study.journal"
    args = ["run", "--optimizer", "random", "--batch", "2", "--budget", str(BUDGET),
            "--fast", "--no-progress", "--no-figures", "--workers", "1", "--scenarios",
            "paper-single-0.5", "--study-name", STUDY, "--out", str(out)]
    root = str(Path(__file__).resolve().parents[1])
    procs: list[subprocess.Popen] = []

    def start(hold_at: int = 0, marker: Path | None = None) -> subprocess.Popen:
        env = dict(os.environ, PYTHONPATH=root)
        if marker is not None:
            env.update(HOLD_AT=str(hold_at), HOLD_MARKER=str(marker))
            cmd = [sys.executable, "-c", HOLDING_WORKER, *args]
        else:
            cmd = [str(PNEUMA_TUNE), *args]
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             cwd=folder, start_new_session=True, env=env)
        procs.append(p)
        return p

    try:
        a = start(3, folder / "a.holding")
        b = start(8, folder / "b.holding")
        _wait_for_marker(folder / "a.holding", [a, b])
        assert a.poll() is None and b.poll() is None, "a worker ended before the kill"
        a.kill()
        a.wait(timeout=60)
        assert a.returncode == -signal.SIGKILL
        first = _snapshot(journal)  # everything complete when worker a died
        _wait_for_marker(folder / "b.holding", [b])
        b.kill()
        b.wait(timeout=60)
        assert b.returncode == -signal.SIGKILL
        second = _snapshot(journal)
        assert len(second) == 4 + 14 < BUDGET  # a's two batches and b's seven
        c = start()
        out_c, _ = c.communicate(timeout=600)
        trials = _trials(journal)
        states = {st.name: sum(t.state == st for t in trials)
                  for st in optuna.trial.TrialState}
        failed = {t.user_attrs.get("pid") for t in trials
                  if t.state == optuna.trial.TrialState.FAIL}
        numbers = [t.number for t in trials if t.state == COMPLETE]
        yield KilledStudy(first, second, _snapshot(journal), states, numbers, failed,
                          {a.pid, b.pid}, c.returncode, out_c)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)
            if p.stdout is not None:
                p.stdout.close()


@pytest.mark.slow
def test_resumed_run_completes_the_budget(killed_study: KilledStudy) -> None:
    assert killed_study.resume_rc == 0, killed_study.resume_out
    assert f"{BUDGET} evaluations in the study" in killed_study.resume_out
    assert len(killed_study.final) == BUDGET


@pytest.mark.slow
def test_no_completed_trial_is_lost_or_changed(killed_study: KilledStudy) -> None:
    final = killed_study.final
    for snap in (killed_study.before_first_kill, killed_study.before_second_kill):
        assert snap, "nothing was complete before a kill"
        assert set(snap) <= set(final)
        for number, (params, value) in snap.items():
            assert final[number] == (params, value)
    assert set(killed_study.before_first_kill) <= set(killed_study.before_second_kill)
    numbers = killed_study.complete_numbers
    assert len(numbers) == len(set(numbers)) == len(final)
    assert all(np.isfinite(v) for _, v in final.values())


@pytest.mark.slow
def test_each_finished_trial_is_kept_once(killed_study: KilledStudy) -> None:
    params = [p for p, _ in killed_study.final.values()]
    assert len(set(params)) == len(params), (
        f"{len(params) - len(set(params))} duplicate parameter vectors")


@pytest.mark.slow
def test_the_killed_workers_trials_are_failed_not_left_running(
        killed_study: KilledStudy) -> None:
    states = killed_study.final_states
    assert states["RUNNING"] == 0 and states["WAITING"] == 0, states
    assert states["COMPLETE"] == BUDGET
    # what was in flight when the workers died was failed, and only that
    assert states["FAIL"] >= 2
    assert killed_study.failed_pids == killed_study.killed_pids


@pytest.mark.slow
def test_two_workers_sharing_a_study_complete_the_budget(tmp_path: Path) -> None:
    budget = 60
    out = tmp_path / "run"
    cmd = [str(PNEUMA_TUNE), "run", "--optimizer", "random", "--batch", "2",
           "--budget", str(budget), "--fast", "--no-progress", "--no-figures", "--workers", "1",
           "--scenarios", str(_short_scenario(tmp_path)), "--study-name", STUDY,
           "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, cwd=tmp_path) for _ in range(2)]
    try:
        outs = [p.communicate(timeout=120)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    assert [p.returncode for p in procs] == [0, 0], outs
    trials = _trials(out / "study.journal")
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    # exactly the budget is not guaranteed (see the bounded-overshoot test): overshoot is bounded
    # by one batch of the other worker
    assert budget <= len(trials) <= budget + 2
    params = {tuple(sorted(t.params.items())) for t in trials}
    assert len(params) == len(trials)
    assert len({t.user_attrs["pid"] for t in trials}) == 2  # both workers evaluated


class _StillEvaluatingError(BaseException):
    """Not an Exception: a killed process runs no handler, so its trials stay RUNNING
    (an objective that raises an Exception has its batch marked FAIL)."""


class _Evaluating:
    """An objective that never returns: its worker stays in the middle of a batch."""

    def __init__(self, objective: tuning.objective.Objective) -> None:
        self.size = objective.size

    def __call__(self, z: np.ndarray) -> tuning.objective.BatchResult:
        raise _StillEvaluatingError


def test_a_worker_does_not_wait_for_trials_in_flight_and_overshoot_is_bounded(
        tmp_path: Path) -> None:
    """Worker B asks its batch between worker A's count of the study and A's asks and never
    finishes (as if killed). A completes the budget by itself (RUNNING trials are not
    reserved), and the study can exceed the budget by at most B's batch (README)."""
    cfg = TuneConfig(optimizer="random", budget=2, batch=2, fast=True, progress=False,
                     warm_start="none", scenarios=[str(_short_scenario(tmp_path, 0.5))],
                     study_name=STUDY, out=str(tmp_path / "run"))
    run_dir = Path(cfg.out)
    worker_b = Search(cfg, _Evaluating(make_objective(cfg)), open_study(cfg, run_dir), None)
    with pytest.raises(_StillEvaluatingError):
        worker_b.run()  # B asks its batch and never finishes it
    worker_a = Search(cfg, make_objective(cfg), open_study(cfg, run_dir), None)
    worker_a.run()
    trials = _trials(run_dir / "study.journal")
    states = [t.state for t in trials]
    complete = states.count(optuna.trial.TrialState.COMPLETE)
    running = states.count(optuna.trial.TrialState.RUNNING)
    assert running == cfg.batch  # B's batch, still in flight
    assert complete == cfg.budget
    assert complete + running <= cfg.budget + cfg.batch


def _orphan(cfg: TuneConfig, **attrs: object) -> int:
    """A RUNNING trial left by a worker that died (asked from another study handle)."""
    study = open_study(cfg, Path(cfg.out))
    trial = study.ask(GainStudySpace(layout_for(cfg.controller, cfg.layout)).distributions())
    for k, v in attrs.items():
        trial.set_user_attr(k, v)
    return trial.number


def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def _orphan_cfg(tmp_path: Path) -> TuneConfig:
    return TuneConfig(optimizer="random", budget=4, batch=2, fast=True, progress=False,
                      scenarios=[str(_short_scenario(tmp_path, 0.5))], study_name=STUDY,
                      out=str(tmp_path / "run"))


def test_a_dead_workers_running_trial_is_failed(tmp_path: Path) -> None:
    cfg = _orphan_cfg(tmp_path)
    number = _orphan(cfg, pid=_dead_pid(), host=socket.gethostname())
    res = tune(cfg, figures=False)
    assert res.n_evaluations == cfg.budget
    trials = _trials(Path(cfg.out) / "study.journal")
    assert trials[number].state == optuna.trial.TrialState.FAIL
    assert sum(t.state == optuna.trial.TrialState.COMPLETE for t in trials) == cfg.budget


@pytest.mark.slow
def test_a_trial_orphaned_before_it_got_its_pid_does_not_block_the_study(
        tmp_path: Path) -> None:
    cfg = _orphan_cfg(tmp_path)
    _orphan(cfg)  # killed right after ask(): no pid, no host
    res = tune(cfg, figures=False)
    assert res.n_evaluations == cfg.budget


# ----------------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def dask_cluster() -> Iterator[str]:
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


@pytest.mark.slow
def test_dask_cluster_gives_the_local_result(tmp_path: Path, dask_cluster: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = TuneConfig(optimizer="cmaes", budget=24, batch=8, seed=2, fast=True,
                     progress=False, scenarios=[str(_short_scenario(tmp_path))],
                     out=str(tmp_path / "local"))
    local = tune(cfg, figures=False)

    def no_local_evaluation(*args: object, **kwargs: object) -> None:
        raise AssertionError("evaluated in the driver process, not on the cluster")

    # the workers import their own tuning.objective; the driver must not evaluate
    monkeypatch.setattr(tuning.objective, "evaluate", no_local_evaluation)
    remote = tune(dataclasses.replace(cfg, out=str(tmp_path / "dask"),
                                      dask_scheduler=dask_cluster), figures=False)
    assert remote.n_evaluations == local.n_evaluations == 24
    assert [r.cost for r in remote.history] == [r.cost for r in local.history]
    for a, b in zip(remote.history, local.history, strict=True):
        np.testing.assert_array_equal(a.z, b.z)
        assert a.parts == b.parts and a.failed == b.failed
    assert remote.best == local.best
    assert (tmp_path / "dask" / "history.csv").read_text() == \
        (tmp_path / "local" / "history.csv").read_text()
