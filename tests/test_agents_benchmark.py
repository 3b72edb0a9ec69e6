"""``python -m agents.benchmark --suite quick``: fixed-gain baseline, trainings, test
scores, report, CSV and figure; resuming reuses finished trainings and continues an
interrupted one; user errors exit with status 2."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads)

# isort: split
import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents import benchmark, benchmark_report
from agents.benchmark_plan import PLANS, TASKS, get_plan
from pneuma_gym import protocol
from pneuma_gym.controllers.gains import GainSet

QUICK = PLANS["quick"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, Path]:
    out = tmp_path_factory.mktemp("agents-bench")
    results = out / "results"
    assert benchmark.main(["--suite", "quick", "--out", str(out), "--results", str(results),
                           "--no-progress", "--tuner-csv", str(out / "none.csv")]) == 0
    return out, results


@pytest.mark.slow
def test_quick_benchmark_scores_every_run_on_the_test_suite(quick_run) -> None:
    out, results = quick_run
    cases = protocol.get_suite(QUICK.test_suite).case_ids
    with (results / "agents.csv").open() as f:
        rows = list(csv.DictReader(f))
    n_runs = len(QUICK.runs())
    assert len(rows) == (len(QUICK.fixed.seeds) + n_runs) * len(cases)
    assert {(r["task"], r["algo"]) for r in rows} == {
        ("fixed", "cmaes"), *((t, a) for t in QUICK.tasks for a in QUICK.algos)}
    # the fixed gains: CMA-ES studies of the plan, the one with the lowest val J selected
    fixed = benchmark.fixed_baseline(QUICK, out, progress=False)
    assert fixed.val_j.mean(axis=1)[fixed.selected] == fixed.val_j.mean(axis=1).min()
    assert GainSet.load(fixed.path).controller == "cooperative"
    sel = [r for r in rows if r["task"] == "fixed"
           and int(r["seed"]) == QUICK.fixed.seeds[fixed.selected]]
    assert [float(r["test_j_over_fixed"]) for r in sel] == [1.0] * len(cases)
    # every run's test J is what agents.evaluate gives for its best checkpoint
    from agents.evaluate import evaluate_run

    task, algo, seed = QUICK.runs()[0]
    run_dir = out / "agents" / f"{task}-{algo}-s{seed}"
    got = [float(r["test_j"]) for r in rows if (r["task"], r["algo"], r["seed"]) ==
           (task, algo, str(seed))]
    np.testing.assert_allclose(got, evaluate_run(run_dir, QUICK.test_suite, "best"),
                               rtol=1e-5)
    # learning curves: QUICK.evaluations points per run, every val case
    curve = benchmark.read_curve(run_dir)
    assert curve.shape == (QUICK.evaluations,
                           1 + len(protocol.get_suite(QUICK.val_suite).case_ids))
    assert (results / "agents" / "learning_curves.png").stat().st_size > 10_000
    report = (results / "agents.md").read_text()
    for t in QUICK.tasks:
        assert f"| {t} | ppo | {len(QUICK.seeds)} |" in report
    assert "10 % target not met" in report or "10 % target met" in report
    assert "no tuner rows" in report


@pytest.mark.slow
def test_a_rerun_reuses_finished_runs_and_resumes_an_interrupted_one(quick_run) -> None:
    out, results = quick_run
    before = (results / "agents.csv").read_text()
    task, algo, seed = QUICK.runs()[-1]
    run_dir = out / "agents" / f"{task}-{algo}-s{seed}"
    (run_dir / "test_scores.json").unlink()
    (run_dir / "result.json").unlink()   # as if killed after its last checkpoint
    for path in (run_dir / "model.zip", run_dir / "vecnormalize.pkl"):
        path.unlink()
    assert benchmark.main(["--suite", "quick", "--out", str(out), "--results", str(results),
                           "--no-progress", "--tuner-csv", str(out / "none.csv")]) == 0
    assert json.loads((run_dir / "result.json").read_text())["start_timesteps"] > 0
    after = (results / "agents.csv").read_text()
    keep = [line for line in before.splitlines() if f"{task},{algo},{seed}," not in line]
    assert [line for line in after.splitlines() if f"{task},{algo},{seed}," not in line] == keep


def test_a_run_killed_before_its_first_checkpoint_starts_again(tmp_path) -> None:
    run_dir = tmp_path / "agents" / "scheduling-ppo-s0"
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text("{}")
    fixed = tmp_path / "g.json"
    GainSet("cooperative", "shared", (150.0, 30.0, 250.0, 20.0)).save(fixed)
    plan = QUICK
    run = benchmark.train_and_score(plan, "scheduling", "ppo", 0, tmp_path, fixed,
                                    progress=False)
    assert run.test_j.shape == (len(protocol.get_suite(plan.test_suite)),)
    assert json.loads((run_dir / "config.json").read_text())["spec"]["seed"] == 0


def test_report_statistics_and_target_verdict() -> None:
    j = np.array([[0.8, 0.9, 1.0], [0.85, 0.88, 0.95]])
    row = {"improvement": (0.12, 0.05, 0.2)}
    assert benchmark_report.target_verdict(row).startswith("10 % target met: improvement 12.0 %")
    row = {"improvement": (0.12, -0.01, 0.2)}
    assert benchmark_report.target_verdict(row).startswith("10 % target not met")
    row = {"improvement": (0.09, 0.05, 0.12)}  # the tuner's 8 %, not the agents' 10 %
    assert benchmark_report.target_verdict(row, PLANS["proc"].target("tuning")).startswith(
        "8 % target met")
    assert benchmark_report.target_verdict(row, PLANS["proc"].target("residual")).startswith(
        "10 % target not met")
    mid, lo, hi = benchmark_report.ci(j)
    assert lo <= mid <= hi


def test_plans_cover_every_task_and_name_errors(capsys) -> None:
    assert set(PLANS["full"].tasks) == set(TASKS)
    assert len(PLANS["full"].seeds) >= 5
    assert set(PLANS["full"].algos) == {"ppo", "sac", "td3"}
    for plan in PLANS.values():
        for task, algo, _ in plan.runs():
            assert plan.timesteps[(task, algo)] >= plan.evaluations
    with pytest.raises(ValueError, match="unknown benchmark suite 'fast'"):
        get_plan("fast")
    assert benchmark.main(["--suite", "fast"]) == 2
    assert "unknown benchmark suite 'fast'" in capsys.readouterr().err


def test_fixed_from_reuses_a_tuner_benchmark_and_names_a_missing_file(tmp_path,
                                                                      capsys) -> None:
    src = tmp_path / "cooperative-shared"
    for s in QUICK.fixed.seeds:
        (src / f"cmaes-s{s}").mkdir(parents=True)
        GainSet("cooperative", "shared", (150.0 + s, 30.0, 250.0, 20.0)).save(
            src / f"cmaes-s{s}" / "best_gains.json")
    fixed = benchmark.fixed_baseline(QUICK, tmp_path / "out", src, progress=False)
    assert fixed.test_j.shape == (len(QUICK.fixed.seeds),
                                  len(protocol.get_suite(QUICK.test_suite)))
    assert not (tmp_path / "out" / "fixed").exists()
    shutil.rmtree(src / "cmaes-s1")
    assert benchmark.main(["--suite", "quick", "--out", str(tmp_path / "o"),
                           "--fixed-from", str(src)]) == 2
    assert "cmaes-s1/best_gains.json" in capsys.readouterr().err


@pytest.mark.slow
def test_a_finished_run_of_another_budget_is_refused_not_reused(quick_run, capsys) -> None:
    out, results = quick_run
    task, algo, seed = QUICK.runs()[0]
    path = out / "agents" / f"{task}-{algo}-s{seed}" / "test_scores.json"
    saved = path.read_text()
    path.write_text(json.dumps({**json.loads(saved), "plan_timesteps": 1}))
    try:
        assert benchmark.main(["--suite", "quick", "--out", str(out), "--results",
                               str(results), "--no-progress"]) == 2
        assert "was trained for 1 steps, the plan asks" in capsys.readouterr().err
    finally:
        path.write_text(saved)
