"""Agents beside the tuners on the benchmark protocol.

    python -m agents.benchmark --suite full --out runs/agents-bench --results results

Trains every (task, algorithm, seed) of the plan (:mod:`agents.benchmark_plan`) on the
training suite, selects each training's checkpoint on the validation suite
(EvalCallback's best model), and reports it on the test suite, in the statistics of the
tuner benchmark (IQM over (seed, case) with stratified-bootstrap intervals; Agarwal et al.
2021), beside the strongest fixed-gain baseline: the CMA-ES-tuned gains every agent works
around. Writes ``agents.md``, ``agents.csv`` and the learning-curve figures to
``--results``.

Resumable: a finished training (its ``test_scores.json``) is read back, an interrupted one
resumes from its last checkpoint, the CMA-ES studies of the fixed gains resume from their
journals. ``--fixed-from DIR`` reuses the fixed-gain studies of a tuner benchmark
(``DIR/cmaes-s<seed>/best_gains.json``, e.g. ``runs/bench/runs/cooperative-shared``).

    python -m agents.benchmark --suite full --out /shared/agents-bench --dask-scheduler sched:8786

trains every (task, algorithm, seed) as a task on a Dask cluster (and evaluates the
CMA-ES batches of the fixed gains there, as ``pneuma-tune bench --dask-scheduler``), with
the results of a local run. The workers write the run folders themselves: ``--out`` (and
``--fixed-from``) must be on a file system every worker mounts at the same path. A worker
lost mid-training has its task run again on another worker, which resumes the run from its
last checkpoint. A cluster away for ``--dask-timeout`` s in total stops the run with one
line and status 1; the same command, with or without ``--dask-scheduler``, resumes it.
User errors exit with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.benchmark_plan import TASKS, AgentPlan, get_plan
from agents.benchmark_records import AgentRun, FixedBaseline
from pneuma_gym import protocol
from pneuma_gym.controllers.gains import GainSet
from tuning.config import ClusterError
from tuning.objective import DASK_TIMEOUT_S

if TYPE_CHECKING:
    from agents.train import TrainSpec

FIXED_CONTROLLER, FIXED_LAYOUT = "cooperative", "shared"

#: the program name of the command line (in its usage and its error lines)
PROG = "python -m agents.benchmark"


class StaleRunError(ValueError):
    """A finished run of the benchmark folder was made with other settings than the
    plan's."""


def _fixed_paths(plan: AgentPlan, out: Path, fixed_from: Path | None,
                 progress: bool, dask_scheduler: str = "",
                 dask_timeout: float = DASK_TIMEOUT_S, tune_missing: bool = True
                 ) -> list[Path]:
    """``best_gains.json`` of every fixed-gain study of the plan, in the order of
    :meth:`~agents.benchmark_plan.FixedPlan.studies`: reused (``fixed_from`` holds the
    studies on the training suite, ``cmaes-s<seed>``), or tuned now under ``out/fixed``
    (resumable; the studies' batches on ``dask_scheduler`` if given). With
    ``tune_missing`` False nothing is tuned: the paths of ``fixed_from`` are checked and
    the others returned as they will be."""
    from tuning.config import TuneConfig
    from tuning.run import tune

    studies = plan.fixed.studies(plan.train_suite)
    own = {f"cmaes-s{s}" for s in plan.fixed.seeds}
    paths = []
    for study in studies:
        if fixed_from is not None and study.folder in own:
            path = fixed_from / study.folder / "best_gains.json"
            if not path.is_file():
                raise FileNotFoundError(f"--fixed-from {fixed_from}: no {path} (expected "
                                        "cmaes-s<seed>/best_gains.json per seed)")
            paths.append(path)
            continue
        run_dir = out / "fixed" / study.folder
        path = run_dir / "best_gains.json"
        if tune_missing and (not path.is_file() or not (run_dir / "done").is_file()):
            cfg = TuneConfig(controller=FIXED_CONTROLLER, layout=FIXED_LAYOUT,
                             suite=study.suite, optimizer="cmaes",
                             budget=study.budget, seed=study.seed, out=str(run_dir),
                             progress=progress, dask_scheduler=dask_scheduler,
                             dask_timeout=dask_timeout)
            tune(cfg, figures=False)
            (run_dir / "done").write_text("")
        paths.append(path)
    return paths


def fixed_baseline(plan: AgentPlan, out: Path, fixed_from: Path | None = None,
                   progress: bool = True, dask_scheduler: str = "",
                   dask_timeout: float = DASK_TIMEOUT_S) -> FixedBaseline:
    """Tune (or reuse) the fixed gains, score them on validation and test, select one.

    Parameters
    ----------
    plan : AgentPlan
    out : Path
        Benchmark folder; the CMA-ES studies go to ``out/fixed``.
    fixed_from : Path, optional
        A folder of ``cmaes-s<seed>/best_gains.json`` to reuse instead of tuning.
    progress : bool
        Progress bars of the CMA-ES studies.
    dask_scheduler : str
        Evaluate the CMA-ES studies' batches on this Dask scheduler (as ``pneuma-tune
        bench``; the same results); empty: in this process.
    dask_timeout : float
        s each batch waits in total for the scheduler and a worker.
    """
    paths = _fixed_paths(plan, out, fixed_from, progress, dask_scheduler, dask_timeout)
    gains = tuple(GainSet.load(p) for p in paths)
    for g, p in zip(gains, paths, strict=True):
        if (g.controller, g.layout) != (FIXED_CONTROLLER, FIXED_LAYOUT):
            raise ValueError(f"{p} holds {g.controller}/{g.layout} gains; the agents work "
                             f"around {FIXED_CONTROLLER}/{FIXED_LAYOUT} gains")
    values = np.array([g.values for g in gains])
    val = protocol.evaluate_suite(FIXED_CONTROLLER, values, plan.val_suite).per_case
    test = protocol.evaluate_suite(FIXED_CONTROLLER, values, plan.test_suite).per_case
    from pneuma_gym.controllers.defaults import hand_tuned

    hand = protocol.evaluate_suite(FIXED_CONTROLLER, np.array(hand_tuned(FIXED_CONTROLLER)
                                                              .values)[None],
                                   plan.test_suite).per_case[0]
    selected = int(np.argmin(val.mean(axis=1)))
    labels = tuple(study.label for study in plan.fixed.studies(plan.train_suite))
    return FixedBaseline(gains, val, test, selected, paths[selected], hand, labels)


def _run_dir(out: Path, task: str, algo: str, seed: int) -> Path:
    return out / "agents" / f"{task}-{algo}-s{seed}"


def read_curve(run_dir: Path) -> np.ndarray:
    """(evaluations, 1 + cases) of a run's ``evaluations.csv``: the timesteps, then the
    validation J of every case."""
    from agents.train import read_evaluations

    rows = read_evaluations(run_dir)
    if not rows:
        return np.zeros((0, 1))
    cases = [k for k in rows[0] if k.startswith("j_")]
    return np.array([[r["timesteps"], *(r[c] for c in cases)] for r in rows])


@dataclass(frozen=True)
class TrainJob:
    """One training of the plan as plain, picklable data: everything :func:`run_job`
    needs to train and score it, in this process or on a Dask worker.

    Attributes
    ----------
    task, algo : str
    seed : int
    spec : TrainSpec
        The training (its ``out`` the run folder ``<out>/agents/<task>-<algo>-s<seed>``).
    budget : int
        The plan's env steps of the training (recorded in ``test_scores.json``).
    test_suite : str
        The suite the best checkpoint is scored on.
    """

    task: str
    algo: str
    seed: int
    spec: TrainSpec
    budget: int
    test_suite: str

    @property
    def name(self) -> str:
        """``<task>-<algo>-s<seed>``, the run folder's name."""
        return f"{self.task}-{self.algo}-s{self.seed}"

    @property
    def run_dir(self) -> Path:
        """The run folder."""
        return self.spec.run_dir


def make_job(plan: AgentPlan, task: str, algo: str, seed: int, out: Path, base_gains: Path,
             progress: bool = True) -> TrainJob:
    """The :class:`TrainJob` of (task, algo, seed) of ``plan`` in the benchmark folder
    ``out``, working around the fixed gains ``base_gains`` (a ``best_gains.json``)."""
    from agents.train import TrainSpec

    t = TASKS[task]
    budget = plan.timesteps[(task, algo)]
    spec = TrainSpec(env_id=t.env_id, algo=algo, seed=seed, timesteps=budget,
                     env_kwargs={**t.env_kwargs, **plan.env_kwargs.get(task, {}),
                                 "suite": plan.train_suite,
                                 "base_gains": str(base_gains)},
                     hyperparams=plan.overrides(task, algo),
                     eval_suite=plan.val_suite, eval_freq=plan.eval_freq(task, algo),
                     checkpoint_freq=plan.eval_freq(task, algo),
                     out=_run_dir(out, task, algo, seed), progress=progress)
    return TrainJob(task, algo, seed, spec, budget, plan.test_suite)


def finished_run(job: TrainJob) -> AgentRun | None:
    """The scored run of a finished training (its ``test_scores.json``), None if it is
    not finished.

    Raises
    ------
    StaleRunError
        The finished run was trained for another budget than the plan's.
    """
    scores = job.run_dir / "test_scores.json"
    if not scores.is_file():
        return None
    data = json.loads(scores.read_text())
    if data.get("plan_timesteps", job.budget) != job.budget:
        raise StaleRunError(
            f"{job.run_dir} was trained for {data['plan_timesteps']} steps, the plan asks "
            f"{job.budget}: delete the folder to train it again, or choose another --out")
    return AgentRun(job.task, job.algo, job.seed, job.run_dir, np.array(data["test_j"]),
                    data["timesteps"], data["wall_s"], read_curve(job.run_dir))


class UnsharedFolderError(FileNotFoundError):
    """A Dask worker does not see a file of the benchmark folder: the folder is not on a
    file system every worker mounts at the same path."""


def run_job(job: TrainJob) -> dict[str, Any]:
    """Train one job (or resume it from its last checkpoint), score its best validation
    checkpoint on the test suite and write ``test_scores.json``; the task a Dask worker
    runs, and what a local run calls.

    A run folder killed before its first checkpoint is started again from zero.

    Returns
    -------
    dict
        The contents of ``test_scores.json``, plus ``start_timesteps`` (the step the last
        session resumed from, 0 if it started from zero) and ``where`` (the Dask worker's
        address, or ``"local"``).

    Raises
    ------
    UnsharedFolderError
        On a worker that does not see the fixed gains' file of the benchmark folder.
    """
    from agents.evaluate import evaluate_run
    from agents.train import CONFIG, complete_checkpoints, train

    where = _worker_address()
    base_gains = Path(job.spec.env_kwargs["base_gains"])
    if where != "local" and not base_gains.is_file():
        raise UnsharedFolderError(
            f"the Dask worker {where} ({socket.gethostname()}) does not see {base_gains}: "
            "the benchmark folder (--out, and --fixed-from) must be on a file system every "
            "worker mounts at the same path")
    run_dir = job.run_dir
    t0 = time.perf_counter()
    resume = bool(complete_checkpoints(run_dir / "checkpoints")) or (
        run_dir / "result.json").is_file()
    if not resume and (run_dir / CONFIG).is_file():
        shutil.rmtree(run_dir)  # killed before its first checkpoint: nothing to keep
    result = train(job.spec, resume=resume)
    wall = result.wall_s
    test_j = evaluate_run(run_dir, suite=job.test_suite, which="best")
    data = {"test_j": test_j.tolist(), "timesteps": result.timesteps,
            "plan_timesteps": job.budget, "wall_s": wall,
            "score_s": time.perf_counter() - t0 - wall, "test_suite": job.test_suite}
    (run_dir / "test_scores.json").write_text(json.dumps(data, indent=1) + "\n")
    return {**data, "start_timesteps": result.start_timesteps, "where": where}


def _worker_address() -> str:
    """The address of the Dask worker running this code, ``"local"`` elsewhere."""
    if "distributed" not in sys.modules:
        return "local"
    from distributed import get_worker

    try:
        return str(get_worker().address)
    except ValueError:  # not in a worker
        return "local"


def _agent_run(job: TrainJob, data: dict[str, Any]) -> AgentRun:
    return AgentRun(job.task, job.algo, job.seed, job.run_dir, np.array(data["test_j"]),
                    data["timesteps"], data["wall_s"], read_curve(job.run_dir))


def train_and_score(plan: AgentPlan, task: str, algo: str, seed: int, out: Path,
                    base_gains: Path, progress: bool = True) -> AgentRun:
    """Train one agent (or resume it, or read back its scores) and score it on the test
    suite with its best validation checkpoint, in this process.

    Parameters
    ----------
    plan : AgentPlan
    task, algo : str
    seed : int
    out : Path
        Benchmark folder; the run goes to ``out/agents/<task>-<algo>-s<seed>``.
    base_gains : Path
        ``best_gains.json`` of the fixed gains the agent works around.
    progress : bool
        SB3's progress bar.
    """
    job = make_job(plan, task, algo, seed, out, base_gains, progress)
    return finished_run(job) or _agent_run(job, run_job(job))


def run_trainings(plan: AgentPlan, out: Path, fixed_from: Path | None = None,
                  progress: bool = True, dask_scheduler: str = "",
                  dask_timeout: float = DASK_TIMEOUT_S
                  ) -> tuple[FixedBaseline, list[AgentRun]]:
    """Tune (or read back) the fixed gains and train and score every (task, algo, seed)
    of the plan (each finished one read back, each interrupted one resumed).

    ``dask_scheduler``: train every unfinished (task, algo, seed) as a task on this Dask
    scheduler (:mod:`agents.benchmark_dask`; the run folders must be on a file system the
    workers share), and spread the batches of the fixed gains' CMA-ES studies over it as
    ``pneuma-tune bench`` does; the cluster may be away for ``dask_timeout`` s in total
    before :class:`~tuning.config.ClusterError`. Run folders record absolute paths (``out``
    and the fixed gains' file), so a run resumes alike locally and on a cluster.

    Returns
    -------
    fixed : FixedBaseline
    runs : list of AgentRun
        In the order of :meth:`~agents.benchmark_plan.AgentPlan.runs`.
    """
    out = out.absolute()
    fixed = fixed_baseline(plan, out, fixed_from, progress, dask_scheduler, dask_timeout)
    print(f"fixed gains: CMA-ES {fixed.selected_label} selected on "
          f"{plan.val_suite} (val J {fixed.val_j.mean(axis=1)[fixed.selected]:.4f})",
          flush=True)
    jobs = [make_job(plan, task, algo, seed, out, fixed.path.absolute(),
                     progress and not dask_scheduler) for task, algo, seed in plan.runs()]
    runs: dict[str, AgentRun] = {}

    def report(job: TrainJob, run: AgentRun, how: str) -> None:
        runs[job.name] = run
        ratio = float(np.mean(run.test_j / fixed.test_j[fixed.selected]))
        print(f"[{len(runs)}/{len(jobs)}] {job.task}/{job.algo}/s{job.seed}: "
              f"{run.timesteps} steps, {run.wall_s:.0f} s, test J / fixed {ratio:.3f} "
              f"(mean over cases){how}", flush=True)

    todo = []
    for job in jobs:  # every finished run checked before anything trains
        done = finished_run(job)
        if done is None:
            todo.append(job)
        else:
            report(job, done, ", finished before: read back")

    def trained(job: TrainJob, data: dict[str, Any]) -> None:
        how = (f", resumed from step {data['start_timesteps']}"
               if data["start_timesteps"] else "")
        how += f", on the Dask worker {data['where']}" if data["where"] != "local" else ""
        report(job, _agent_run(job, data), how)

    if dask_scheduler and todo:
        from agents.benchmark_dask import DaskTrainings

        with DaskTrainings(dask_scheduler, dask_timeout) as cluster:
            cluster.run(todo, run_job, trained)
    else:
        for job in todo:
            trained(job, run_job(job))
    return fixed, [runs[job.name] for job in jobs]


def run_benchmark(plan: AgentPlan, out: Path, results: Path, fixed_from: Path | None = None,
                  progress: bool = True, command: str = "",
                  tuner_csv: Path | None = None, dask_scheduler: str = "",
                  dask_timeout: float = DASK_TIMEOUT_S) -> Path:
    """Run the whole plan (:func:`run_trainings`) and write the report; return the path
    of ``agents.md``.

    ``tuner_csv``: the tuner benchmark's CSV, whose cooperative rows join the combined
    table (skipped when absent).
    """
    from agents.benchmark_report import write_report

    t0 = time.perf_counter()
    fixed, runs = run_trainings(plan, out, fixed_from, progress, dask_scheduler,
                                dask_timeout)
    return write_report(plan, fixed, runs, results, command=command,
                        wall_s=time.perf_counter() - t0, tuner_csv=tuner_csv)


def check_dask_options(dask_scheduler: str, dask_timeout: float) -> None:
    """``--dask-scheduler`` (empty: none) and ``--dask-timeout`` of a command line.

    Raises
    ------
    ValueError
        An address that is not ``[scheme://]host:port``, a timeout below 1 s or not finite.
    """
    from tuning.config import check_dask_address

    if dask_scheduler:
        check_dask_address(dask_scheduler)
    if not math.isfinite(dask_timeout) or dask_timeout < 1:
        raise ValueError(f"--dask-timeout must be a number of seconds >= 1, got "
                         f"{dask_timeout:g}")


def check_inputs(plan: AgentPlan, out: Path, results: Path, fixed_from: Path | None,
                 tuner_csv: Path | None, dask_scheduler: str = "",
                 dask_timeout: float = DASK_TIMEOUT_S) -> None:
    """What :func:`run_benchmark` reads and writes, checked before anything runs.

    Raises
    ------
    ValueError
        An ``out`` or ``results`` that cannot be a folder; a ``fixed_from`` without a
        ``cmaes-s<seed>/best_gains.json`` of cooperative/shared gains for every fixed
        seed of the plan; a ``tuner_csv`` that exists but is not a tuner benchmark CSV;
        a ``dask_scheduler`` that is not ``[scheme://]host:port``; a ``dask_timeout``
        below 1 s or not finite.
    """
    from agents.benchmark_report import tuner_rows
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.toml_files import check_output_dir

    check_dask_options(dask_scheduler, dask_timeout)
    check_output_dir(out, "--out", ValueError)
    check_output_dir(results, "--results", ValueError)
    if fixed_from is not None:
        try:
            own = len(plan.fixed.seeds)
            for path in _fixed_paths(plan, out, fixed_from, progress=False,
                                     tune_missing=False)[:own]:
                g = GainSet.load(path)
                if (g.controller, g.layout) != (FIXED_CONTROLLER, FIXED_LAYOUT):
                    raise ValueError(f"{path} holds {g.controller}/{g.layout} gains; the "
                                     f"agents work around {FIXED_CONTROLLER}/{FIXED_LAYOUT}")
        except (FileNotFoundError, ParameterError) as exc:
            raise ValueError(str(exc)) from None
    if tuner_csv is not None and (tuner_csv.exists() or "\x00" in str(tuner_csv)):
        tuner_rows(tuner_csv, plan.test_suite)


def main(argv: list[str] | None = None) -> int:
    """The command line of ``python -m agents.benchmark``; returns the exit status."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", default="quick",
                   help="plan: quick | full | proc | proc-quick (default quick; proc: "
                        "trained on the procedural train-proc-v0)")
    p.add_argument("--out", type=Path, default=None,
                   help="benchmark folder (default runs/agents-bench-<suite>)")
    p.add_argument("--results", type=Path, default=None,
                   help="where agents.md, agents.csv and figures go (default: --out)")
    p.add_argument("--fixed-from", type=Path, default=None,
                   help="reuse the CMA-ES studies of a tuner benchmark, e.g. "
                        "runs/bench/runs/cooperative-shared")
    p.add_argument("--tuner-csv", type=Path, default=Path("results/benchmark.csv"),
                   help="the tuner benchmark's CSV for the combined table (default "
                        "results/benchmark.csv; skipped if absent)")
    p.add_argument("--dask-scheduler", default="",
                   help="train every (task, algorithm, seed) as a task on this Dask "
                        "scheduler ([tcp://]host:port), and evaluate the fixed gains' "
                        "CMA-ES batches there; the run folders must be on a file system "
                        "every worker mounts at the same path; results identical to a "
                        "local run (default: none, train here)")
    p.add_argument("--dask-timeout", type=float, default=DASK_TIMEOUT_S,
                   help="s the run waits in total for the Dask scheduler and a worker to "
                        "(re)appear before it stops (resumable) (default "
                        f"{DASK_TIMEOUT_S:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    from agents.train import TrainError

    try:
        plan = get_plan(args.suite)
        out = args.out or Path(f"runs/agents-bench-{plan.name}")
        results = args.results or out
        check_inputs(plan, out, results, args.fixed_from, args.tuner_csv,
                     args.dask_scheduler, args.dask_timeout)
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    command = "python -m agents.benchmark " + " ".join(
        sys.argv[1:] if argv is None else argv)
    try:
        path = run_benchmark(plan, out, results, args.fixed_from, not args.no_progress,
                             command, args.tuner_csv, args.dask_scheduler,
                             args.dask_timeout)
    except (FileNotFoundError, StaleRunError, TrainError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"{PROG}: error: {exc}; the finished trainings and the checkpoints of the "
              "unfinished ones are kept in the run folders: run the same command again "
              "(with or without --dask-scheduler) to resume", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
