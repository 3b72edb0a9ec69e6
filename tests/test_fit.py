"""End to end: ``fit`` recovers a hidden plant from noisy synthetic logs, and
``pneuma-tune fit`` writes usable outputs, refuses bad input and never overwrites a fit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pneuma_gym
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.fitting.logs import RigLog, log_from_arrays
from pneuma_gym.fitting.parameters import parameter_space
from pneuma_gym.fitting.replay import FitProblem, ReplaySettings, prepare_log
from pneuma_gym.params import PlantParams, load, preset, save
from pneuma_gym.scenarios import Scenario, get_scenario
from tuning.cli import main
from tuning.fit import fit

#: the hidden plant: paper-rig with other friction scatter, offsets, valve and damping
MYSTERY = preset("paper-rig").replace(
    valve={"effective_area": 1.9e-6}, friction={"viscous": 200.0},
    branches=[{"friction_scale": 1.1, "null_offset": 0.012},
              {"friction_scale": 1.4, "null_offset": -0.02},
              {"friction_scale": 0.7, "null_offset": 0.004}])
TRUTH = {"branches[0].friction_scale": 1.1, "branches[1].friction_scale": 1.4,
         "branches[2].friction_scale": 0.7, "branches[0].null_offset": 0.012,
         "branches[1].null_offset": -0.02, "branches[2].null_offset": 0.004,
         "valve.effective_area": 1.9e-6, "friction.viscous": 200.0}


def _rig_log(scenario: str | Scenario, seed: int, name: str, plant: PlantParams = MYSTERY
             ) -> tuple[RigLog, float]:
    """A log of the cooperative controller on the plant, as a rig records it (measured
    positions, sensor noise on), and its noise floor RMS(measured - true) in m."""
    ro = pneuma_gym.simulate("cooperative", scenario=scenario, plant=plant, seed=seed)
    log = log_from_arrays(ro.t, ro.x_meas, u=ro.command, p_cap=ro.p_cap, p_rod=ro.p_rod,
                          demand=ro.demand, name=name)
    return log, float(np.sqrt(np.mean((ro.x_meas - ro.x) ** 2)))


def _check_recovery(res, truth: dict[str, float], least: int) -> None:
    """At least ``least`` parameters determined (identifiable, or identifiable if the model
    is right: a closed loop's residuals exceed the sensor's noise by design), and each
    determined one within its interval and 5 % of the truth."""
    conf = res.confidence
    identifiable = [n for n, ok in zip(conf.names, conf.determined, strict=True) if ok]
    assert len(identifiable) >= least, (identifiable, res.summary()["parameters"])
    for i, name in enumerate(conf.names):
        if not conf.determined[i]:
            continue
        true = truth[name]
        assert conf.low[i] <= true <= conf.high[i], (name, true, conf.low[i], conf.high[i])
        assert abs(conf.values[i] - true) <= 0.05 * abs(true), (name, conf.values[i], true)


@pytest.mark.slow  # 8 s of log: every parameter within 1 % of the truth (within 5 % asked)
def test_open_loop_fit_recovers_the_hidden_plant_and_predicts_an_unseen_log() -> None:
    log, _ = _rig_log(get_scenario("random-smooth", duration_s=8.0), 1, "rig")
    unseen, floor = _rig_log("roll-heave", 2, "unseen")
    res = fit([log], validate=[unseen], seed=0)
    _check_recovery(res, TRUTH, least=6)
    (val,) = res.validations
    assert val.rms_fitted["x_um"] <= 1.5 * floor * 1e6
    assert val.rms_start["x_um"] > 3 * val.rms_fitted["x_um"]  # the fit changed something
    assert res.cost < 0.05 * res.start_cost


@pytest.mark.slow
def test_closed_loop_fit_recovers_what_a_slow_log_can_tell(tmp_path: Path) -> None:
    """A closed loop hides much of the plant (the controller compensates friction) and
    turns the rig's sensor noise into motion that no replay repeats; the valve's flow
    area still shows, even in a log taken at the paper's 4 Hz."""
    hidden = {"valve.effective_area": 1.9e-6}
    plant = preset("paper-rig").replace(valve={"effective_area": 1.9e-6})
    scenario = tmp_path / "random-smooth-10s.toml"  # what ran on the rig: 10 s of it
    scenario.write_text('type = "named"\nscenario = "random-smooth"\nduration_s = 10.0\n')
    log, _ = _rig_log(get_scenario("random-smooth", duration_s=10.0), 1, "rig", plant)
    slow = log_from_arrays(log.t[::250], log.x[::250], demand=log.demand[::250], name="slow")
    unseen, _ = _rig_log(get_scenario("roll-heave", duration_s=5.0), 2, "unseen", plant)
    gains = tmp_path / "gains.json"
    hand_tuned("cooperative").save(gains)
    res = fit([slow], "valve.effective_area", validate=[unseen], mode="closed-loop",
              gains=str(gains), scenario=str(scenario), budget=48, batch=12, seed=0)
    _check_recovery(res, hidden, least=1)
    # the unseen log replayed on the hidden plant itself: the loop's own floor
    settings = ReplaySettings(mode="closed-loop", gains=hand_tuned("cooperative"),
                              position_sigma=res.position_sigma)
    space = parameter_space(plant, "valve.effective_area")
    problem = FitProblem(space, (prepare_log(unseen, settings, plant),), settings)
    (own,) = problem.simulate(space.z(space.base_values())[None])
    floor_um = float(np.sqrt(np.mean((own.x[0] - unseen.x) ** 2))) * 1e6
    (val,) = res.validations
    assert val.rms_fitted["x_um"] <= 1.5 * floor_um
    assert val.rms_start["x_um"] > val.rms_fitted["x_um"]


# --- the command ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def rig_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("rig")
    # one period of the heave square wave (10 s): both steps, up and down
    ro = pneuma_gym.simulate("cooperative", scenario=get_scenario("paper-heave", duration_s=10.0),
                             plant=MYSTERY, seed=1)
    ro.save_csv(folder / "rig.csv", measured=True)
    return folder / "rig.csv"


def _run(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    code = main(["fit", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_the_command_writes_a_plant_usable_everywhere_and_resumes(
        rig_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "fit"
    args = ["--log", str(rig_csv), "--out", str(out), "--budget", "24", "--batch", "12",
            "--params", "branches[*].null_offset", "--no-progress", "--no-polish"]
    code, text, err = _run(capsys, *args)
    assert code == 0, err
    assert "branches[2].null_offset" in text and str(out) in text
    for name in ("fitted_plant.toml", "fit_report.md", "fit_summary.json", "fit_config.toml",
                 "study.journal", "figures/convergence.png", "figures/log_rig.png",
                 "figures/correlation.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "fit_summary.json").read_text())
    fitted = load(out / "fitted_plant.toml")
    for i in range(3):
        value = summary["parameters"][f"branches[{i}].null_offset"]["value"]
        assert fitted.branches[i].null_offset == pytest.approx(value)
    assert fitted.friction == preset("paper-rig").friction  # what was not fitted stays
    ro = pneuma_gym.simulate("pid", scenario="paper-single-0.1", plant=out / "fitted_plant.toml")
    assert not ro.cost.failed
    import gymnasium as gym

    env = gym.make("PneumaGym/GainTuning-v0", plant=str(out / "fitted_plant.toml"))
    env.reset(seed=0)
    env.close()
    report = (out / "fit_report.md").read_text()
    assert "| `branches[0].null_offset` |" in report and "## Residuals" in report
    # the same command resumes: the study's replays are served, none is repeated
    code, _, err = _run(capsys, *args)
    assert code == 0, err
    assert _trials(out) == 24
    # raising the budget continues the same study
    code, text, err = _run(capsys, *args[:-4], "--budget", "36", *args[-4:])
    assert code == 0, err
    assert "in 36 replays" in text and _trials(out) == 36


def _trials(run_dir: Path, names: set[str] | None = None) -> int:
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(run_dir / "study.journal")))
    (summary,) = optuna.get_all_study_summaries(storage)
    study = optuna.load_study(study_name=summary.study_name, storage=storage)
    assert set(study.trials[0].params) == (names or {f"branches[{i}].null_offset"
                                                      for i in range(3)})
    assert "rms_x_um[rig]" in study.trials[0].user_attrs  # a numeric attribute per part
    return len(study.trials)


def test_other_settings_in_the_same_folder_need_force(
        rig_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "fit"
    base = ["--log", str(rig_csv), "--out", str(out), "--budget", "12", "--batch", "12",
            "--no-progress", "--no-polish", "--no-figures"]
    assert _run(capsys, *base, "--params", "branches[0].null_offset")[0] == 0
    before = (out / "fitted_plant.toml").read_bytes()
    code, _, err = _run(capsys, *base, "--params", "valve.effective_area")
    assert code == 2 and "holds a fit of other settings" in err
    assert "params: ['branches[0].null_offset'] -> ['valve.effective_area']" in err
    assert (out / "fitted_plant.toml").read_bytes() == before
    code, _, err = _run(capsys, *base, "--params", "valve.effective_area", "--force")
    assert code == 0, err
    assert "moved the earlier fit" in err
    assert (out / "previous-1" / "fitted_plant.toml").read_bytes() == before
    summary = json.loads((out / "fit_summary.json").read_text())
    assert list(summary["parameters"]) == ["valve.effective_area"]


@pytest.mark.parametrize(("extra", "match"), [
    (["--params", "friction.colomb"], "did you mean 'coulomb'"),
    (["--bounds", "friction.viscous=1-2"], "expected NAME=LO:HI"),
    (["--bounds", "friction.coulomb=1:2"], "not fitted"),
    (["--mode", "closed-loop"], "needs --gains"),
    (["--mode", "closed-loop", "--gains", "nope.json"], "is not a file"),
    (["--gains", "g.json"], "describe a closed-loop replay"),
    (["--channels", "x", "p_cup"], "use x, optionally"),
    (["--validate", "missing.csv"], "does not exist"),
    (["--segment-s", "-1"], "must be >= 0"),
])
def test_bad_input_exits_2_and_writes_nothing(rig_csv: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture,
                                              extra: list[str], match: str) -> None:
    out = tmp_path / "fit"
    code, _, err = _run(capsys, "--log", str(rig_csv), "--out", str(out), "--no-progress",
                        *extra)
    assert code == 2
    assert match in err and "Traceback" not in err
    assert not out.exists()


def test_a_bad_log_names_its_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,x1_m,x2_m,x3_m,u1,u2,u3\n0,0,0,0,0,0,0\n0.001,0,nan,0,0,0,0\n")
    code, _, err = _run(capsys, "--log", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and "line 3" in err and "x2_m" in err
    assert not (tmp_path / "o").exists()


def test_the_saved_config_resumes_the_fit(rig_csv: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "fit"
    assert _run(capsys, "--log", str(rig_csv), "--out", str(out), "--budget", "12",
                "--batch", "12", "--params", "valve.effective_area", "--no-progress",
                "--no-polish", "--no-figures")[0] == 0
    assert not (out / "figures").exists()  # --no-figures: plant, summary and report only
    assert "## Figures" not in (out / "fit_report.md").read_text()
    code, text, err = _run(capsys, "--config", str(out / "fit_config.toml"), "--budget", "24")
    assert code == 0, err
    assert "in 24 replays" in text and _trials(out, {"valve.effective_area"}) == 24


@pytest.mark.slow  # the profiles of the two valley parameters: about 30 s of a 1 s log
def test_confounded_parameters_are_reported(tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    """The shared friction scale multiplies the Coulomb and static friction: the logs
    cannot tell the two apart, and the report says so (a profile interval, not +-1 %)."""
    ro = pneuma_gym.simulate("cooperative", scenario=get_scenario("random-smooth",
                                                                  duration_s=1.0),
                             plant=MYSTERY, seed=1)
    ro.save_csv(tmp_path / "rig.csv", measured=True)
    out = tmp_path / "fit"
    code, text, err = _run(capsys, "--log", str(tmp_path / "rig.csv"), "--out", str(out),
                           "--budget", "24", "--batch", "12", "--params",
                           "friction.coulomb,branches.friction_scale", "--no-progress",
                           "--no-figures")
    assert code == 0, err
    report = (out / "fit_report.md").read_text()
    assert ("**Warning:** the logs cannot tell apart `friction.coulomb` and "
            "`branches.friction_scale`") in report
    assert "(not identifiable; in a valley: profile interval" in text
    assert "] (profile" in report  # no +-1 % floor: how far it moves along the valley
    summary = json.loads((out / "fit_summary.json").read_text())
    assert summary["parameters"]["friction.coulomb"]["correlated_with"] == [
        "branches.friction_scale"]


@pytest.mark.slow
def test_a_fit_on_a_dask_cluster_gives_the_local_result(rig_csv: Path, tmp_path: Path) -> None:
    from distributed import LocalCluster

    from pneuma_gym.fitting.logs import read_log

    log = read_log(rig_csv)
    settings = {"budget": 24, "batch": 12, "polish": False, "seed": 3}
    local = fit([log], "branches[*].null_offset", **settings)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        remote = fit([log], "branches[*].null_offset", dask_scheduler=cluster.scheduler_address,
                     **settings)
    assert [r.cost for r in remote.history] == [r.cost for r in local.history]
    assert remote.values == local.values


@pytest.mark.slow  # ~150 replays of a 3 s log and the probes of the parameters not fitted
def test_a_fit_started_at_the_true_plant_stays_there(tmp_path: Path) -> None:
    """The start plant is a candidate of the search and of the polish: a fit that starts at
    the plant that made the log, with a budget far too small to search, returns it. (A
    CMA-ES that never evaluated its start returned the polished best of its first
    samples around it: here twice the start's cost, every parameter moved.)"""
    log, _ = _rig_log(get_scenario("random-smooth", duration_s=3.0), 1, "rig")
    save(MYSTERY, tmp_path / "truth.toml")
    res = fit([log], plant=str(tmp_path / "truth.toml"), budget=8, batch=4, seed=0)
    assert res.cost <= res.start_cost
    assert res.cost == pytest.approx(res.start_cost, rel=0.05)
    for name, value in res.values.items():
        assert value == pytest.approx(TRUTH[name], rel=0.01), name


def test_a_fit_that_has_not_converged_says_so_in_the_terminal(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """One replay (the start plant) is no fit: the terminal says so, not only the report."""
    ro = pneuma_gym.simulate("cooperative", scenario=get_scenario("random-smooth",
                                                                  duration_s=2.0),
                             plant=MYSTERY, seed=1)
    ro.save_csv(tmp_path / "rig.csv", measured=True)
    out = tmp_path / "fit"
    code, text, err = _run(capsys, "--log", str(tmp_path / "rig.csv"), "--out", str(out),
                           "--budget", "1", "--params", "branches[*].null_offset",
                           "--no-progress", "--no-polish", "--no-figures")
    assert code == 0, err
    assert "warning: the fit has not converged" in text
    assert "raise --budget" in text
    assert text.count("(not identifiable)") == 3
    assert "**Warning:** the fit has not converged" in (out / "fit_report.md").read_text()
    summary = json.loads((out / "fit_summary.json").read_text())
    assert summary["converged"] is False
    assert summary["parameters"]["branches[0].null_offset"]["verdict"] == "no: not converged"


@pytest.mark.slow  # ~170 replays of a 2 s log: about 10 s
def test_a_model_mismatch_is_reported_with_what_the_fit_left_out(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The log's plant has another static/Coulomb friction ratio (static 39 N where
    paper-rig has 42 N); the fit leaves friction.static out. The viscous friction it fits
    passes every test of an identifiable parameter, but the residuals are far above the
    noise: the verdict is conditional, the terminal warns, and the probes of the
    parameters left out name friction.static among the first two."""
    plant = preset("paper-rig").replace(friction={"static": 39.0, "viscous": 110.0})
    ro = pneuma_gym.simulate("cooperative", scenario=get_scenario("random-smooth",
                                                                  duration_s=2.0),
                             plant=plant, seed=1)
    ro.save_csv(tmp_path / "rig.csv", measured=True)
    out = tmp_path / "fit"
    code, text, err = _run(capsys, "--log", str(tmp_path / "rig.csv"), "--out", str(out),
                           "--budget", "12", "--batch", "12", "--params", "friction.viscous",
                           "--no-progress", "--no-figures")
    assert code == 0, err
    summary = json.loads((out / "fit_summary.json").read_text())
    viscous = summary["parameters"]["friction.viscous"]
    assert summary["model_mismatch"] and summary["residual_noise_ratio"] > 1.2
    assert viscous["verdict"] != "yes" and not viscous["identifiable"]
    assert "warning: model mismatch" in text and "hold only if the model is right" in text
    assert "friction.static" in [g["name"] for g in summary["not_fitted"][:2]]
    report = (out / "fit_report.md").read_text()
    assert "**Warning:** model mismatch" in report and "## Parameters not fitted" in report


@pytest.mark.slow  # a 2 s log, 24 replays of search, then the profiles (several hundred)
def test_coulomb_friction_in_its_valley_gets_a_profile_interval_holding_the_truth() -> None:
    """Coulomb friction fitted with the three branch friction scales, which multiply it:
    the logs fix the products only. The fit lands far from the true 30 N along the valley;
    its profile interval, the scales re-optimised at each Coulomb value, reaches the truth
    and is far wider than the +-1 % a local statistic gives."""
    plant = preset("paper-rig").replace(branches=[{"friction_scale": 1.1},
                                                  {"friction_scale": 1.4},
                                                  {"friction_scale": 0.7}])
    log, _ = _rig_log(get_scenario("random-smooth", duration_s=2.0), 1, "rig", plant)
    res = fit([log], ["friction.coulomb", "branches[*].friction_scale"], budget=24, batch=12,
              seed=0)
    conf = res.confidence
    i = conf.names.index("friction.coulomb")
    assert conf.valley[i] and conf.profiled[i]
    assert conf.low[i] <= 30.0 <= conf.high[i], (conf.low[i], conf.values[i], conf.high[i])
    assert conf.half_width_rel[i] > 0.1
    assert conf.profile_replays > 0
    assert not conf.identifiable[i] and conf.verdict(i).startswith("no: correlated with")


@pytest.mark.slow  # two closed-loop fits of a 2 s log, 12 replays of search each
def test_a_closed_loop_fit_is_conditional_only_when_the_model_misses_something(
        tmp_path: Path) -> None:
    """In closed loop even the right plant leaves residuals well above the sensor's noise
    (the loop turns the noise into motion no replay repeats); the mismatch margin is
    measured against the fitted plant's own noise floor instead. A right model's fit of
    the valve area is not conditional; with static friction 30 N where the model has
    42 N (left out of the fit) it is."""
    gains = tmp_path / "gains.json"
    hand_tuned("cooperative").save(gains)
    verdicts = {}
    for name, plant in (("right", preset("paper-rig")),
                        ("mismatched", preset("paper-rig").replace(
                            friction={"static": 30.0, "viscous": 110.0}))):
        log, _ = _rig_log(get_scenario("random-smooth", duration_s=2.0), 1, "rig", plant)
        res = fit([log], "valve.effective_area", mode="closed-loop", gains=str(gains),
                  budget=12, batch=12, seed=0)
        conf = res.confidence
        assert conf.noise_floor > 1.5  # the loop's own noise, far above the sensor's
        verdicts[name] = (conf.mismatch, conf.noise_ratio / conf.noise_floor,
                          conf.verdict(0))
    assert not verdicts["right"][0] and verdicts["right"][1] <= 1.2, verdicts
    assert verdicts["right"][2] != "yes, if the model is right", verdicts
    assert verdicts["mismatched"][0] and verdicts["mismatched"][1] > 1.2, verdicts
    assert verdicts["mismatched"][2] != "yes", verdicts
