"""``python -m agents.benchmark --dask-scheduler`` on a loopback ``LocalCluster``: the same
results as a local run, a worker killed mid-training whose task resumes from its
checkpoint on another worker, a scheduler that stays away (one line, status 1, the run
resumable with or without a scheduler), and a worker that does not share the benchmark
folder (named at once).

The plans are the quick plan cut down (the ``scheduling`` task only, PPO, 2048 steps in
two rollouts of 16 x 64) and the fixed gains are given (``--fixed-from``), so that no
CMA-ES study runs: the tuner studies on Dask are tested in test_tuning_distributed.py.
"""

from __future__ import annotations

import agents  # first: sets OMP_WAIT_POLICY before torch loads

# isort: split
import contextlib
import csv
import dataclasses
import io
import json
import os
import re
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import MappingProxyType

import pytest

import agents.train
from agents import benchmark
from agents.benchmark_dask import KEY_PREFIX
from agents.benchmark_plan import PLANS
from agents.train import complete_checkpoints
from pneuma_gym.controllers.gains import GainSet
from reliability.dask_faults import free_port, process_cluster

TINY = dataclasses.replace(PLANS["quick"], name="tiny", tasks=("scheduling",))
#: one training with four checkpoints (every 1024 steps): room to kill it after the first
KILL = dataclasses.replace(TINY, name="tiny-kill", seeds=(0,), evaluations=4,
                           timesteps=MappingProxyType({("scheduling", "ppo"): 4096}))


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """Two single-threaded worker processes (nannies restart a killed one) on 127.0.0.1."""
    from distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                     dashboard_address=None)
    try:
        yield c.scheduler_address
    finally:
        c.close()


def _fixed_from(folder: Path) -> Path:
    """A tuner benchmark's ``cooperative-shared`` folder with given gains per seed."""
    src = folder / "cooperative-shared"
    for s in TINY.fixed.seeds:
        (src / f"cmaes-s{s}").mkdir(parents=True)
        GainSet("cooperative", "shared", (150.0 + 10 * s, 30.0, 250.0, 20.0)).save(
            src / f"cmaes-s{s}" / "best_gains.json")
    return src


def _argv(plan_name: str, out: Path, src: Path, *extra: str) -> list[str]:
    return ["--suite", plan_name, "--out", str(out), "--fixed-from", str(src),
            "--no-progress", "--tuner-csv", str(out / "none.csv"), *extra]


def _run_files(out: Path, plan: benchmark.AgentPlan) -> dict[str, object]:
    """What must not depend on where the trainings ran: the report's CSV, and per run
    its test J, step count, best checkpoint and every evaluation (all but wall times)."""
    with (out / "agents.csv").open() as f:
        table = [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]
    files: dict[str, object] = {"agents.csv": table}
    for task, algo, seed in plan.runs():
        run = out / "agents" / f"{task}-{algo}-s{seed}"
        scores = json.loads((run / "test_scores.json").read_text())
        best = json.loads((run / "best.json").read_text())
        with (run / "evaluations.csv").open() as f:
            evals = [{k: v for k, v in row.items() if k != "wall_s"}
                     for row in csv.DictReader(f)]
        files[run.name] = {"test_j": scores["test_j"], "timesteps": scores["timesteps"],
                           "best": (best["val_j"], best["timesteps"]), "evals": evals}
    return files


@dataclasses.dataclass
class Pair:
    local_out: Path
    dask_out: Path
    src: Path
    local: dict[str, object]
    dask: dict[str, object]
    dask_stdout: str


@pytest.fixture(scope="module")
def pair(cluster: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Pair]:
    """The tiny plan run locally, then on the cluster with training forbidden here."""
    folder = tmp_path_factory.mktemp("agents-dask")
    src = _fixed_from(folder)
    mp = pytest.MonkeyPatch()
    mp.setitem(PLANS, TINY.name, TINY)
    try:
        assert benchmark.main(_argv(TINY.name, folder / "local", src)) == 0
        local = _run_files(folder / "local", TINY)

        def no_local_training(*args: object, **kwargs: object) -> None:
            raise AssertionError("trained in the driver process, not on the cluster")

        # the workers import their own agents.train; the driver must not train
        mp.setattr(agents.train, "train", no_local_training)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = benchmark.main(_argv(TINY.name, folder / "dask", src,
                                      "--dask-scheduler", cluster))
        assert rc == 0, buf.getvalue()
        dask = _run_files(folder / "dask", TINY)
    finally:
        mp.undo()
    yield Pair(folder / "local", folder / "dask", src, local, dask, buf.getvalue())


@pytest.mark.slow
def test_trainings_on_the_cluster_give_the_local_results(pair: Pair) -> None:
    assert pair.dask == pair.local
    runs = [line for line in pair.dask_stdout.splitlines() if line.startswith("[")]
    assert len(runs) == len(TINY.runs())
    assert all(", on the Dask worker tcp://127.0.0.1:" in line for line in runs), runs


def _kill_after_first_checkpoint(run_dir: Path, address: str, stop: threading.Event,
                                 killed: dict[str, object]) -> None:
    """SIGKILL the worker process training ``run_dir`` once its first checkpoint is
    complete and while it has not finished: the worker is SIGSTOPped, checked (its task
    still on it, no ``result.json``), then killed; otherwise resumed and tried again."""
    from distributed import Client

    with Client(address, set_as_default=False) as monitor:
        while not stop.is_set():
            steps = complete_checkpoints(run_dir / "checkpoints")
            busy = [w for w, keys in monitor.processing().items()
                    if any(str(k).startswith(KEY_PREFIX) for k in keys)]
            if not steps or not busy:
                time.sleep(0.01)
                continue
            pid = monitor.run(os.getpid, workers=busy[:1])[busy[0]]
            os.kill(pid, signal.SIGSTOP)
            steps = complete_checkpoints(run_dir / "checkpoints")
            if monitor.processing().get(busy[0]) and not (run_dir / "result.json").exists():
                os.kill(pid, signal.SIGKILL)
                killed.update(worker=busy[0], pid=pid, step=steps[0])
                return
            os.kill(pid, signal.SIGCONT)
            time.sleep(0.01)


@pytest.mark.slow
def test_a_killed_worker_s_training_resumes_from_its_checkpoint_on_another(
        cluster: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(PLANS, KILL.name, KILL)
    out = tmp_path / "out"
    run_dir = out / "agents" / "scheduling-ppo-s0"
    killed: dict[str, object] = {}
    stop = threading.Event()
    killer = threading.Thread(target=_kill_after_first_checkpoint,
                              args=(run_dir, cluster, stop, killed))
    killer.start()
    try:
        rc = benchmark.main(_argv(KILL.name, out, _fixed_from(tmp_path),
                                  "--dask-scheduler", cluster))
    finally:
        stop.set()
        killer.join(timeout=60)
    stdout = capsys.readouterr().out
    assert rc == 0, stdout
    assert killed, "the worker was never killed mid-training"
    result = json.loads((run_dir / "result.json").read_text())
    assert killed["step"] >= 1024
    assert result["start_timesteps"] == killed["step"]  # resumed from it, not from zero
    assert result["timesteps"] == 4096
    line = next(x for x in stdout.splitlines() if x.startswith("[1/1]"))
    assert f"resumed from step {killed['step']}, on the Dask worker " in line
    assert not line.endswith(str(killed["worker"]))  # another worker ran it
    # the evaluations before the checkpoint are kept, the rest trained again: one each
    with (run_dir / "evaluations.csv").open() as f:
        steps = [int(row["timesteps"]) for row in csv.DictReader(f)]
    assert steps == [1024, 2048, 3072, 4096]


@pytest.mark.slow
def test_a_scheduler_that_stays_away_stops_the_run_resumably(
        pair: Pair, cluster: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Seed 0 finished, seed 1 killed after its last checkpoint: nothing at the address
    stops the run with one line and status 1 (nothing changed); the same command on the
    cluster finishes seed 1 and reads seed 0 back; so would a local run."""
    monkeypatch.setitem(PLANS, TINY.name, TINY)
    out = pair.local_out
    kept = out / "agents" / "scheduling-ppo-s0" / "test_scores.json"
    before = kept.read_text(), kept.stat().st_mtime_ns
    run_dir = out / "agents" / "scheduling-ppo-s1"
    for name in ("test_scores.json", "result.json", "model.zip", "vecnormalize.pkl"):
        (run_dir / name).unlink()
    capsys.readouterr()
    address = f"127.0.0.1:{free_port()}"
    argv = _argv(TINY.name, out, pair.src, "--dask-timeout", "1")
    assert benchmark.main([*argv, "--dask-scheduler", address]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"python -m agents.benchmark: error: no Dask scheduler answered "
                          f"at '{address}' for 1 s (--dask-timeout)")
    assert "run the same command again" in err
    assert not (run_dir / "result.json").exists()
    assert benchmark.main([*argv, "--dask-scheduler", cluster]) == 0
    stdout = capsys.readouterr().out
    assert "s0: " in stdout and ", finished before: read back" in stdout
    assert (kept.read_text(), kept.stat().st_mtime_ns) == before
    assert json.loads((run_dir / "result.json").read_text())["start_timesteps"] == 2048
    assert _run_files(out, TINY) == pair.local  # and the same numbers as before


@pytest.mark.slow
def test_a_scheduler_lost_mid_run_stops_it_resumably(
        pair: Pair, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A scheduler (own processes, one worker) SIGKILLed for good once the first training
    is back, its worker SIGSTOPped first so that nothing more comes back: the run stops
    after --dask-timeout with one line and status 1; a local run of the same command
    reads the first training back and finishes the second."""
    monkeypatch.setitem(PLANS, TINY.name, TINY)
    out = tmp_path / "out"
    first = out / "agents" / "scheduling-ppo-s0" / "test_scores.json"
    second = out / "agents" / "scheduling-ppo-s1"
    status: dict[str, int] = {}
    (tmp_path / "logs").mkdir()
    with process_cluster(tmp_path / "logs", n_workers=1) as cluster:
        argv = _argv(TINY.name, out, pair.src)
        remote = [*argv, "--dask-scheduler", cluster.address, "--dask-timeout", "3"]
        thread = threading.Thread(target=lambda: status.update(rc=benchmark.main(remote)))
        thread.start()
        try:
            while not first.exists() and thread.is_alive():
                time.sleep(0.01)
            for pid in cluster.pids().values():
                os.kill(pid, signal.SIGSTOP)
            cluster.kill_scheduler()
        finally:
            thread.join(timeout=600)
    assert status == {"rc": 1}
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"python -m agents.benchmark: error: no Dask scheduler answered "
                          f"at '{cluster.address}' for 3 s (--dask-timeout)")
    assert not (second / "test_scores.json").exists()
    kept = first.read_text(), first.stat().st_mtime_ns
    assert benchmark.main(argv) == 0
    stdout = capsys.readouterr().out
    assert "s0: " in stdout and ", finished before: read back" in stdout
    assert (first.read_text(), first.stat().st_mtime_ns) == kept
    assert (second / "test_scores.json").is_file()
    # the first training ran undisturbed on the cluster: the local run's numbers
    assert _run_files(out, TINY)[first.parent.name] == pair.local[first.parent.name]


@pytest.mark.slow
def test_a_worker_that_does_not_see_the_benchmark_folder_is_named(
        cluster: str, tmp_path: Path) -> None:
    """The run folders must be on a file system the workers share: a worker without the
    fixed gains' file raises at once (not retried), naming the worker and the file."""
    from agents.benchmark_dask import DaskTrainings

    missing = tmp_path / "elsewhere" / "best_gains.json"
    job = benchmark.make_job(TINY, "scheduling", "ppo", 0, tmp_path / "out", missing,
                             progress=False)
    with DaskTrainings(cluster, 60.0) as trainings, pytest.raises(
            benchmark.UnsharedFolderError,
            match=r"the Dask worker tcp://127\.0\.0\.1:\d+ \(.+\) does not see "
                  + re.escape(str(missing))) as info:
        trainings.run([job], benchmark.run_job, lambda job, data: None)
    assert "mounts at the same path" in str(info.value)
    assert not (tmp_path / "out").exists()  # nothing trained


def test_bad_dask_options_are_one_line_errors_with_status_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    for extra, message in ((["--dask-scheduler", "127.0.0.1"], "--dask-scheduler "
                            "'127.0.0.1': expected [scheme://]host:port"),
                           (["--dask-timeout", "0.5"], "--dask-timeout must be a number "
                            "of seconds >= 1, got 0.5"),
                           (["--dask-timeout", "nan"], "--dask-timeout must be")):
        assert benchmark.main(["--suite", "quick", "--out", str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("python -m agents.benchmark: error: ") and message in err
        assert err.count("\n") == 1
    assert not out.exists()
