"""Tests of pneuma_gym.scenarios (demand trajectories)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pneuma_gym import kinematics as kin
from pneuma_gym import scenarios as sc
from pneuma_gym.errors import ScenarioError

DT = 0.001


def _at(demand: sc.Demand, t: float) -> int:
    k = round(t / demand.dt)
    assert demand.t[k] == pytest.approx(t, abs=1e-12)
    return k


# ----------------------------------------------------------------- registry


def test_registry_names() -> None:
    names = sc.list_scenarios()
    for expected in [
        "paper-heave", "paper-single-0.1", "paper-single-0.3", "paper-single-0.5",
        "heave-sine", "roll-pitch", "steps", "multisine", "random-smooth",
    ]:  # fmt: skip
        assert expected in names
    assert names == list(sc.SCENARIOS)
    for name in names:
        s = sc.get_scenario(name)
        assert s.name == name and s.description and s.source
        assert s.space in sc.SPACES


@pytest.mark.parametrize("name", sc.list_scenarios())
def test_every_named_scenario_samples_within_30mm(name: str) -> None:
    d = sc.get_scenario(name).sample(DT)
    s = sc.get_scenario(name)
    assert len(d) == round(s.duration_s / DT)
    assert d.t.shape == (len(d),) and d.legs.shape == (len(d), 3) and d.pose.shape == (len(d), 3)
    np.testing.assert_array_equal(d.t, np.arange(len(d)) * DT)
    limit = 0.045 if name == "random-smooth" else 0.03
    assert np.abs(d.legs).max() <= limit + 1e-12
    # legs and pose are consistent through the kinematics
    np.testing.assert_allclose(kin.inverse(*d.pose.T), d.legs, atol=1e-12)
    assert d.scenario == name and d.dt == DT and d.radius == kin.DEFAULT_RADIUS


def test_unknown_scenario_suggests() -> None:
    with pytest.raises(ScenarioError, match=r"did you mean 'paper-heave'\?.*valid choices:"):
        sc.get_scenario("paper-heav")


def test_registry_is_read_only() -> None:
    with pytest.raises(TypeError):
        sc.SCENARIOS["x"] = sc.get_scenario("steps")  # type: ignore[index]


# ----------------------------------------------------------------- paper scenarios


def test_paper_heave_values() -> None:
    d = sc.get_scenario("paper-heave").sample(DT)
    assert d.t[0] == 0.0 and len(d) == 20_000
    np.testing.assert_array_equal(d.legs[0], [0.03] * 3)  # 0 -> +30 mm step at t = 0
    np.testing.assert_array_equal(d.legs[_at(d, 1.0)], [0.03] * 3)
    np.testing.assert_array_equal(d.legs[_at(d, 4.999)], [0.03] * 3)
    np.testing.assert_array_equal(d.legs[_at(d, 5.0)], [-0.03] * 3)
    np.testing.assert_array_equal(d.legs[_at(d, 6.0)], [-0.03] * 3)
    np.testing.assert_array_equal(d.legs[_at(d, 10.0)], [0.03] * 3)
    np.testing.assert_array_equal(d.legs[_at(d, 15.0)], [-0.03] * 3)
    np.testing.assert_array_equal(d.legs[-1], [-0.03] * 3)
    # legs equal h exactly, alpha = beta = 0 (Sec. 5.2: "the same as the demand h signal")
    np.testing.assert_array_equal(d.legs, np.repeat(d.pose[:, 2:3], 3, axis=1))
    np.testing.assert_array_equal(d.pose[:, :2], 0.0)
    # exactly four switches, at 5, 10, 15 s (plus the start)
    switches = d.t[1:][np.diff(d.legs[:, 0]) != 0]
    np.testing.assert_allclose(switches, [5.0, 10.0, 15.0], atol=1e-12)


def test_paper_heave_coarse_dt_switch_times() -> None:
    # With dt = 0.1 s (5 / 0.1 is not exact in binary), the switch still lands on t = 5 s.
    d = sc.get_scenario("paper-heave").sample(0.1)
    assert len(d) == 200
    assert d.legs[49, 0] == 0.03 and d.legs[50, 0] == -0.03 and d.legs[100, 0] == 0.03


@pytest.mark.parametrize(("freq", "duration"), [(0.1, 20.0), (0.3, 10.0), (0.5, 10.0)])
def test_paper_single_cylinder(freq: float, duration: float) -> None:
    s = sc.get_scenario(f"paper-single-{freq:g}")
    assert s.space == "legs" and s.duration_s == duration
    d = s.sample(DT)
    np.testing.assert_array_equal(d.legs[:, 1:], 0.0)
    assert d.legs[0, 0] == 0.03
    # switches at the first sample at or after each half period (1/0.6 s is off the grid)
    for j, sign in [(1, -1.0), (2, 1.0), (3, -1.0)]:
        k = math.ceil(j * 0.5 / freq / DT - 1e-6)
        assert d.legs[k - 1, 0] == -sign * 0.03 and d.legs[k, 0] == sign * 0.03
    # pose from forward kinematics: h = x1/3, alpha = 0, beta from Eq. 10
    np.testing.assert_allclose(d.pose[:, 2], d.legs[:, 0] / 3, atol=1e-17)
    np.testing.assert_array_equal(d.pose[:, 0], 0.0)
    beta = np.arctan(-2 * 0.03 / (3 * kin.DEFAULT_RADIUS))
    assert d.pose[0, 1] == pytest.approx(beta, abs=1e-15)


def test_other_named_scenarios_values() -> None:
    d = sc.get_scenario("heave-sine").sample(DT)
    k = _at(d, 1.25)  # quarter period of 0.2 Hz
    np.testing.assert_allclose(d.legs[k], [0.03] * 3, atol=1e-15)
    d = sc.get_scenario("steps").sample(DT)
    levels = [d.pose[_at(d, t), 2] for t in (1.0, 3.0, 5.0, 7.0, 9.0)]
    np.testing.assert_allclose(levels, [0.0, 0.02, -0.01, 0.03, 0.0], atol=1e-17)
    assert d.pose[_at(d, 2.0), 2] == 0.02 and d.pose[_at(d, 1.999), 2] == 0.0
    d = sc.get_scenario("roll-pitch").sample(DT)
    assert np.abs(d.pose[:, :2]).max() == pytest.approx(math.radians(12), rel=1e-6)
    assert np.std(d.legs[:, 0] - d.legs[:, 1]) > 0.005  # really differential
    np.testing.assert_array_equal(d.pose[:, 2], 0.0)
    d = sc.get_scenario("multisine").sample(DT)
    np.testing.assert_array_equal(d.pose[0], 0.0)
    assert all(np.std(d.pose[:, i]) > 0 for i in range(3))


# ----------------------------------------------------------------- overrides, radius


def test_override_duration_and_params() -> None:
    d = sc.get_scenario("paper-heave", duration_s=40).sample(DT)
    assert len(d) == 40_000
    assert d.legs[_at(d, 25.0), 0] == -0.03 and d.legs[_at(d, 30.0), 0] == 0.03
    d = sc.get_scenario("paper-heave", amplitude=0.02, frequency_hz=0.2).sample(DT)
    assert d.legs[0, 0] == 0.02 and d.legs[_at(d, 2.5), 0] == -0.02
    # the registry entry is unchanged
    assert sc.get_scenario("paper-heave").duration_s == 20.0
    assert "overridden" in sc.get_scenario("paper-heave", duration_s=40).description


def test_unknown_override_lists_valid_keys() -> None:
    with pytest.raises(ScenarioError, match=r"'duraton_s'.*did you mean 'duration_s'.*amplitude"):
        sc.get_scenario("paper-heave", duraton_s=40)
    with pytest.raises(ScenarioError, match=r"valid choices: .*seed"):
        sc.get_scenario("random-smooth", sed=3)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"duration_s": -1.0}, "duration_s must be > 0"),
        ({"frequency_hz": 0.0}, "frequency_hz must be > 0"),
        ({"amplitude": "big"}, "amplitude must be a number"),
        ({"channels": "z"}, r"unknown pose channel 'z'"),
    ],
)
def test_bad_override_values(overrides: dict, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        sc.get_scenario("paper-heave", **overrides)


def test_radius_is_used_for_pose_scenarios() -> None:
    s = sc.get_scenario("roll-pitch")
    d1 = s.sample(0.01)
    d2 = s.sample(0.01, radius=0.12)
    np.testing.assert_array_equal(d1.pose, d2.pose)
    np.testing.assert_allclose(d2.legs, kin.inverse(*d2.pose.T, radius=0.12), atol=1e-15)
    assert np.abs(d2.legs).max() > np.abs(d1.legs).max() * 1.3
    assert d2.radius == 0.12


def test_sample_count_and_dt_validation() -> None:
    s = sc.get_scenario("steps")
    assert len(s.sample(0.003)) == round(10.0 / 0.003)
    with pytest.raises(ScenarioError, match="dt must be > 0"):
        s.sample(0.0)
    with pytest.raises(ScenarioError, match="no sample"):
        s.sample(100.0)


# ----------------------------------------------------------------- validation


def test_stroke_rejection_message() -> None:
    s = sc.square_wave(0.06, 0.5, 4.0, space="legs", channels="x2", name="too-big")
    with pytest.raises(ScenarioError) as info:
        s.sample(0.01)
    msg = str(info.value)
    assert "'too-big'" in msg
    assert "leg 2" in msg
    assert "+60.00 mm" in msg
    assert "t = 0 s" in msg
    assert "by 10.00 mm" in msg
    assert "+-50.00 mm" in msg


def test_margin_and_stroke_limit() -> None:
    s = sc.get_scenario("paper-heave")
    s.sample(0.01, margin_m=0.02)  # 30 mm <= 50 - 20 mm: fine, also exactly at the limit
    with pytest.raises(ScenarioError, match=r"leg 1 demand -30.00 mm at t = 0 s.*by 1.00 mm"):
        sc.get_scenario("paper-heave", amplitude=-0.03).sample(0.01, margin_m=0.021)
    with pytest.raises(ScenarioError, match="exceeds the limit"):
        s.sample(0.01, stroke_limit_m=0.025)
    with pytest.raises(ScenarioError, match="leaves no stroke"):
        s.sample(0.01, margin_m=0.05)


def test_first_violation_time_is_reported() -> None:
    s = sc.sine(0.06, 0.25, 4.0, space="legs", channels="x3")
    # 60 mm sin crosses 50 mm at t = asin(5/6) / (2 pi 0.25) = 0.6270 s
    with pytest.raises(ScenarioError, match=r"leg 3 demand \+50\.\d\d mm at t = 0\.63 s"):
        s.sample(0.01)


def test_non_finite_demand_raises() -> None:
    t = np.array([0.0, 1.0, 2.0])
    vals = np.zeros((3, 3))
    vals[1, 2] = np.nan
    with pytest.raises(ScenarioError, match=r"h is not finite at index 1"):
        sc.from_arrays(t, vals, "pose")
    # a generator producing inf is caught at sample time
    bad = sc.Scenario(
        name="inf", description="d", source="s", duration_s=1.0, space="legs",
        generator=lambda t, **_: np.where(t[:, None] > 0.5, np.inf, 0.0) * np.ones((1, 3)),
    )
    with pytest.raises(ScenarioError, match=r"'inf': demand is not finite: x1 = inf at t = 0.51"):
        bad.sample(0.01)
    # a pose at 90 deg tilt has no finite legs
    with pytest.raises(ScenarioError, match=r"stroke|not finite"):
        sc.sine(math.pi / 2, 0.25, 2.0, channels="alpha").sample(1.0)


def test_demand_is_read_only() -> None:
    d = sc.get_scenario("steps").sample(0.1)
    with pytest.raises(ValueError, match="read-only"):
        d.legs[0, 0] = 1.0
    with pytest.raises(AttributeError):
        d.dt = 0.5  # type: ignore[misc]


# ----------------------------------------------------------------- random-smooth


def test_random_smooth_deterministic_and_seed_dependent() -> None:
    a = sc.get_scenario("random-smooth", seed=3).sample(DT)
    b = sc.get_scenario("random-smooth", seed=3).sample(DT)
    c = sc.get_scenario("random-smooth", seed=4).sample(DT)
    np.testing.assert_array_equal(a.legs, b.legs)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert np.abs(a.pose - c.pose).max() > 1e-3
    # analytic in t: a coarser grid hits the same values; a longer run extends it
    coarse = sc.get_scenario("random-smooth", seed=3).sample(0.01)
    np.testing.assert_allclose(coarse.pose, a.pose[::10], atol=1e-15)
    longer = sc.get_scenario("random-smooth", seed=3, duration_s=40).sample(DT)
    np.testing.assert_array_equal(longer.pose[: len(a)], a.pose)


def test_random_smooth_distribution() -> None:
    d = sc.random_smooth(seed=11, duration_s=30.0).sample(0.01)
    np.testing.assert_array_equal(d.pose[0], 0.0)  # faded in from the level pose
    assert np.abs(d.pose[:, 2]).max() <= 0.02
    assert np.abs(d.pose[:, :2]).max() <= math.radians(10)
    assert np.abs(d.pose[:, 2]).max() > 0.005  # not degenerate
    # smooth: nothing above the cut-off (0.5 Hz) beyond the fade-in's leakage
    spec = np.abs(np.fft.rfft(d.pose[300:, 2] * np.hanning(len(d) - 300)))
    freqs = np.fft.rfftfreq(len(d) - 300, 0.01)
    assert spec[freqs > 1.0].max() < 1e-3 * spec.max()


def test_random_smooth_is_scaled_into_the_workspace() -> None:
    # Amplitudes whose worst case would leave +-45 mm are scaled down by one factor.
    big = sc.get_scenario(
        "random-smooth", seed=5, h_amplitude_m=0.04, tilt_amplitude_rad=math.radians(20)
    )
    for seed in range(5):
        d = big.with_overrides(seed=seed).sample(0.01)
        assert np.abs(d.legs).max() <= 0.045 + 1e-12
    tight = sc.get_scenario("random-smooth", leg_bound_m=0.01).sample(0.01)
    assert np.abs(tight.legs).max() <= 0.01 + 1e-12


def test_seed_split() -> None:
    assert sc.seed_split(0) == "train" and sc.seed_split(999) == "train"
    assert sc.seed_split(1000) == "eval" and sc.seed_split(12345) == "eval"
    with pytest.raises(ScenarioError):
        sc.seed_split(-1)
    with pytest.raises(ScenarioError, match="seed must be an integer"):
        sc.get_scenario("random-smooth", seed=1.5)


# ----------------------------------------------------------------- constructors


def test_square_and_sine_constructors() -> None:
    s = sc.square_wave(math.radians(5), 0.5, 4.0, channels=("alpha", "beta"), offset=0.01)
    d = s.sample(0.01)
    np.testing.assert_allclose(d.pose[0], [0.01 + math.radians(5)] * 2 + [0.0])
    np.testing.assert_allclose(d.pose[100, :2], 0.01 - math.radians(5))
    s = sc.sine(0.01, 1.0, 2.0, space="legs", phase_rad=math.pi / 2)
    d = s.sample(0.01)
    np.testing.assert_allclose(d.legs[0], [0.01] * 3)  # all legs by default in leg space
    np.testing.assert_allclose(d.legs[50], [-0.01] * 3, atol=1e-15)
    with pytest.raises(ScenarioError, match=r"unknown legs channel 'h'.*valid choices: x1"):
        sc.sine(0.01, 1.0, 2.0, space="legs", channels="h")
    with pytest.raises(ScenarioError, match="unknown scenario space 'joint'"):
        sc.sine(0.01, 1.0, 2.0, space="joint")  # type: ignore[arg-type]


def test_multisine_and_steps_constructors() -> None:
    s = sc.multisine([("x1", 0.01, 1.0), {"channel": "x2", "amplitude": 0.02,
                                          "frequency_hz": 0.5, "phase_rad": 0.5}], 2.0,
                     space="legs")
    d = s.sample(0.01)
    t = d.t
    np.testing.assert_allclose(d.legs[:, 0], 0.01 * np.sin(2 * np.pi * t), atol=1e-16)
    np.testing.assert_allclose(d.legs[:, 1], 0.02 * np.sin(np.pi * t + 0.5), atol=1e-16)
    np.testing.assert_array_equal(d.legs[:, 2], 0.0)
    s = sc.steps([0.01, -0.01], 0.5, space="legs", channels="x3")
    assert s.duration_s == 1.0
    d = s.sample(0.1)
    np.testing.assert_array_equal(d.legs[:, 2], [0.01] * 5 + [-0.01] * 5)
    with pytest.raises(ScenarioError, match="levels must hold"):
        sc.steps([], 1.0)


def test_from_arrays_interpolates() -> None:
    s = sc.from_arrays([0.0, 1.0, 3.0], [[0, 0, 0], [0.01, 0.02, 0.0], [0.0, 0.0, 0.03]], "legs")
    assert s.duration_s == 3.0
    d = s.sample(0.5)
    np.testing.assert_allclose(d.t, [0, 0.5, 1.0, 1.5, 2.0, 2.5])
    np.testing.assert_allclose(d.legs[1], [0.005, 0.01, 0.0])
    np.testing.assert_allclose(d.legs[4], [0.005, 0.01, 0.015])
    # beyond the data the last value is held
    d = s.with_overrides(duration_s=4.0).sample(0.5)
    np.testing.assert_allclose(d.legs[-1], [0.0, 0.0, 0.03])


@pytest.mark.parametrize(
    ("t", "match"),
    [
        ([0.0, 1.0, 1.0], r"strictly increasing: t = 1.0 s at index 2 follows"),
        ([0.0, 2.0, 1.0], "strictly increasing"),
        ([0.5, 1.0, 2.0], "must start at 0 s"),
        ([0.0, np.nan, 2.0], "time is not finite"),
    ],
)
def test_from_arrays_time_errors(t: list, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        sc.from_arrays(t, np.zeros((3, 3)), "pose")


def test_from_arrays_shape_errors() -> None:
    with pytest.raises(ScenarioError, match=r"shape \(3, 3\)"):
        sc.from_arrays([0, 1, 2], np.zeros((3, 2)), "pose")
    with pytest.raises(ScenarioError, match="M >= 2"):
        sc.from_arrays([0.0], np.zeros((1, 3)), "pose")


# ----------------------------------------------------------------- CSV, TOML


@pytest.mark.parametrize("space", ["legs", "pose"])
def test_csv_round_trip(tmp_path: Path, space: str) -> None:
    original = sc.get_scenario("random-smooth", seed=7, duration_s=5.0).sample(0.01)
    path = tmp_path / "demand.csv"
    original.to_csv(path, space=space)  # type: ignore[arg-type]
    header = path.read_text().splitlines()[0]
    assert header == ("t,x1,x2,x3" if space == "legs" else "t,alpha,beta,h")
    s = sc.from_csv(path)
    assert s.space == space and s.name == "demand" and s.duration_s == pytest.approx(5.0)
    again = s.sample(0.01)
    assert len(again) == len(original)
    np.testing.assert_array_equal(again.t, original.t)
    np.testing.assert_allclose(again.legs, original.legs, rtol=0, atol=1e-15)
    np.testing.assert_allclose(again.pose, original.pose, rtol=0, atol=1e-15)
    # and onto a finer grid: linear interpolation between the samples
    fine = s.sample(0.005)
    mid = 0.5 * (original.legs[:-1] + original.legs[1:])
    atol = 1e-15 if space == "legs" else 1e-7
    np.testing.assert_allclose(fine.legs[1:-1:2], mid, rtol=0, atol=atol)


def test_csv_with_comments_and_spaces(tmp_path: Path) -> None:
    path = tmp_path / "p.csv"
    path.write_text("# my demand\nt, alpha, beta, h\n\n0, 0, 0, 0\n2, 0, 0, 0.02\n")
    d = sc.from_csv(path, space="pose").sample(0.5)
    np.testing.assert_allclose(d.legs[:, 0], [0.0, 0.005, 0.01, 0.015])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("time,x1,x2,x3\n0,0,0,0\n1,0,0,0\n", r"line 1: header 'time,x1,x2,x3' is not 't,alpha"),
        ("t,x1,x2\n0,0,0\n1,0,0\n", "header"),
        ("t,x1,x2,x3\n0,0,0,0\n1,0,0\n", "line 3: expected 4 values, got 3"),
        ("t,x1,x2,x3\n0,0,0,0\n1,0,abc,0\n", r"line 3, column 'x2': 'abc' is not a number"),
        ("t,x1,x2,x3\n0,0,0,0\n2,0,0,0\n1,0,0,0\n", r"strictly increasing.*line 4"),
        ("t,x1,x2,x3\n0,0,0,0\n1,0,nan,0\n", r"x2 is not finite at .*line 3"),
        ("t,x1,x2,x3\n0,0,0,0\n", "at least 2 data rows"),
        ("", "empty file"),
    ],
)
def test_csv_errors(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        sc.from_csv(path)


def test_csv_space_mismatch_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "legs.csv"
    path.write_text("t,x1,x2,x3\n0,0,0,0\n1,0,0,0\n")
    with pytest.raises(ScenarioError, match="space='pose' was requested"):
        sc.from_csv(path, space="pose")
    with pytest.raises(ScenarioError, match="does not exist"):
        sc.from_csv(tmp_path / "nope.csv")


def test_csv_leaving_stroke_is_rejected_at_sample(tmp_path: Path) -> None:
    path = tmp_path / "far.csv"
    path.write_text("t,x1,x2,x3\n0,0,0,0\n1,0.08,0,0\n")
    s = sc.from_csv(path)
    # the row beyond the stroke is named by its line and column, with the valid range
    with pytest.raises(ScenarioError, match=r"far.csv, line 3, column 'x1': 0.08 m is beyond "
                                            r"the stroke; the valid range is \[-0.05, 0.05\] m"):
        s.sample(0.01)


def test_toml_square(tmp_path: Path) -> None:
    path = tmp_path / "sq.toml"
    path.write_text(
        'type = "square"\nchannels = ["h"]\namplitude_m = 0.03\nfrequency_hz = 0.1\n'
        "duration_s = 20.0\n"
    )
    s = sc.from_toml(path)
    assert s.name == "sq"
    np.testing.assert_array_equal(
        s.sample(DT).legs, sc.get_scenario("paper-heave").sample(DT).legs
    )


def test_toml_other_types(tmp_path: Path) -> None:
    (tmp_path / "tilt.toml").write_text(
        'type = "sine"\nchannels = "beta"\namplitude_deg = 10.0\nfrequency_hz = 0.25\n'
        'duration_s = 4.0\nname = "beta-sine"\n'
    )
    s = sc.from_toml(tmp_path / "tilt.toml")
    assert s.name == "beta-sine"
    assert s.sample(0.01).pose[100, 1] == pytest.approx(math.radians(10))
    (tmp_path / "n.toml").write_text('type = "named"\nscenario = "random-smooth"\nseed = 1001\n')
    np.testing.assert_array_equal(
        sc.from_toml(tmp_path / "n.toml").sample(0.1).pose,
        sc.get_scenario("random-smooth", seed=1001).sample(0.1).pose,
    )
    (tmp_path / "d.csv").write_text("t,x1,x2,x3\n0,0,0,0\n1,0.01,0,0\n")
    (tmp_path / "c.toml").write_text('type = "csv"\npath = "d.csv"\n')
    assert sc.from_toml(tmp_path / "c.toml").sample(0.5).legs[1, 0] == pytest.approx(0.005)
    (tmp_path / "m.toml").write_text(
        'type = "multisine"\nduration_s = 2.0\n'
        'components = [{channel = "h", amplitude = 0.01, frequency_hz = 0.5}]\n'
    )
    assert sc.from_toml(tmp_path / "m.toml").sample(0.5).pose[1, 2] == pytest.approx(0.01)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('amplitude = 0.01\n', "missing key 'type'"),
        ('type = "sqare"\n', r"unknown scenario type 'sqare' \(did you mean 'square'\?\)"),
        ('type = "square"\namplitude = 0.01\nfrequency_hz = 1\nduration_s = 1\nfreq = 2\n',
         r"unknown key for type 'square' 'freq'.*valid choices:.*frequency_hz"),
        ('type = "square"\namplitude = 0.01\n', r"needs key\(s\) frequency_hz, duration_s"),
        ('type = "square"\namplitude_deg = 5\nfrequency_hz = 1\nduration_s = 1\n',
         "amplitude_deg does not fit channels h"),
        ('type = "named"\nscenario = "paper-heave"\nbogus = 1\n', "unknown override"),
        ("type = [\n", "not valid TOML"),
    ],
)
def test_toml_errors(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        sc.from_toml(path)


def test_resolve(tmp_path: Path) -> None:
    assert sc.resolve("steps") is sc.get_scenario("steps")
    s = sc.resolve("paper-heave", duration_s=5.0)
    assert s.duration_s == 5.0
    assert sc.resolve(s) is s
    path = tmp_path / "a.csv"
    sc.get_scenario("steps").sample(0.5).to_csv(path)
    assert sc.resolve(str(path)).space == "legs"
    with pytest.raises(ScenarioError, match="must be a name"):
        sc.resolve(3)  # type: ignore[arg-type]


# ----------------------------------------------------------------- differential motion


def test_roll_and_pitch_values() -> None:
    r = kin.DEFAULT_RADIUS
    d = sc.get_scenario("roll").sample(DT)
    k = _at(d, 1.25)  # quarter period of 0.2 Hz: alpha at its peak
    assert d.pose[k, 0] == pytest.approx(math.radians(12), rel=1e-12)
    np.testing.assert_array_equal(d.pose[:, 1:], 0.0)
    np.testing.assert_array_equal(d.legs[:, 0], 0.0)  # leg 1 sits on the roll axis
    np.testing.assert_allclose(d.legs[:, 1], -d.legs[:, 2], atol=1e-17)
    assert d.legs[k, 1] == pytest.approx(0.5 * math.sqrt(3) * r * math.tan(math.radians(12)))
    d = sc.get_scenario("pitch").sample(DT)
    k = _at(d, 1.25)
    assert d.pose[k, 1] == pytest.approx(math.radians(10), rel=1e-12)
    np.testing.assert_array_equal(d.pose[:, [0, 2]], 0.0)
    assert d.legs[k, 0] == pytest.approx(-r * math.tan(math.radians(10)))
    np.testing.assert_allclose(d.legs[:, 1], d.legs[:, 2], atol=1e-17)
    np.testing.assert_allclose(d.legs.sum(axis=1), 0.0, atol=1e-15)  # pure tilt: h = 0


def test_pitch_square_values() -> None:
    d = sc.get_scenario("pitch-square").sample(DT)
    beta = math.radians(8)
    assert d.pose[0, 1] == beta and d.pose[_at(d, 2.499), 1] == beta
    assert d.pose[_at(d, 2.5), 1] == -beta and d.pose[_at(d, 5.0), 1] == beta
    np.testing.assert_array_equal(np.unique(d.pose[:, 1]), [-beta, beta])
    np.testing.assert_array_equal(d.pose[:, [0, 2]], 0.0)
    assert d.legs[0, 0] == pytest.approx(-kin.DEFAULT_RADIUS * math.tan(beta), rel=1e-12)


def test_roll_heave_values_and_overrides() -> None:
    d = sc.get_scenario("roll-heave").sample(DT)
    k = _at(d, 1.0)  # quarter period of the 0.25 Hz roll
    assert d.pose[k, 0] == pytest.approx(math.radians(8), rel=1e-12)
    assert d.pose[_at(d, 2.5), 2] == pytest.approx(0.015, rel=1e-12)  # quarter of 0.1 Hz
    np.testing.assert_array_equal(d.pose[:, 1], 0.0)
    np.testing.assert_array_equal(d.pose[0], 0.0)
    # heave moves all legs together, roll moves legs 2 and 3 against each other
    np.testing.assert_allclose(d.legs[:, 0], d.pose[:, 2], atol=1e-17)
    np.testing.assert_allclose(d.legs[:, 1] + d.legs[:, 2], 2 * d.pose[:, 2], atol=1e-15)
    p = sc.get_scenario("roll-heave", tilt_channel="beta", h_amplitude_m=0.0).sample(DT)
    np.testing.assert_array_equal(p.pose[:, [0, 2]], 0.0)
    assert np.abs(p.pose[:, 1]).max() == pytest.approx(math.radians(8), rel=1e-6)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"tilt_channel": "gamma"}, r"unknown tilt_channel 'gamma'.*valid choices: alpha, beta"),
        ({"tilt_frequency_hz": 0.0}, "tilt_frequency_hz must be > 0"),
        ({"h_frequency_hz": -1.0}, "h_frequency_hz must be > 0"),
        ({"h_amplitude_m": float("nan")}, "h_amplitude_m must be finite"),
        ({"tilt_amplitude_rad": "big"}, "tilt_amplitude_rad must be a number"),
    ],
)
def test_roll_heave_bad_parameters(overrides: dict, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        sc.get_scenario("roll-heave", **overrides)


def test_tilt_heave_needs_pose_space() -> None:
    base = sc.get_scenario("roll-heave")
    with pytest.raises(ScenarioError, match="tilt-heave generator works in pose space"):
        sc.Scenario(name="x", description="x", source="x", duration_s=1.0, space="legs",
                    generator=base.generator, params=dict(base.params))
