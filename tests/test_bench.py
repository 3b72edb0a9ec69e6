"""``pneuma-tune bench``: plans, the budget read-off, the quick benchmark end to end."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pneuma_gym.params import preset
from tuning.bench import RunKey, run_bench, run_keys, total_evaluations
from tuning.bench_plan import PLANS, VALVE_AREA_SCATTER, get_plan, scattered_plant
from tuning.bench_report import write_report
from tuning.config import OPTIMIZERS, ConfigError, TuneConfig
from tuning.run import tune


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", OPTIMIZERS)
def test_smaller_budgets_are_prefixes_of_the_largest(tmp_path: Path, optimizer: str) -> None:
    """What makes reading budgets off one run exact: a run with budget b evaluates exactly
    the first b points of a run with a larger budget."""
    def run(budget: int) -> list:
        cfg = TuneConfig(controller="pid", suite="train-v0-quick", optimizer=optimizer,
                         budget=budget, batch=4, seed=3, progress=False,
                         out=str(tmp_path / f"b{budget}"))
        return sorted(tune(cfg, figures=False).history, key=lambda r: r.number)

    short, long = run(10), run(22)
    assert len(short) == 10 and len(long) == 22
    for a, b in zip(short, long[:10], strict=True):
        assert np.array_equal(a.z, b.z) and a.cost == b.cost


def test_plans_and_their_studies() -> None:
    full = get_plan("full")
    assert full.budgets == (100, 300, 1000) and len(full.seeds) >= 5
    assert set(full.optimizers) == set(OPTIMIZERS)
    assert {"cmaes", "tpe"} <= set(full.per_loop)
    keys = run_keys(full)
    assert len(keys) == len(set(keys)) == 2 * 5 * (len(OPTIMIZERS) + 2)
    assert RunKey("cooperative", "per-loop", "tpe", 4) in keys
    assert total_evaluations(full) == len(keys) * 1000 + 5 * 2 * 3 * 300
    with pytest.raises(ConfigError, match="did you mean 'quick'"):
        get_plan("quik")


def test_scattered_plant_scales_the_branch_differences() -> None:
    base = preset("paper-rig")
    same = scattered_plant(base, 0.0)
    assert len({b for b in same.branches}) == 1  # identical branches
    one, two = scattered_plant(base, 1.0), scattered_plant(base, 2.0)
    for b0, b1, b2, area in zip(base.branches, one.branches, two.branches,
                                VALVE_AREA_SCATTER, strict=True):
        assert b1.friction_scale == b0.friction_scale
        assert b1.null_offset == b0.null_offset and b2.null_offset == 2 * b0.null_offset
        assert b2.dead_volume_scale == pytest.approx(b0.dead_volume_scale ** 2)
        assert b1.valve_area_scale == pytest.approx(area)
        assert b2.payload == b0.payload
    with pytest.raises(ConfigError, match="scatter level"):
        scattered_plant(base, -1.0)


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    out = tmp_path_factory.mktemp("bench")
    plan = PLANS["quick"]
    res = run_bench(plan, out / "runs")
    path = write_report(res, out / "results", "pneuma-tune bench --suite quick")
    return plan, res, path, out


@pytest.mark.slow
def test_quick_benchmark_tables_have_their_structure(quick: tuple) -> None:
    plan, res, path, _ = quick
    text = path.read_text()
    for heading in ("## Headline", "## 1. Tuners: pid", "## 1. Tuners: cooperative",
                    "## 2. Controllers by scenario family", "## 3. Heterogeneity sweep",
                    "## 4. Generalisation"):
        assert heading in text, heading
    rows_per_controller = 1 + len(plan.budgets) * (len(plan.optimizers) + len(plan.per_loop))
    for controller in plan.controllers:
        section = text.split(f"## 1. Tuners: {controller}")[1].split("##")[0]
        table = [ln for ln in section.splitlines() if ln.startswith("| ")]
        assert len(table) == 1 + rows_per_controller, controller
    for name in ("profiles.png", "convergence.png", "heterogeneity.png"):
        assert (path.parent / "benchmark" / name).read_bytes()[:4] == b"\x89PNG"
    with (path.parent / "benchmark.csv").open() as f:
        rows = list(csv.DictReader(f))
    n_cases = len(res.tests[("pid", "shared")].case_ids)
    tuned_rows = len(run_keys(plan)) * len(plan.budgets) * n_cases
    assert len(rows) == tuned_rows + len(plan.controllers) * n_cases
    # the CSV holds the numbers the tables are made of
    scores = res.tests[("cooperative", "shared")]
    row = next(r for r in rows if r["controller"] == "cooperative" and r["method"] == "de"
               and r["budget"] == str(plan.max_budget) and r["seed"] == str(plan.seeds[-1])
               and r["case"] == scores.case_ids[1])
    last = len(plan.seeds) - 1
    assert float(row["test_j"]) == pytest.approx(
        scores.tuned[("de", plan.max_budget)][last, 1], rel=1e-5)
    assert {p.level for p in res.sweep} == set(plan.scatter_levels)
    groups = {f.group for f in res.families}
    assert groups and groups <= {"heave", "single-cylinder", "differential"}


@pytest.mark.slow
def test_quick_benchmark_tuned_beats_hand_tuned_on_train(quick: tuple) -> None:
    plan, res, _, _ = quick
    for controller in plan.controllers:
        hand = res.tests[(controller, "shared")].hand_train
        best = [res.runs[RunKey(controller, "shared", "cmaes", s)].best_train[plan.max_budget]
                for s in plan.seeds]
        assert max(best) < hand, (controller, best, hand)
        # a budget never finds a worse best than a smaller one
        for s in plan.seeds:
            run = res.runs[RunKey(controller, "shared", "cmaes", s)]
            found = [run.best_train[b] for b in plan.budgets]
            assert found == sorted(found, reverse=True)


@pytest.mark.slow
def test_quick_benchmark_resumes_from_its_studies(quick: tuple) -> None:
    """A second run on the same folder evaluates nothing and gives the same numbers."""
    plan, res, _, out = quick
    calls: list[int] = []
    again = run_bench(plan, out / "runs", progress=calls.append)
    assert calls == []
    for key, run in res.runs.items():
        assert again.runs[key].best_train == run.best_train
    for k, scores in res.tests.items():
        for method, values in scores.tuned.items():
            assert np.array_equal(again.tests[k].tuned[method], values)
    assert [dataclasses.astuple(p) for p in again.sweep] == \
        [dataclasses.astuple(p) for p in res.sweep]


def test_cli_bench_rejects_a_bad_suite(capsys: pytest.CaptureFixture) -> None:
    from tuning.cli import main

    assert main(["bench", "--suite", "ful"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'full'" in err and "Traceback" not in err


@pytest.mark.slow
def test_bench_on_a_dask_cluster_gives_the_local_result(tmp_path: Path) -> None:
    """``--dask-scheduler`` spreads every study's batches over the workers; the numbers
    are those of a local run (a small plan: one controller, two optimisers)."""
    from distributed import LocalCluster

    plan = dataclasses.replace(PLANS["quick"], controllers=("pid",),
                               optimizers=("cmaes", "tpe"), per_loop=(), seeds=(0, 1),
                               budgets=(4, 8), scatter_levels=(1.0,))
    local = run_bench(plan, tmp_path / "local")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        remote = run_bench(plan, tmp_path / "dask", dask_scheduler=cluster.scheduler_address)
    for key, run in local.runs.items():
        other = remote.runs[key]
        assert [r.cost for r in other.history] == [r.cost for r in run.history]
        assert other.best_train == run.best_train
    assert np.array_equal(remote.tests[("pid", "shared")].tuned[("tpe", 8)],
                          local.tests[("pid", "shared")].tuned[("tpe", 8)])
    assert [p.tuned_cost for p in remote.sweep] == [p.tuned_cost for p in local.sweep]


@pytest.mark.slow
def test_report_names_studies_that_stopped_early(quick: tuple, tmp_path: Path) -> None:
    """Nelder-Mead stops by itself once its simplex has collapsed: the budgets read off
    such a study take its best so far, and the report says which studies stopped."""
    import types

    from tuning.bench import _tuned_run
    from tuning.bench_report import early_stops

    plan, res, _, _ = quick
    key = RunKey("pid", "shared", "nelder-mead", plan.seeds[0])
    full = res.runs[key]
    stopped = _tuned_run(key, types.SimpleNamespace(history=full.history[:10]), plan.budgets)
    assert stopped.n_evaluations == 10
    assert stopped.best_train[plan.max_budget] == min(r.cost for r in full.history[:10])
    runs = {**res.runs, key: stopped}
    short = dataclasses.replace(res, runs=runs)
    assert "nelder-mead (shared: 10 evaluations)" in early_stops(short, "pid")
    assert early_stops(short, "cooperative").startswith("Every study used")
    path = write_report(short, tmp_path, "pneuma-tune bench --suite quick")
    assert "stopped by themselves" in path.read_text()


@pytest.mark.slow  # two controllers, two tuners, two seeds, 8 evaluations of two 1 s cases
def test_bench_on_a_suite_file_tunes_and_reports_on_its_cases_in_sample(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    """``--suite my-suite.toml``: the plan of a suite file, tuned and reported on its own
    trajectories (the report says the J are in-sample), no sweep, and a suite file that
    cannot be read is one line, status 2, nothing written."""
    import tuning.bench_plan
    from tuning.bench_plan import USER_PLAN
    from tuning.cli import main

    (tmp_path / "legs.csv").write_text("t,x1,x2,x3\n0,0,0,0\n0.5,0.012,0.005,0\n1.0,0,0,0\n")
    (tmp_path / "step.toml").write_text('type = "named"\nscenario = "paper-heave"\n'
                                        "duration_s = 1.0\n")
    suite = tmp_path / "my-suite.toml"
    assert main(["suite", "new", "--scenarios", str(tmp_path / "legs.csv"),
                 str(tmp_path / "step.toml"), "--plant", "paper-rig", "--out",
                 str(suite)]) == 0
    plan = tuning.bench_plan.get_plan(str(suite))
    assert (plan.name, plan.train, plan.test) == ("my-suite", str(suite), str(suite))
    assert plan.scatter_levels == () and len(plan.seeds) == 5
    monkeypatch.setattr(tuning.bench_plan, "USER_PLAN", dataclasses.replace(
        USER_PLAN, optimizers=("cmaes", "tpe"), per_loop=(), budgets=(4, 8), seeds=(0, 1)))
    out = tmp_path / "bench"
    assert main(["bench", "--suite", str(suite), "--out", str(out), "--no-progress"]) == 0
    assert "benchmark my-suite: 8 studies" in capsys.readouterr().out
    text = (out / "benchmark.md").read_text()
    from pneuma_gym.protocol.fingerprints import fingerprint

    assert (f"Tuned and reported on the 2 cases of `{suite}` (fingerprint "
            f"`{fingerprint(str(suite))}`, over the file and every file it names): the same "
            "cases") in text
    assert "lowest J on the suite's cases" in text
    assert "## 3. Heterogeneity sweep" in text and "Not run for this plan" in text
    assert "## 4. Generalisation" in text and "Not measured" in text
    assert not (out / "benchmark" / "heterogeneity.png").exists()
    with (out / "benchmark.csv").open() as f:
        cases = {r["case"] for r in csv.DictReader(f)}
    assert cases == {"legs", "step"}
    family = text.split("## 2. Controllers by scenario family")[1].split("## 3.")[0]
    assert "| user | cooperative | cmaes |" in family  # the file's trajectories' family
    # a suite file that is not one: one line naming it, status 2, nothing written
    bad = tmp_path / "bad.toml"
    bad.write_text("[[case]]\nid = 'x'\n")
    assert main(["bench", "--suite", str(bad), "--out", str(tmp_path / "b2"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"pneuma-tune: error: --suite {bad}:") and len(err.splitlines()) == 1
    assert not (tmp_path / "b2").exists()
