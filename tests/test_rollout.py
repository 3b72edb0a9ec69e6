"""Tests of closed-loop rollouts: pneuma_gym.rollout.simulate, the Rollout record, the
compiled cost accumulators and the error messages."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from pneuma_gym import kinematics, scenarios
from pneuma_gym.controllers.config import CooperativeOptions, PIDOptions
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.controllers.protocol import PythonPID
from pneuma_gym.cost import CostWeights
from pneuma_gym.errors import ParameterError, ScenarioError, SimulationError
from pneuma_gym.params import preset
from pneuma_gym.rollout import Rollout, simulate

SHORT = scenarios.get_scenario("paper-heave", duration_s=1.0)
ROLL = scenarios.get_scenario("roll-pitch", duration_s=1.0)   # differential motion: nonzero sync


@pytest.fixture(scope="module")
def heave() -> dict[str, Rollout]:
    """Full paper-heave on paper-rig with the hand-tuned gains (~0.4 s for both)."""
    return {c: simulate(c, scenario="paper-heave", plant="paper-rig") for c in
            ("pid", "cooperative")}


@pytest.fixture(scope="module", params=["pid", "cooperative"])
def short(request) -> Rollout:
    return simulate(request.param, scenario=ROLL, plant="paper-rig", seed=2)


# ----------------------------------------------------------------- shapes and derived arrays


def test_shapes_are_consistent(short: Rollout) -> None:
    n = 1000
    assert short.t.shape == (n,) and short.p_line.shape == (n,)
    for name in ("demand", "pose_demand", "x", "v", "x_meas", "command", "spool", "p_cap",
                 "p_rod", "pose", "error", "pose_error"):
        assert getattr(short, name).shape == (n, 3), name
    np.testing.assert_array_equal(short.t, np.arange(n) * 1e-3)
    assert short.impact_speed.shape == (3,)
    assert np.all(np.isfinite(short.x)) and np.all(np.abs(short.command) <= 1.0)
    assert short.scenario == "roll-pitch" and short.seed == 2
    assert short.gains is not None and short.gains.controller == short.controller
    assert short.info["failed_at_s"] is None and not short.cost.failed


def test_demand_is_the_scenario_sampled(short: Rollout) -> None:
    dem = ROLL.sample(1e-3, radius=short.plant.geometry.radius)
    np.testing.assert_array_equal(short.demand, dem.legs)
    np.testing.assert_array_equal(short.pose_demand, dem.pose)


def test_pose_error_and_pair_errors(short: Rollout) -> None:
    a, b, h = kinematics.forward(short.x, short.plant.geometry.radius)
    np.testing.assert_array_equal(short.pose, np.stack([a, b, h], axis=1))
    np.testing.assert_array_equal(short.error, short.demand - short.x)
    np.testing.assert_array_equal(short.pose_error, short.pose_demand - short.pose)
    pe = short.pair_errors()
    e = short.demand - short.x
    for p, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        np.testing.assert_allclose(pe["average"][:, p], 0.5 * (e[:, i] + e[:, j]), atol=1e-15)
        np.testing.assert_allclose(pe["difference"][:, p], e[:, i] - e[:, j], atol=1e-15)
    eps_a, eps_d = short.cooperative_errors()
    np.testing.assert_allclose(eps_d, pe["difference"], atol=1e-15)
    np.testing.assert_allclose(eps_a, pe["average"], atol=1e-15)


def test_cost_parts_match_numpy_recomputation(short: Rollout) -> None:
    """The compiled accumulators against numpy on the recorded arrays (which hold the
    same samples: the state at the start of each tick and that tick's command)."""
    c = short.cost
    e = short.demand - short.x
    assert c.tracking_mm == pytest.approx(1e3 * np.mean(np.abs(e)), rel=1e-6)
    ed = short.pair_errors()["difference"]
    assert np.abs(ed).max() > 1e-4  # roll-pitch: the sync term is not trivially zero
    assert c.sync_mm == pytest.approx(1e3 * np.mean(np.abs(ed)), rel=1e-6)
    u = short.command
    assert c.effort == pytest.approx(np.mean(u * u), rel=1e-6)
    du = np.abs(np.diff(np.vstack([np.zeros(3), u]), axis=0))   # u_prev starts at 0
    assert c.chatter == pytest.approx(du.sum() / (3 * len(u)), rel=1e-6)
    assert c.end_stop_fraction == 0.0
    w = CostWeights()
    assert c.total == pytest.approx(w.tracking * c.tracking_mm + w.sync * c.sync_mm
                                    + w.effort * c.effort + w.chatter * c.chatter
                                    + w.end_stop * c.end_stop_fraction, rel=1e-12)


def test_cost_weights_change_total_not_parts() -> None:
    a = simulate("pid", scenario=SHORT, plant="ideal")
    b = simulate("pid", scenario=SHORT, plant="ideal",
                 weights=CostWeights(tracking=2.0, sync=0.0, chatter=0.0))
    assert b.cost.tracking_mm == a.cost.tracking_mm
    assert b.cost.total == pytest.approx(2.0 * a.cost.tracking_mm, rel=1e-12)


def test_cooperative_with_equal_loop_gains_is_a_per_cylinder_pi() -> None:
    """Kp_d = Kp_a and Ki_d = Ki_a make the cooperative controller (either combination)
    the PI on every cylinder, also under differential motion; the two differ only through
    their anti-windup rules, so that is switched off here."""
    pi = simulate("pid", (40.0, 20.0, 0.0), scenario=ROLL, plant="paper-rig",
                  options=PIDOptions(anti_windup=False))
    for combination in ("mean", "pinv"):
        co = simulate("cooperative", (40.0, 20.0, 40.0, 20.0), scenario=ROLL,
                      plant="paper-rig",
                      options=CooperativeOptions(combination=combination, anti_windup=False))
        np.testing.assert_allclose(co.x, pi.x, rtol=0, atol=1e-10)
        assert co.cost.total == pytest.approx(pi.cost.total, rel=1e-9)


# ----------------------------------------------------------------- determinism


def test_same_seed_bitwise_identical() -> None:
    a = simulate("cooperative", scenario=SHORT, plant="paper-rig", seed=11)
    b = simulate("cooperative", scenario=SHORT, plant="paper-rig", seed=11)
    for name in ("x", "v", "x_meas", "command", "spool", "p_cap", "p_rod", "p_line"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.cost == b.cost


def test_different_seed_different_noise() -> None:
    a = simulate("pid", scenario=SHORT, plant="paper-rig", seed=1)
    b = simulate("pid", scenario=SHORT, plant="paper-rig", seed=2)
    assert not np.array_equal(a.x_meas, b.x_meas)
    # noise of the order of the sensor's (20 um s.d.), not a different trajectory
    assert np.abs(a.x_meas - b.x_meas).mean() < 1e-4
    assert np.abs(a.x - b.x).max() < 1e-3


# ----------------------------------------------------------------- paper sanity (docs/model.md §11)


@pytest.mark.parametrize("controller", ["pid", "cooperative"])
def test_paper_heave_hand_tuned_settles_below_1mm(heave, controller: str) -> None:
    ro = heave[controller]
    assert not ro.cost.failed
    for t_check in (4.99, 9.99, 14.99, 19.99):
        k = round(t_check / 1e-3)
        assert ro.t[k] == pytest.approx(t_check)
        err = np.abs(ro.demand[k] - ro.x[k])
        assert np.all(err < 1e-3), (controller, t_check, err)
        # the demand changes 10 ms later (this is "just before a demand change")
        k_next = k + 10
        if k_next < len(ro.t):
            np.testing.assert_allclose(np.abs(ro.demand[k_next] - ro.demand[k]), 0.06)
            np.testing.assert_array_equal(ro.demand[k_next - 1], ro.demand[k])
    # and it did move the full +-30 mm
    assert ro.x.max() > 0.029 and ro.x.min() < -0.029


# ----------------------------------------------------------------- failure


def test_diverging_rollout_stops_with_finite_flagged_cost(diverging_plant) -> None:
    sc = scenarios.get_scenario("paper-heave", duration_s=2.0)
    ro = simulate("pid", scenario=sc, plant=diverging_plant)
    w = CostWeights()
    assert ro.cost.failed
    assert math.isfinite(ro.cost.total) and ro.cost.total >= w.failure_penalty
    assert len(ro.t) < 100                                 # stopped early
    t_fail = ro.info["failed_at_s"]
    assert t_fail == pytest.approx(ro.t[-1] + 0.001)
    done = t_fail / 2.0
    assert ro.cost.total == pytest.approx(w.failure_penalty * (2.0 - done))
    assert ro.x.shape == (len(ro.t), 3)


def test_diverging_rollout_raises_on_request(diverging_plant) -> None:
    sc = scenarios.get_scenario("paper-heave", duration_s=2.0)
    with pytest.raises(SimulationError, match=r"t = \d"):
        simulate("pid", scenario=sc, raise_on_failure=True, plant=diverging_plant)


def test_diverging_plugin_rollout_is_flagged_too(diverging_plant) -> None:
    sc = scenarios.get_scenario("paper-heave", duration_s=2.0)
    comp = simulate("pid", (40.0, 20.0, 0.3), scenario=sc, plant=diverging_plant)
    plug = simulate(PythonPID(40.0, 20.0, 0.3), scenario=sc, plant=diverging_plant)
    assert plug.cost.failed and plug.info == comp.info
    assert plug.cost.total == comp.cost.total
    np.testing.assert_array_equal(plug.x, comp.x)


# ----------------------------------------------------------------- recording


def test_record_every_subsamples_the_full_recording() -> None:
    sc = scenarios.get_scenario("paper-heave", duration_s=1.005)      # 1005 ticks: a partial block
    full = simulate("cooperative", scenario=sc, plant="paper-rig", seed=4)
    sub = simulate("cooperative", scenario=sc, plant="paper-rig", seed=4, record_every=10)
    assert len(full.t) == 1005 and len(sub.t) == 101
    for name in ("t", "demand", "pose_demand", "x", "v", "x_meas", "command", "spool",
                 "p_cap", "p_rod", "p_line"):
        np.testing.assert_array_equal(getattr(sub, name), getattr(full, name)[::10],
                                      err_msg=name)
    assert sub.cost == full.cost   # the cost runs every tick regardless of recording


@pytest.mark.parametrize("bad", [0, -1, 2.5])
def test_record_every_invalid(bad) -> None:
    with pytest.raises(ParameterError, match="record_every"):
        simulate("pid", scenario=SHORT, plant="ideal", record_every=bad)


def test_record_every_applies_to_plugins() -> None:
    ro = simulate(PythonPID(40.0, 20.0, 0.3), scenario=SHORT, plant="ideal", record_every=10)
    assert len(ro.t) == 100


# ----------------------------------------------------------------- files


def test_save_csv(short: Rollout, tmp_path) -> None:
    path = tmp_path / "ro.csv"
    short.save_csv(path)
    with path.open() as f:
        header = next(csv.reader(f))
    expected = ["t_s"]
    for c in (1, 2, 3):
        expected += [f"demand{c}_m", f"x{c}_m"]
    for n in ("alpha_rad", "beta_rad", "h_m"):
        expected += [f"{n}_demand", n]
    for c in (1, 2, 3):
        expected += [f"u{c}", f"p_cap{c}_pa", f"p_rod{c}_pa"]
    assert header == expected
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (len(short.t), len(expected))
    col = {n: data[:, i] for i, n in enumerate(header)}
    np.testing.assert_allclose(col["t_s"], short.t, rtol=1e-8)
    np.testing.assert_allclose(col["x2_m"], short.x[:, 1], rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(col["beta_rad"], short.pose[:, 1], rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(col["u3"], short.command[:, 2], rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(col["p_rod1_pa"], short.p_rod[:, 0], rtol=1e-8)


def test_save_npz(short: Rollout, tmp_path) -> None:
    path = tmp_path / "ro.npz"
    short.save_npz(path)
    with np.load(path) as z:
        keys = set(z.files)
        assert {"t", "demand", "pose_demand", "x", "v", "x_meas", "command", "spool", "p_cap",
                "p_rod", "p_line", "pose", "cost", "controller", "scenario",
                "gains"} <= keys
        np.testing.assert_array_equal(z["x"], short.x)
        np.testing.assert_array_equal(z["pose"], short.pose)
        np.testing.assert_array_equal(z["gains"], short.gains.values)
        np.testing.assert_array_equal(
            z["cost"], [short.cost.total, short.cost.tracking_mm, short.cost.sync_mm])
        assert str(z["controller"]) == short.controller
        assert str(z["scenario"]) == "roll-pitch"


# ----------------------------------------------------------------- metrics


METRIC_KEYS = ["x1", "x2", "x3", "h", "alpha", "beta", "avg_A", "avg_B", "avg_C", "diff_A",
               "diff_B", "diff_C"]


def test_metrics_keys_and_values(heave) -> None:
    m = heave["pid"].metrics()
    assert sorted(m) == sorted(METRIC_KEYS)
    for name in METRIC_KEYS:
        for key in ("iae", "ise", "itae", "rms", "max_abs", "steady_state_error"):
            assert math.isfinite(m[name][key]) and m[name][key] >= 0, (name, key)
    for name in ("x1", "x2", "x3", "h"):        # the four square-wave steps
        assert m[name]["n_steps"] == 4 and m[name]["n_unsettled"] == 0
        for key in ("rise_time_s", "settling_time_s", "overshoot_pct"):
            assert math.isfinite(m[name][key]), (name, key)
        assert 0 < m[name]["settling_time_s"] < 5.0
    for name in ("alpha", "beta", "avg_A", "diff_B"):   # no step analysis
        assert m[name]["n_steps"] == 0 and math.isnan(m[name]["settling_time_s"])
    # h error from the rollout arrays
    assert m["h"]["max_abs"] == pytest.approx(np.abs(heave["pid"].pose_error[:, 2]).max())


def test_metrics_settling_inf_only_when_not_settled(heave) -> None:
    sluggish = simulate("pid", (1.0, 0.1, 1e-4), scenario=scenarios.get_scenario("paper-heave",
                        duration_s=2.0), plant="paper-rig")
    m = sluggish.metrics()
    assert m["x1"]["n_unsettled"] == 1 and m["x1"]["settling_time_s"] == math.inf
    for ro in (sluggish, *heave.values()):
        for name, v in ro.metrics().items():
            if v["n_steps"] > 0:
                assert (v["settling_time_s"] == math.inf) == (v["n_unsettled"] > 0), name


# ----------------------------------------------------------------- errors


def test_unknown_controller_name() -> None:
    with pytest.raises(ValueError, match=r"unknown controller 'pdi'.*did you mean 'pid'"):
        simulate("pdi", scenario=SHORT)
    with pytest.raises(ParameterError, match="plug-in object"):
        simulate(42, scenario=SHORT)


def test_wrong_number_of_gains() -> None:
    with pytest.raises(ParameterError, match=r"need 3 values \(Kp, Ki, Kd\), got shape \(2,\)"):
        simulate("pid", (1.0, 2.0), scenario=SHORT)
    with pytest.raises(ParameterError, match=r"need 12 values"):
        simulate("cooperative", (1.0, 2.0, 3.0, 4.0), layout="per-loop", scenario=SHORT)


def test_gains_for_the_wrong_controller() -> None:
    with pytest.raises(ParameterError, match=r"gains are for the 'pid' controller"):
        simulate("cooperative", GainSet("pid", "shared", (40.0, 20.0, 0.3)), scenario=SHORT)
    with pytest.raises(ParameterError, match=r"unknown cooperative/shared gain 'Kp'"):
        simulate("cooperative", {"Kp": 40.0, "Ki": 20.0, "Kd": 0.3}, scenario=SHORT)
    with pytest.raises(ParameterError, match="takes CooperativeOptions"):
        simulate("cooperative", options=PIDOptions(), scenario=SHORT)


def test_gains_from_json_path(tmp_path) -> None:
    path = tmp_path / "g.json"
    GainSet("pid", "shared", (40.0, 20.0, 0.3)).save(path)
    a = simulate("pid", path, scenario=SHORT, plant="ideal")
    b = simulate("pid", (40.0, 20.0, 0.3), scenario=SHORT, plant="ideal")
    np.testing.assert_array_equal(a.x, b.x)
    with pytest.raises(ParameterError, match="'pid' controller"):
        simulate("cooperative", path, scenario=SHORT)


def test_unknown_scenario_suggests() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'paper-heav'.*"
                                            r"did you mean 'paper-heave'"):
        simulate("pid", scenario="paper-heav")
    assert issubclass(ScenarioError, ValueError)


def test_unknown_plant_preset_suggests() -> None:
    with pytest.raises(ValueError, match=r"unknown plant preset 'paper_rig'.*"
                                         r"did you mean 'paper-rig'"):
        simulate("pid", scenario=SHORT, plant="paper_rig")


def test_unknown_layout_and_option_values() -> None:
    with pytest.raises(ParameterError, match="did you mean 'per-loop'"):
        simulate("pid", layout="per_loop", scenario=SHORT)
    with pytest.raises(ParameterError, match="did you mean 'pinv'"):
        simulate("cooperative", options=CooperativeOptions(combination="pinvv"),
                 scenario=SHORT)


def test_rollout_names_the_plant_as_it_was_given(tmp_path) -> None:
    """The plant's name comes from what simulate() was given (shown in figure titles): a
    parameter set equal to a preset is still "custom", a TOML file is named by its stem."""
    from pneuma_gym.params import save

    scen = scenarios.get_scenario("paper-heave", duration_s=0.05)
    assert simulate("pid", scenario=scen, plant="paper-rig").plant_name == "paper-rig"
    assert simulate("pid", scenario=scen, plant=preset("ideal")).plant_name == "custom"
    save(preset("ideal"), tmp_path / "bench-rig.toml")
    ro = simulate("pid", scenario=scen, plant=tmp_path / "bench-rig.toml")
    assert ro.plant_name == "bench-rig"
