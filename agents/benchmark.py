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
User errors exit with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from agents.benchmark_plan import TASKS, AgentPlan, get_plan
from agents.benchmark_records import AgentRun, FixedBaseline
from pneuma_gym import protocol
from pneuma_gym.controllers.gains import GainSet

FIXED_CONTROLLER, FIXED_LAYOUT = "cooperative", "shared"

#: the program name of the command line (in its usage and its error lines)
PROG = "python -m agents.benchmark"


class StaleRunError(ValueError):
    """A finished run of the benchmark folder was made with other settings than the
    plan's."""


def _fixed_paths(plan: AgentPlan, out: Path, fixed_from: Path | None,
                 progress: bool) -> list[Path]:
    """``best_gains.json`` of every fixed-gain seed: reused, or tuned now (resumable)."""
    if fixed_from is not None:
        paths = [fixed_from / f"cmaes-s{s}" / "best_gains.json" for s in plan.fixed.seeds]
        missing = [str(p) for p in paths if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"--fixed-from {fixed_from}: no {missing[0]} "
                                    "(expected cmaes-s<seed>/best_gains.json per seed)")
        return paths
    from tuning.config import TuneConfig
    from tuning.run import tune

    paths = []
    for s in plan.fixed.seeds:
        run_dir = out / "fixed" / f"cmaes-s{s}"
        path = run_dir / "best_gains.json"
        if not path.is_file() or not (run_dir / "done").is_file():
            cfg = TuneConfig(controller=FIXED_CONTROLLER, layout=FIXED_LAYOUT,
                             suite=plan.train_suite, optimizer="cmaes",
                             budget=plan.fixed.budget, seed=s, out=str(run_dir),
                             progress=progress)
            tune(cfg, figures=False)
            (run_dir / "done").write_text("")
        paths.append(path)
    return paths


def fixed_baseline(plan: AgentPlan, out: Path, fixed_from: Path | None = None,
                   progress: bool = True) -> FixedBaseline:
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
    """
    paths = _fixed_paths(plan, out, fixed_from, progress)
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
    return FixedBaseline(gains, val, test, selected, paths[selected], hand)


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


def train_and_score(plan: AgentPlan, task: str, algo: str, seed: int, out: Path,
                    base_gains: Path, progress: bool = True) -> AgentRun:
    """Train one agent (or resume it, or read back its scores) and score it on the test
    suite with its best validation checkpoint.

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
    from agents.evaluate import evaluate_run
    from agents.train import CONFIG, TrainSpec, complete_checkpoints, train

    run_dir = _run_dir(out, task, algo, seed)
    scores = run_dir / "test_scores.json"
    budget = plan.timesteps[(task, algo)]
    if scores.is_file():
        data = json.loads(scores.read_text())
        if data.get("plan_timesteps", budget) != budget:
            raise StaleRunError(
                f"{run_dir} was trained for {data['plan_timesteps']} steps, the plan asks "
                f"{budget}: delete the folder to train it again, or choose another --out")
        return AgentRun(task, algo, seed, run_dir, np.array(data["test_j"]),
                        data["timesteps"], data["wall_s"], read_curve(run_dir))
    t = TASKS[task]
    spec = TrainSpec(env_id=t.env_id, algo=algo, seed=seed,
                     timesteps=budget,
                     env_kwargs={**t.env_kwargs, "suite": plan.train_suite,
                                 "base_gains": str(base_gains)},
                     hyperparams=plan.overrides(task, algo),
                     eval_suite=plan.val_suite, eval_freq=plan.eval_freq(task, algo),
                     checkpoint_freq=plan.eval_freq(task, algo), out=run_dir,
                     progress=progress)
    t0 = time.perf_counter()
    resume = bool(complete_checkpoints(run_dir / "checkpoints")) or (
        run_dir / "result.json").is_file()
    if not resume and (run_dir / CONFIG).is_file():
        shutil.rmtree(run_dir)  # killed before its first checkpoint: nothing to keep
    result = train(spec, resume=resume)
    wall = result.wall_s
    test_j = evaluate_run(run_dir, suite=plan.test_suite, which="best")
    scores.write_text(json.dumps({"test_j": test_j.tolist(), "timesteps": result.timesteps,
                                  "plan_timesteps": budget,
                                  "wall_s": wall, "score_s": time.perf_counter() - t0 - wall,
                                  "test_suite": plan.test_suite}, indent=1) + "\n")
    return AgentRun(task, algo, seed, run_dir, test_j, result.timesteps, wall,
                    read_curve(run_dir))


def run_benchmark(plan: AgentPlan, out: Path, results: Path, fixed_from: Path | None = None,
                  progress: bool = True, command: str = "",
                  tuner_csv: Path | None = None) -> Path:
    """Run the whole plan and write the report; return the path of ``agents.md``.

    ``tuner_csv``: the tuner benchmark's CSV, whose cooperative rows join the combined
    table (skipped when absent).
    """
    from agents.benchmark_report import write_report

    t0 = time.perf_counter()
    fixed = fixed_baseline(plan, out, fixed_from, progress)
    print(f"fixed gains: CMA-ES seed {plan.fixed.seeds[fixed.selected]} selected on "
          f"{plan.val_suite} (val J {fixed.val_j.mean(axis=1)[fixed.selected]:.4f})",
          flush=True)
    runs = []
    for k, (task, algo, seed) in enumerate(plan.runs(), start=1):
        run = train_and_score(plan, task, algo, seed, out, fixed.path, progress)
        runs.append(run)
        ratio = float(np.mean(run.test_j / fixed.test_j[fixed.selected]))
        print(f"[{k}/{len(plan.runs())}] {task}/{algo}/s{seed}: {run.timesteps} steps, "
              f"{run.wall_s:.0f} s, test J / fixed {ratio:.3f} (mean over cases)",
              flush=True)
    return write_report(plan, fixed, runs, results, command=command,
                        wall_s=time.perf_counter() - t0, tuner_csv=tuner_csv)


def check_inputs(plan: AgentPlan, out: Path, results: Path, fixed_from: Path | None,
                 tuner_csv: Path | None) -> None:
    """What :func:`run_benchmark` reads and writes, checked before anything runs.

    Raises
    ------
    ValueError
        An ``out`` or ``results`` that cannot be a folder; a ``fixed_from`` without a
        ``cmaes-s<seed>/best_gains.json`` of cooperative/shared gains for every fixed
        seed of the plan; a ``tuner_csv`` that exists but is not a tuner benchmark CSV.
    """
    from agents.benchmark_report import tuner_rows
    from pneuma_gym.errors import ParameterError
    from pneuma_gym.toml_files import check_output_dir

    check_output_dir(out, "--out", ValueError)
    check_output_dir(results, "--results", ValueError)
    if fixed_from is not None:
        try:
            for path in _fixed_paths(plan, out, fixed_from, progress=False):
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
    p.add_argument("--suite", default="quick", help="plan: quick | full (default quick)")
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
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    try:
        plan = get_plan(args.suite)
        out = args.out or Path(f"runs/agents-bench-{plan.name}")
        results = args.results or out
        check_inputs(plan, out, results, args.fixed_from, args.tuner_csv)
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    command = "python -m agents.benchmark " + " ".join(
        sys.argv[1:] if argv is None else argv)
    try:
        path = run_benchmark(plan, out, results, args.fixed_from, not args.no_progress,
                             command, args.tuner_csv)
    except (FileNotFoundError, StaleRunError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
