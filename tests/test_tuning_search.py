"""``tuning.run.tune``: every optimiser, its outputs, determinism, resumption, warm starts.

Runs whose figures no test here reads pass ``figures=False``: drawing them (the best
rollout simulated and plotted, the convergence and tuned-vs-hand-tuned figures) takes
seconds, where a 24-evaluation study of the 2 s scenario takes a fraction of one. The
``runs`` fixture draws them for CMA-ES and NSGA-II (its Pareto files) only, and the CLI
test checks them: the figures are the same code whatever the optimiser.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import tuning.objective
import tuning.run
from pneuma_gym import evaluate, simulate
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.randomization import DomainRandomization
from tuning.config import OPTIMIZERS, ConfigError, TuneConfig
from tuning.run import make_objective, tune, warm_start
from tuning.search import Search, open_study

FAST = TuneConfig(fast=True).solver  # the solver of the runs below (fast = True)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> str:
    """paper-heave shortened to 2 s (one step to +30 mm): ~3 ms per evaluation."""
    path = tmp_path_factory.mktemp("scen") / "heave2.toml"
    path.write_text('type = "named"\nscenario = "paper-heave"\nduration_s = 2.0\n')
    return str(path)


def _cfg(scenario: str, out: Path, **kw: object) -> TuneConfig:
    base = {"scenarios": [scenario], "budget": 24, "batch": 8, "fast": True,
            "progress": False, "out": str(out)}
    return TuneConfig(**{**base, **kw})


def _history(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


class _Counter:
    """Counts the candidates the objective evaluates (in this process)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.n = 0
        original = tuning.objective.Objective.__call__

        def counted(obj: tuning.objective.Objective, z: np.ndarray):
            self.n += len(np.atleast_2d(z))
            return original(obj, z)

        monkeypatch.setattr(tuning.objective.Objective, "__call__", counted)


def _hand_tuned_cost(cfg: TuneConfig) -> float:
    z0 = warm_start(cfg)
    return float(make_objective(cfg)(np.clip(z0, -1, 1)[None]).cost[0])


# -------------------------------------------------------------------------- every optimizer


@pytest.fixture(scope="module")
def runs(scenario: str, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    root = tmp_path_factory.mktemp("opt")
    return {opt: tune(_cfg(scenario, root / opt, optimizer=opt, figures=opt in DRAWN))
            for opt in OPTIMIZERS}


#: the runs of the ``runs`` fixture that draw their figures (the others: --no-figures)
DRAWN = ("cmaes", "nsga2")


@pytest.mark.slow  # the ``runs`` fixture: six studies, ~5 s
@pytest.mark.parametrize("optimizer", OPTIMIZERS)
def test_optimizer_completes_the_budget_and_writes_the_outputs(
        runs: dict, optimizer: str, scenario: str) -> None:
    res = runs[optimizer]
    run = res.run_dir
    assert res.n_evaluations == 24 == len(res.history)
    assert sorted(r.number for r in res.history) == list(range(24))
    rows = _history(run / "history.csv")
    assert len(rows) == 24
    assert [float(r["cost"]) for r in rows] == pytest.approx([r.cost for r in res.history],
                                                             rel=1e-8)
    assert res.best_cost == min(r.cost for r in res.history)
    png = run / "convergence.png"
    if optimizer in DRAWN:
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert not png.exists() and not (run / "best_rollout").exists()
    assert (run / "config.toml").is_file() and (run / "study.journal").is_file()
    # best_gains.json is physical gains that pneuma_gym.simulate runs, at the best cost
    gains = GainSet.load(run / "best_gains.json")
    assert gains == res.best and gains.controller == "cooperative"
    ro = simulate(gains, scenario=scenario, plant="paper-rig", seed=0, solver=FAST)
    assert ro.cost.total == pytest.approx(res.best_cost, rel=1e-9)
    assert ro.cost.total < 1e3  # not a failed rollout
    # the rollouts the run returns are those of the best and the hand-tuned gains
    assert res.best_rollout.cost == ro.cost
    hand = simulate(hand_tuned("cooperative"), scenario=scenario, plant="paper-rig", seed=0,
                    solver=FAST)
    assert res.hand_tuned_rollout.cost == hand.cost


@pytest.mark.slow
def test_nsga2_writes_a_non_dominated_pareto_front(runs: dict) -> None:
    run = runs["nsga2"].run_dir
    assert (run / "pareto.png").is_file()
    front = np.array([[float(r["tracking_mm"]), float(r["sync_mm"])]
                      for r in _history(run / "pareto.csv")])
    assert len(front) >= 1
    for i, p in enumerate(front):
        others = np.delete(front, i, axis=0)
        dominated = np.all(others <= p, axis=1) & np.any(others < p, axis=1)
        assert not dominated.any(), f"pareto row {i} is dominated"
    # no evaluation dominates a front point, every evaluation is weakly dominated by one
    pts = np.array([[float(r["tracking_mm"]), float(r["sync_mm"])]
                    for r in _history(run / "history.csv") if r["failed"] == "0"])
    tol = 1e-7 * np.abs(pts).max()
    for p in front:
        assert not np.any(np.all(pts <= p - tol, axis=1))
    for q in pts:
        assert np.any(np.all(front <= q + tol, axis=1))
    for opt in OPTIMIZERS:
        assert (runs[opt].run_dir / "pareto.csv").exists() == (opt == "nsga2")


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", OPTIMIZERS)
def test_warm_start_is_the_first_trial(runs: dict, optimizer: str, scenario: str) -> None:
    res = runs[optimizer]
    cfg = _cfg(scenario, res.run_dir, optimizer=optimizer)
    z0 = np.clip(warm_start(cfg), -1, 1)
    first = res.history[0]
    np.testing.assert_allclose(first.z, z0, rtol=0, atol=1e-12)
    assert first.cost == pytest.approx(_hand_tuned_cost(cfg), rel=1e-12)
    assert res.best_cost <= first.cost


@pytest.mark.slow
def test_cmaes_beats_the_hand_tuned_gains(runs: dict, scenario: str) -> None:
    """cmaes evaluates the warm start first (trial 0), then centres its first generation
    on it; at this budget it also finds better gains (checked for this seed)."""
    res = runs["cmaes"]
    cfg = _cfg(scenario, res.run_dir)
    assert res.best_cost < _hand_tuned_cost(cfg)
    # the first generation is sampled around the warm start (sigma 0.3 in [-1, 1])
    z0 = np.clip(warm_start(cfg), -1, 1)
    first_gen = np.array([r.z for r in res.history[1:9]])
    assert np.linalg.norm(first_gen.mean(axis=0) - z0) < 0.5


@pytest.mark.parametrize("optimizer", OPTIMIZERS)
@pytest.mark.parametrize("budget", [3])
def test_no_search_ends_worse_than_its_start(tmp_path: Path, scenario: str, optimizer: str,
                                             budget: int) -> None:
    """The start (here the hand-tuned gains) is evaluated and kept as a candidate by every
    optimiser, so even a budget of three ends at J <= J(start); CMA-ES would
    otherwise return the best of a few samples around it."""
    cfg = _cfg(scenario, tmp_path / "run", optimizer=optimizer, budget=budget, batch=4,
               seed=1)
    res = tune(cfg, figures=False)
    start = _hand_tuned_cost(cfg)
    assert res.n_evaluations == budget
    assert any(np.allclose(r.z, np.clip(warm_start(cfg), -1, 1), rtol=0, atol=1e-12)
               for r in res.history)
    assert res.best_cost <= start * (1 + 1e-12)


# ------------------------------------------------------------------ determinism, resumption


@pytest.mark.parametrize("optimizer", ["cmaes", pytest.param("tpe", marks=pytest.mark.slow)])
def test_same_seed_gives_the_same_history(tmp_path: Path, scenario: str,
                                          optimizer: str) -> None:
    a = tune(_cfg(scenario, tmp_path / "a", optimizer=optimizer, seed=4), figures=False)
    b = tune(_cfg(scenario, tmp_path / "b", optimizer=optimizer, seed=4), figures=False)
    ha, hb = _history(a.run_dir / "history.csv"), _history(b.run_dir / "history.csv")
    assert [r["cost"] for r in ha] == [r["cost"] for r in hb]
    assert ha == hb
    c = tune(_cfg(scenario, tmp_path / "c", optimizer=optimizer, seed=5), figures=False)
    assert [r["cost"] for r in _history(c.run_dir / "history.csv")] != [r["cost"] for r in ha]


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["cmaes", "de", "nelder-mead"])
def test_resume_replays_without_reevaluation(tmp_path: Path, scenario: str, optimizer: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    count = _Counter(monkeypatch)
    cfg = _cfg(scenario, tmp_path / "run", optimizer=optimizer, batch=16, seed=1)
    first = tune(cfg, figures=False)
    assert count.n == 24 == first.n_evaluations
    h1 = _history(first.run_dir / "history.csv")  # the same folder is resumed below
    count.n = 0
    resumed = tune(dataclasses.replace(cfg, budget=40), figures=False)
    assert count.n == 16  # only the new candidates were evaluated
    assert resumed.n_evaluations == 40
    h2 = _history(resumed.run_dir / "history.csv")
    assert len(h2) == 40 and h2[:24] == h1
    count.n = 0
    again = tune(dataclasses.replace(cfg, budget=40), figures=False)  # nothing left to do
    assert count.n == 0 and again.n_evaluations == 40
    fresh = tune(dataclasses.replace(cfg, budget=40, out=str(tmp_path / "fresh")), figures=False)
    assert _history(fresh.run_dir / "history.csv") == h2  # replay determinism


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["random", "tpe", "nsga2"])
def test_resumed_optuna_study_keeps_the_first_session_and_draws_new_points(
        tmp_path: Path, scenario: str, optimizer: str, monkeypatch: pytest.MonkeyPatch) -> None:
    count = _Counter(monkeypatch)
    cfg = _cfg(scenario, tmp_path / "run", optimizer=optimizer, seed=2)
    first = tune(cfg, figures=False)
    h1 = _history(first.run_dir / "history.csv")
    count.n = 0
    resumed = tune(dataclasses.replace(cfg, budget=40), figures=False)
    assert resumed.n_evaluations == 40
    if optimizer == "nsga2":  # children that copy a known point are served from the study
        assert 0 < count.n <= 16
    else:
        assert count.n == 16
    h2 = _history(resumed.run_dir / "history.csv")
    assert h2[:24] == h1
    seen = {tuple(r.z) for r in resumed.history[:24]}
    repeated = [r.number for r in resumed.history[24:] if tuple(r.z) in seen]
    if optimizer != "nsga2":  # NSGA-II children can copy a parent, fresh runs too
        assert not repeated, f"trials {repeated} repeat gains evaluated in the first session"
        assert len({tuple(r.z) for r in resumed.history}) == 40
    if optimizer == "random":  # draws depend on (seed, trial number) only
        fresh = tune(dataclasses.replace(cfg, budget=40, out=str(tmp_path / "fresh")),
                     figures=False)
        assert _history(fresh.run_dir / "history.csv") == h2


def test_search_cache_serves_known_points(tmp_path: Path, scenario: str,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = _cfg(scenario, tmp_path / "run", budget=6)
    search = Search(cfg, make_objective(cfg), open_study(cfg, Path(cfg.out)), None)
    z = np.random.default_rng(0).uniform(-1, 1, (4, 4))
    count = _Counter(monkeypatch)
    c1 = search.evaluate_cached(z)
    c2 = search.evaluate_cached(z[::-1])
    assert count.n == 4 and search.n_complete() == 4
    np.testing.assert_array_equal(c2, c1[::-1])


# --------------------------------------------------------------------------- warm starts


def test_warm_start_from_a_gains_file(tmp_path: Path, scenario: str) -> None:
    ht = hand_tuned("cooperative")
    gains = GainSet("cooperative", "shared", tuple(1.5 * v for v in ht.values))
    gains.save(tmp_path / "start.json")
    cfg = _cfg(scenario, tmp_path / "run", optimizer="random", budget=4,
               warm_start=str(tmp_path / "start.json"))
    res = tune(cfg, figures=False)
    layout = make_objective(cfg).gain_layout
    np.testing.assert_allclose(layout.from_normalized(res.history[0].z), gains.values,
                               rtol=1e-9)
    ro = simulate(gains, scenario=scenario, seed=0, solver=FAST)
    assert res.history[0].cost == pytest.approx(ro.cost.total, rel=1e-9)
    # a per-loop run takes the shared file (repeated per loop)
    per_loop = dataclasses.replace(cfg, layout="per-loop")
    z = warm_start(per_loop)
    pl = make_objective(per_loop).gain_layout
    assert pl.size > layout.size
    np.testing.assert_allclose(pl.from_normalized(z), gains.with_layout("per-loop").values,
                               rtol=1e-9)
    # gains of the other controller are refused, naming the flag
    hand_tuned("pid").save(tmp_path / "pid.json")
    with pytest.raises(ConfigError, match="--warm-start"):
        tune(dataclasses.replace(cfg, warm_start=str(tmp_path / "pid.json"),
                                 out=str(tmp_path / "pid-run")), figures=False)


# --------------------------------------------------------------------------- robust tuning


def test_robust_tuning_over_randomised_plants(tmp_path: Path, scenario: str) -> None:
    cfg = _cfg(scenario, tmp_path / "robust", n_plants=2, budget=8, seed=3)
    res = tune(cfg, figures=False)
    assert res.n_evaluations == 8
    best = min(res.history, key=lambda r: r.cost)
    ev = evaluate("cooperative", best.z[None], normalized=True, scenario=scenario,
                  n_plants=2, seed=3, randomization=DomainRandomization(), solver=FAST)
    assert ev.per_plant.shape == (1, 2)
    assert ev.cost[0] == pytest.approx(res.best_cost, rel=1e-12)
    assert ev.per_plant[0, 0] != ev.per_plant[0, 1]  # two different plants
    nominal = tune(dataclasses.replace(cfg, n_plants=0, out=str(tmp_path / "nominal")),
                   figures=False)
    assert nominal.history[0].cost != res.history[0].cost


# ------------------------------------------------------------------------------ CLI run


def test_cli_run_writes_the_best_rollout_and_a_summary(tmp_path: Path, scenario: str,
                                                       capsys: pytest.CaptureFixture) -> None:
    """``pneuma-tune run`` writes ``best_rollout/`` and prints a summary whose figures say
    what they are: nominal-plant rollouts, and the study's own objective (here over two
    randomised plants, so the two differ)."""
    from tuning.cli import main

    out = tmp_path / "run"
    argv = ["run", "--budget", "4", "--batch", "4", "--fast", "--no-progress",
            "--scenarios", scenario, "--n-plants", "2", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "4 evaluations in the study" in text and "hand-tuned" in text
    assert (f"on the nominal plant paper-rig, scenario {scenario}, seed 0 (one rollout "
            "each):") in text
    study_best = min(float(r["cost"]) for r in _history(out / "history.csv"))
    hand = tuning.run.hand_tuned_cost(tuning.run.TuneConfig(
        scenarios=[scenario], n_plants=2, fast=True))
    assert (f"study best J (the tuning objective, over 1 scenario(s) x 2 randomised "
            f"plants): {study_best:.4f}; the hand-tuned gains on it: {hand:.4f}") in text
    pngs = sorted(p.name for p in (out / "best_rollout").glob("*.png"))
    assert "tracking.png" in pngs, pngs
    for name in ("best_gains.json", "history.csv", "convergence.png", "config.toml",
                 "tuned_vs_hand_tuned.png", "run_status.json"):
        assert (out / name).is_file(), name
