"""The amortised-tuner benchmark: the supervised tuner's fit, the searches that label it,
``python -m agents.amortized --suite quick`` end to end, and ``python -m agents.suggest``."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads)

# isort: split
import csv
import json
import shutil
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pneuma_gym  # noqa: F401
from agents import amortized, amortized_search, suggest
from agents.amortized_plan import PLANS, get_plan
from agents.benchmark_plan import get_plan as get_agent_plan
from agents.gain_tuner import GainTuner, fit, outside_training
from pneuma_gym import protocol
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.evaluation import evaluate

LAYOUT = layout_for("cooperative", "shared")
FIXED = np.array([150.0, 500.0, 270.0, 1000.0])


# --- the supervised tuner ---------------------------------------------------------------------
def _tuner(x: np.ndarray, a: np.ndarray, **kw) -> GainTuner:
    return fit(x, a, fixed=FIXED, lower=LAYOUT.lower, upper=LAYOUT.upper,
               feature_names=[f"f{i}" for i in range(x.shape[1])], **kw)


def test_an_unpenalised_linear_fit_recovers_a_linear_map() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    w = np.array([[0.1, -0.2, 0.0, 0.05], [0.0, 0.1, 0.2, -0.1], [0.05, 0.0, -0.1, 0.1]])
    a = x @ w + 0.1
    t = _tuner(x, a, degree=1, ridge=0.0)
    np.testing.assert_allclose(t.actions(x), np.clip(a, -1, 1), atol=1e-10)
    np.testing.assert_allclose(t.gains(x[0]), np.clip(FIXED * 4.0 ** a[0], LAYOUT.lower,
                                                      LAYOUT.upper), rtol=1e-10)
    # a penalty shrinks the predictions toward the mean action
    shrunk = _tuner(x, a, degree=1, ridge=100.0).actions(x)
    assert np.abs(shrunk - a.mean(axis=0)).max() < np.abs(a - a.mean(axis=0)).max()


def test_a_quadratic_fit_recovers_a_quadratic_map_and_predictions_are_clipped() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, size=(80, 2))
    a = np.stack([0.3 * x[:, 0] ** 2, 0.2 * x[:, 0] * x[:, 1], -0.1 * x[:, 1],
                  0.0 * x[:, 0]], axis=1)
    t = _tuner(x, a, degree=2, ridge=0.0)
    np.testing.assert_allclose(t.actions(x), a, atol=1e-8)
    assert _tuner(x, a, degree=1, ridge=0.0).actions(x).std() > 0  # not the same fit
    big = _tuner(x, 5 * np.ones((80, 4)) + x[:, :1], degree=1, ridge=0.0)
    assert np.all(big.actions(x) == 1.0)


def test_a_tuner_file_round_trips_and_bad_files_are_refused(tmp_path) -> None:
    rng = np.random.default_rng(2)
    x, a = rng.normal(size=(30, 4)), rng.uniform(-0.5, 0.5, size=(30, 4))
    t = _tuner(x, a, degree=2, ridge=0.1, meta={"note": "test"})
    path = t.save(tmp_path / "t.json")
    back = GainTuner.load(path)
    np.testing.assert_array_equal(back.gains(x), t.gains(x))
    assert back.meta["note"] == "test" and back.meta["contexts"] == 30
    assert path.stat().st_size < 1_000_000
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match=r"bad\.json is not a gain tuner file"):
        GainTuner.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="takes 4 features"):
        t.actions(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        t.actions(np.array([0.0, np.nan, 0.0, 0.0]))
    outside = outside_training(t, np.array([0.0, 0.0, 0.0, 99.0]))
    assert len(outside) == 1 and outside[0].startswith("f3 = 99")


# --- the searches ---------------------------------------------------------------------------
def test_scale_actions_map_to_the_gains_gain_tuning_plays() -> None:
    env = gym.make("PneumaGym/GainTuning-v0", suite="val-v0-quick", action_mode="scale",
                   base_gains=FIXED.tolist())
    env.reset(options={"suite_case": 0})
    a = np.array([0.3, -0.7, 1.0, -1.0], dtype=np.float32)
    _, reward, *_, info = env.step(a)
    played = np.array(list(info["gains"].values()))
    np.testing.assert_array_equal(amortized_search.gains_of(FIXED, a), played)
    # and the J the searches compute is the episode's (the same gains to the last bit: J of
    # this plant moves by percent under gain changes of 1e-8)
    j = amortized_search.per_case_j(amortized_search.gains_of(FIXED, a)[None, None],
                                    amortized_search.sub_suite("val-v0-quick", [0]))
    assert j[0, 0] == pytest.approx(-reward, rel=1e-9)
    env.close()


def test_per_case_gains_are_scored_case_by_case() -> None:
    g = np.stack([np.tile(FIXED, (3, 1)), np.tile(FIXED * 1.5, (3, 1))])
    g[1, 2] = FIXED
    j = amortized_search.per_case_j(g, "val-v0-quick")
    whole = protocol.evaluate_suite("cooperative", np.array([FIXED, FIXED * 1.5]),
                                    "val-v0-quick").per_case
    np.testing.assert_allclose(j[0], whole[0], rtol=1e-12)
    np.testing.assert_allclose(j[1, :2], whole[1, :2], rtol=1e-12)
    assert j[1, 2] == pytest.approx(whole[0, 2], rel=1e-12)


def test_observations_are_the_env_observations_of_each_case() -> None:
    obs = amortized_search.observations("train-proc-v0@3")
    env = gym.make("PneumaGym/GainTuning-v0", suite="train-proc-v0")
    for i in range(3):
        np.testing.assert_array_equal(obs[i], env.reset(options={"suite_case": i})[0])
    env.close()


def test_a_context_search_never_loses_to_the_fixed_gains_and_is_cached(tmp_path) -> None:
    s = amortized_search.SearchSettings(tuple(FIXED), budget=12, popsize=4)
    rec = amortized_search.context_search("train-proc-v0@3", 1, s, tmp_path)
    assert rec["j"] <= rec["j_fixed"] and rec["evaluations"] <= 12
    path = tmp_path / "proc-0001.json"
    stamp = path.stat().st_mtime_ns
    again = amortized_search.context_search("train-proc-v0@3", 1, s, tmp_path)
    assert again == rec and path.stat().st_mtime_ns == stamp  # read back, not searched
    other = amortized_search.SearchSettings(tuple(FIXED), budget=8, popsize=4)
    redone = amortized_search.context_search("train-proc-v0@3", 1, other, tmp_path)
    assert redone["settings"]["budget"] == 8  # other settings: searched again
    # its J is the J of its action
    one = amortized_search.sub_suite("train-proc-v0@3", [1])
    j = amortized_search.suite_j(amortized_search.gains_of(FIXED, redone["action"]), one)
    assert j[0, 0] == pytest.approx(redone["j"], rel=1e-12)


# --- the benchmark end to end ---------------------------------------------------------------
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, Path, float]:
    out = tmp_path_factory.mktemp("amortized")
    results = out / "results"
    t0 = time.perf_counter()
    assert amortized.main(["--suite", "quick", "--out", str(out), "--results", str(results),
                           "--ship", str(out / "tuner.json"), "--no-progress"]) == 0
    return out, results, time.perf_counter() - t0


@pytest.mark.slow
def test_quick_run_reports_every_method_on_the_test_suite(quick_run) -> None:
    out, results, _ = quick_run
    plan = PLANS["quick"]
    aplan = get_agent_plan(plan.agents)
    cases = protocol.get_suite(aplan.test_suite).case_ids
    with (results / "amortized.csv").open() as f:
        rows = list(csv.DictReader(f))
    methods = {r["method"] for r in rows}
    assert {"fixed gains", "per-family gains", "supervised tuner", "supervised, family given",
            "RL tuner: ppo", "RL tuner: sac", "per-case search (hindsight)"} <= methods
    rl = [r for r in rows if r["method"] == "RL tuner: ppo"]
    assert len(rl) == len(aplan.seeds) * len(cases)
    # the RL rows are the agent plan's test scores
    scores = json.loads((out / "agents" / "tuning-ppo-s0" / "test_scores.json").read_text())
    np.testing.assert_allclose([float(r["test_j"]) for r in rl if r["run"] == "0"],
                               scores["test_j"], rtol=1e-5)
    # the supervised row is the shipped tuner's gains, scored case by case
    tuner = GainTuner.load(out / "tuner.json")
    obs = amortized_search.observations(aplan.test_suite)
    j = amortized_search.per_case_j(tuner.gains(obs)[None], aplan.test_suite)[0]
    sup = [float(r["test_j"]) for r in rows if r["method"] == "supervised tuner"]
    np.testing.assert_allclose(sup, j, rtol=1e-5)
    # the hindsight search is never worse than the fixed gains on its own case
    fixed = [float(r["test_j"]) for r in rows if r["method"] == "fixed gains"]
    search = [float(r["test_j"]) for r in rows if r["method"] == "per-case search (hindsight)"]
    assert all(s <= f + 1e-12 for s, f in zip(search, fixed, strict=True))
    text = (results / "amortized.md").read_text()
    for heading in ("## Headline", "## Methods on the test suite",
                    "## What limits the amortised tuners",
                    "## The residual agent on the procedural distribution"):
        assert heading in text
    assert "target is not met" in text or "target is met" in text
    for fig in ("per_case.png", "contexts.png"):
        assert (results / "amortized" / fig).stat().st_size > 5000
    agents_text = (results / "agents-proc-quick" / "agents.md").read_text()
    # the tuner is judged against its own 8 %, the residual agent against the agents' 10 %
    assert "- tuning/ppo: test J / fixed gains" in agents_text
    assert agents_text.count("; 8 % target ") == 2 and agents_text.count("; 10 % target ") == 1
    assert "seeds 0) and on `train-proc-v0@4` (16 evaluations, seeds 0): here " in agents_text


@pytest.mark.slow
def test_quick_run_fits_the_budget_and_reads_everything_back(quick_run) -> None:
    out, results, wall = quick_run
    assert wall < 120, f"the quick amortised benchmark took {wall:.0f} s (budget 2 min)"
    before = (results / "amortized.csv").read_text()
    t0 = time.perf_counter()
    assert amortized.main(["--suite", "quick", "--out", str(out), "--results", str(results),
                           "--no-progress"]) == 0
    assert time.perf_counter() - t0 < wall  # nothing searched or trained again
    assert (results / "amortized.csv").read_text() == before
    # a label file cut short by a kill is searched again, to the same result
    label = out / "labels" / PLANS["quick"].label_suite / "proc-0003.json"
    whole = label.read_text()
    label.write_text(whole[: len(whole) // 2])
    assert amortized.main(["--suite", "quick", "--out", str(out), "--results", str(results),
                           "--no-progress"]) == 0
    redone, first = json.loads(label.read_text()), json.loads(whole)
    assert redone.pop("wall_s") >= 0 and first.pop("wall_s") >= 0
    assert redone == first
    assert (results / "amortized.csv").read_text() == before


@pytest.mark.slow
def test_a_run_on_a_dask_cluster_gives_the_local_results(quick_run, tmp_path) -> None:
    """Trainings on a loopback LocalCluster and the searches here meanwhile: a training
    and a label removed from a copy of the local run are made again, to the same CSV."""
    from distributed import LocalCluster

    out, results, _ = quick_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("results"))
    shutil.rmtree(copy / "agents" / "tuning-ppo-s1")
    (copy / "labels" / PLANS["quick"].label_suite / "proc-0005.json").unlink()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert amortized.main(["--suite", "quick", "--out", str(copy), "--results",
                               str(tmp_path / "results"), "--no-progress",
                               "--dask-scheduler", cluster.scheduler_address]) == 0
    assert (copy / "agents" / "tuning-ppo-s1" / "test_scores.json").is_file()
    assert ((tmp_path / "results" / "amortized.csv").read_text()
            == (results / "amortized.csv").read_text())


def test_user_errors_exit_2_with_one_line(tmp_path, capsys) -> None:
    assert amortized.main(["--suite", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("python -m agents.amortized: error:") and "quick" in err
    assert amortized.main(["--out", str(tmp_path), "--ship", str(tmp_path)]) == 2
    assert "--ship" in capsys.readouterr().err
    assert amortized.main(["--out", str(tmp_path), "--dask-scheduler", "no port"]) == 2
    assert "no port" in capsys.readouterr().err
    assert amortized.main(["--out", str(tmp_path), "--dask-timeout", "0"]) == 2
    assert "--dask-timeout" in capsys.readouterr().err
    with pytest.raises(ValueError, match="amortised benchmark suite"):
        get_plan("nope")


def test_the_procedural_agent_plans_train_the_tuner_with_the_log_reward() -> None:
    for name in ("proc", "proc-quick"):
        plan = get_agent_plan(name)
        assert plan.train_suite == "train-proc-v0"
        assert ("residual", "sac") not in {(t, a) for t, a, _ in plan.runs()}
        assert plan.env_kwargs["tuning"] == {"reward": "log-cost"}
        studies = plan.fixed.studies(plan.train_suite)
        assert {s.suite for s in studies} == {suite for suite, _, _ in plan.fixed.extra}
        assert len({s.folder for s in studies}) == len(studies)
    full = get_agent_plan("proc")
    assert len(full.seeds) >= 5 and {a for _, a, _ in full.runs()} == {"ppo", "sac"}


# --- python -m agents.suggest ---------------------------------------------------------------
def test_suggest_sees_what_the_env_sees() -> None:
    obs, duration = suggest.observation("paper-heave", "paper-rig")
    env = gym.make("PneumaGym/GainTuning-v0", scenario="paper-heave")
    np.testing.assert_array_equal(obs, env.reset(seed=0)[0])
    env.close()
    assert duration == pytest.approx(20.0)


@pytest.mark.slow
def test_suggest_prints_scores_and_writes_gains_the_library_reads(quick_run, tmp_path,
                                                                   capsys) -> None:
    out, _, _ = quick_run
    target = tmp_path / "gains.json"
    assert suggest.main(["--scenario", "roll", "--plant", "paper-rig", "--agent",
                         str(out / "tuner.json"), "--out", str(target)]) == 0
    text = capsys.readouterr().out
    g = GainSet.load(target)
    tuner = GainTuner.load(out / "tuner.json")
    obs, _ = suggest.observation("roll", "paper-rig")
    np.testing.assert_allclose(g.values, tuner.gains(obs), rtol=1e-12)
    ev = evaluate("cooperative", np.array([g.values, tuner.fixed]), scenario="roll")
    assert f"J of the suggested gains: {ev.cost[0]:.4f}" in text
    assert f"of the tuner's fixed gains {ev.cost[1]:.4f}" in text
    assert "1/(m s)" in text and "Kp_a" in text
    # an RL run folder is a tuner too
    assert suggest.main(["--scenario", "roll", "--agent",
                         str(out / "agents" / "tuning-ppo-s0")]) == 0
    assert "RL tuner" in capsys.readouterr().out


def test_suggest_user_errors_exit_2_with_one_line(tmp_path, capsys) -> None:
    cases = [(["--scenario", "nope"], "unknown scenario"),
             (["--scenario", "roll", "--plant", str(tmp_path / "none.toml")], "none.toml"),
             (["--scenario", "roll", "--agent", str(tmp_path / "missing")], "missing"),
             (["--scenario", "roll", "--out", str(tmp_path)], "is a folder")]
    (tmp_path / "bad.json").write_text("{}")
    cases.append((["--scenario", "roll", "--agent", str(tmp_path / "bad.json")],
                  "not a gain tuner file"))
    for argv, needle in cases:
        assert suggest.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("python -m agents.suggest: error:") and needle in err, err
        assert err.count("\n") == 1


def test_the_shipped_tuner_is_small_and_answers_for_a_test_case() -> None:
    path = suggest.DEFAULT_MODEL
    assert path.is_file(), "the package ships agents/models/gain_tuner.json"
    assert path.stat().st_size <= 1_000_000
    tuner = GainTuner.load(path)
    obs = amortized_search.observations("test-v0-quick")
    g = tuner.gains(obs)
    assert g.shape == (len(obs), 4) and np.all(g >= LAYOUT.lower) and np.all(g <= LAYOUT.upper)
    assert tuner.meta["label_suite"].startswith("train-proc-v0@")


def test_a_change_from_the_fixed_gains_is_stated_only_where_every_interval_excludes_it() -> None:
    from agents.amortized_report import change_from_fixed

    assert change_from_fixed(0.97, [(0.96, 0.98), (0.94, 0.99)]) == \
        "3.0 % lower J than the fixed gains"
    assert change_from_fixed(1.05, [(1.01, 1.09)]) == "5.0 % higher J than the fixed gains"
    assert change_from_fixed(0.97, [(0.96, 0.98), (0.94, 1.01)]).startswith(
        "no clear difference")
