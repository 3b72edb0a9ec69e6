"""Tests of pneuma_gym.metrics (docs/model.md section 11)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from pneuma_gym.controllers.cooperative_errors import cooperative_errors
from pneuma_gym.metrics import (
    StepInfo,
    iae,
    ise,
    itae,
    max_abs,
    pair_errors,
    rms,
    segment_steps,
    signal_metrics,
    step_info,
    step_metrics,
    summarize_steps,
)


def _second_order(zeta: float, wn: float, t: np.ndarray) -> np.ndarray:
    sys = control.tf([wn**2], [1.0, 2.0 * zeta * wn, wn**2])
    resp = control.step_response(sys, t)
    return np.asarray(resp.outputs, dtype=float)


# --------------------------------------------------------------------------- integrals


@pytest.mark.parametrize("c", [0.3, -0.3])
def test_integrals_of_constant_error(c: float) -> None:
    T = 2.5
    t = np.linspace(0.0, T, 101)
    e = np.full_like(t, c)
    assert iae(t, e) == pytest.approx(abs(c) * T, rel=1e-12)
    assert ise(t, e) == pytest.approx(c**2 * T, rel=1e-12)
    assert itae(t, e) == pytest.approx(abs(c) * T**2 / 2, rel=1e-12)
    assert rms(e) == pytest.approx(abs(c))
    assert rms(e, t) == pytest.approx(abs(c))
    assert max_abs(e) == pytest.approx(abs(c))


def test_integrals_constant_error_nonuniform_grid() -> None:
    t = np.sort(np.random.default_rng(0).uniform(0.0, 3.0, 57))
    t[0], t[-1] = 0.0, 3.0
    e = np.full_like(t, 0.2)
    assert iae(t, e) == pytest.approx(0.6, rel=1e-12)
    assert itae(t, e) == pytest.approx(0.2 * 9 / 2, rel=1e-12)  # (t - t0)|e| is linear


def test_integrals_of_ramp() -> None:
    a, T = 0.4, 2.0
    t = np.linspace(0.0, T, 2001)
    e = -a * t
    assert iae(t, e) == pytest.approx(a * T**2 / 2, rel=1e-12)  # linear: exact
    assert ise(t, e) == pytest.approx(a**2 * T**3 / 3, rel=1e-6)
    assert itae(t, e) == pytest.approx(a * T**3 / 3, rel=1e-6)
    assert rms(e, t) == pytest.approx(a * T / math.sqrt(3), rel=1e-6)
    assert max_abs(e) == pytest.approx(a * T)


def test_itae_with_t0() -> None:
    t = np.linspace(0.0, 4.0, 401)
    e = np.ones_like(t)
    # Weight max(t - 1, 0): integral over [1, 4] of (t - 1) = 4.5.
    assert itae(t, e, t0=1.0) == pytest.approx(4.5, rel=1e-12)


def test_integrals_multichannel_shapes() -> None:
    t = np.linspace(0.0, 1.0, 11)
    e = np.stack([np.full_like(t, 1.0), np.full_like(t, -2.0), t], axis=1)  # (N, 3)
    for fn in (iae, ise, itae):
        out = fn(t, e)
        assert out.shape == (3,)
        for k in range(3):
            assert out[k] == pytest.approx(fn(t, e[:, k]))
    assert np.shape(iae(t, e[:, 0])) == ()
    np.testing.assert_allclose(rms(e), [1.0, 2.0, np.sqrt(np.mean(t**2))])
    np.testing.assert_allclose(max_abs(e), [1.0, 2.0, 1.0])
    assert rms(e, t).shape == (3,)


# --------------------------------------------------------------------------- step_info


def test_step_info_agrees_with_python_control() -> None:
    t = np.linspace(0.0, 12.0, 2401)
    dt = t[1] - t[0]
    for zeta, wn in ((0.5, 2.0), (0.3, 3.0), (0.9, 1.5)):
        y = _second_order(zeta, wn, t)
        ours = step_info(t, y, r=1.0)
        ref = control.step_info(sysdata=y, T=t, final_output=1.0)
        assert ours.settled
        assert ours.rise_time_s == pytest.approx(ref["RiseTime"], abs=dt)
        # python-control: first sample after the last one outside the band; ours is
        # interpolated, so it lies within the preceding sample interval.
        assert ref["SettlingTime"] - dt <= ours.settling_time_s <= ref["SettlingTime"] + 1e-12
        assert ours.overshoot_pct == pytest.approx(ref["Overshoot"], abs=1e-9)
        assert ours.peak == pytest.approx(ref["Peak"], abs=1e-12)
        assert ours.peak_time_s == pytest.approx(ref["PeakTime"], abs=1e-12)
        assert ours.undershoot_pct == pytest.approx(ref["Undershoot"], abs=1e-9)


def test_overshoot_zeta_half() -> None:
    t = np.linspace(0.0, 10.0, 20001)
    info = step_info(t, _second_order(0.5, 2.0, t), r=1.0)
    expected = 100.0 * math.exp(-math.pi * 0.5 / math.sqrt(1 - 0.25))
    assert expected == pytest.approx(16.30, abs=0.01)
    assert info.overshoot_pct == pytest.approx(expected, abs=0.01)
    assert info.peak_time_s == pytest.approx(math.pi / (2.0 * math.sqrt(0.75)), abs=1e-3)


def test_first_order_step_analytic_and_shifted() -> None:
    tau, y0, r, t0 = 0.1, 0.01, -0.02, 0.5
    t = np.linspace(0.0, 2.0, 2001)
    y = np.where(t < t0, y0, r + (y0 - r) * np.exp(-(t - t0) / tau))
    info = step_info(t, y, r=r, t0=t0)
    assert info.settled
    assert info.rise_time_s == pytest.approx(tau * math.log(9.0), rel=1e-4)
    assert info.settling_time_s == pytest.approx(tau * math.log(50.0), rel=1e-4)
    assert info.overshoot_pct == 0.0
    assert info.undershoot_pct == 0.0
    assert info.steady_state_error == pytest.approx(abs(y[-1] - r))
    assert info.step_time_s == t0
    assert info.start_value == y0
    assert info.command == r


def test_sustained_oscillation_does_not_settle() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    y = 1.0 - np.cos(2.0 * np.pi * t)  # undamped: never settles
    info = step_info(t, y, r=1.0)
    assert info.settled is False
    assert info.settling_time_s == math.inf
    assert info.overshoot_pct == pytest.approx(100.0)
    # control.step_info reports NaN for the same case.
    assert math.isnan(control.step_info(sysdata=y, T=t, final_output=1.0)["SettlingTime"])


def test_oscillation_inside_band_at_last_sample_needs_min_hold() -> None:
    t = np.linspace(0.0, 10.25, 1026)  # cos(2π·10.25) = 0: last sample exactly at r
    y = 1.0 - np.cos(2.0 * np.pi * t)
    assert step_info(t, y, r=1.0).settled  # enters the band in the final interval
    strict = step_info(t, y, r=1.0, min_hold_s=0.1)
    assert not strict.settled
    assert strict.settling_time_s == math.inf


def test_missing_crossing_gives_infinite_rise_time() -> None:
    t = np.linspace(0.0, 1.0, 101)
    y = 0.5 * t  # reaches only 50 % of the command
    info = step_info(t, y, r=1.0)
    assert info.rise_time_s == math.inf
    assert not info.settled
    assert info.steady_state_error == pytest.approx(0.5)


def test_already_settled_and_zero_step() -> None:
    t = np.linspace(0.0, 1.0, 11)
    info = step_info(t, np.full_like(t, 1.0), r=1.0, y0=0.0)
    assert info.settled and info.settling_time_s == 0.0 and info.rise_time_s == 0.0
    with pytest.raises(ValueError, match="no step"):
        step_info(t, np.ones_like(t), r=1.0)


def test_stepinfo_is_frozen() -> None:
    info = step_info(np.array([0.0, 1.0]), np.array([0.0, 1.0]), r=1.0)
    assert isinstance(info, StepInfo)
    with pytest.raises(AttributeError):
        info.settled = False  # type: ignore[misc]


# --------------------------------------------------------------------------- segments


def _square_wave() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    k = np.arange(400)
    t = 0.01 * k
    demand = np.where((k // 100) % 2 == 0, 0.02, -0.02)
    tau = 0.05
    y = np.zeros_like(t)
    start = 0.0
    for a in range(0, 400, 100):
        seg = slice(a, a + 100)
        r = demand[a]
        y[seg] = r + (start - r) * np.exp(-(t[seg] - t[a]) / tau)
        start = r + (start - r) * np.exp(-(t[a + 100] - t[a]) / tau) if a + 100 < 400 else 0.0
    return t, y, demand, tau


def test_segment_square_wave() -> None:
    t, _, demand, _ = _square_wave()
    assert segment_steps(t, demand) == [(0, 100), (100, 200), (200, 300), (300, 400)]
    two = np.stack([demand, np.where(np.arange(400) >= 250, 1.0, 0.0)], axis=1)
    assert segment_steps(t, two) == [(0, 100), (100, 200), (200, 250), (250, 300), (300, 400)]
    assert segment_steps(t, np.zeros_like(t)) == [(0, 400)]


def test_step_metrics_on_square_wave() -> None:
    t, y, demand, tau = _square_wave()
    infos = step_metrics(t, y, demand)
    assert [s.step_time_s for s in infos] == pytest.approx([0.0, 1.0, 2.0, 3.0])
    assert [s.command for s in infos] == [0.02, -0.02, 0.02, -0.02]
    for s in infos:
        assert s.settled
        assert s.rise_time_s == pytest.approx(tau * math.log(9.0), rel=2e-3)
        assert s.settling_time_s == pytest.approx(tau * math.log(50.0), rel=2e-3)
        assert s.overshoot_pct == 0.0
    by_demand = step_metrics(t, y, demand, y0_from="demand")
    assert [s.start_value for s in by_demand] == [0.0, 0.02, -0.02, 0.02]
    summary = summarize_steps(infos)
    assert summary["n_steps"] == 4 and summary["n_unsettled"] == 0
    assert summary["worst_rise_time_s"] >= summary["mean_rise_time_s"] > 0
    with pytest.raises(ValueError, match="y0_from"):
        step_metrics(t, y, demand, y0_from="measure")  # type: ignore[arg-type]


def test_step_metrics_skips_first_window_at_rest() -> None:
    t = np.linspace(0.0, 2.0, 201)
    demand = np.where(t >= 1.0, 1.0, 0.0)
    y = np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0) / 0.1), 0.0)
    infos = step_metrics(t, y, demand)
    assert len(infos) == 1 and infos[0].step_time_s == pytest.approx(1.0)


def test_summarize_unsettled_and_empty() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    bad = step_info(t, 1.0 - np.cos(2 * np.pi * t), r=1.0)
    good = step_info(t, 1.0 - np.exp(-t), r=1.0)
    s = summarize_steps([good, bad])
    assert s["n_unsettled"] == 1
    assert s["worst_settling_time_s"] == math.inf and s["mean_settling_time_s"] == math.inf
    empty = summarize_steps([])
    assert empty["n_steps"] == 0 and math.isnan(empty["worst_settling_time_s"])


# --------------------------------------------------------------------------- pairs / signal


def test_pair_errors_zero_for_identical_legs() -> None:
    t = np.linspace(0.0, 1.0, 50)
    leg_d = 0.02 * np.sin(2 * np.pi * t)
    leg_p = 0.9 * leg_d
    demand = np.repeat(leg_d[:, None], 3, axis=1)
    position = np.repeat(leg_p[:, None], 3, axis=1)
    out = pair_errors(demand, position)
    assert out["difference"].shape == out["average"].shape == (50, 3)
    np.testing.assert_allclose(out["difference"], 0.0, atol=1e-18)
    np.testing.assert_allclose(out["average"], (leg_d - leg_p)[:, None] * np.ones(3))


def test_pair_errors_match_definitions_and_cooperative_errors() -> None:
    rng = np.random.default_rng(3)
    demand = rng.uniform(-0.04, 0.04, (20, 3))
    position = demand + rng.normal(0, 0.003, (20, 3))
    out = pair_errors(demand, position)
    for col, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        diff = (demand[:, i] - demand[:, j]) - (position[:, i] - position[:, j])
        np.testing.assert_allclose(out["difference"][:, col], diff)
        avg = ((demand - position)[:, i] + (demand - position)[:, j]) / 2
        np.testing.assert_allclose(out["average"][:, col], avg)
    eps_a, eps_d = cooperative_errors(demand, position)
    np.testing.assert_allclose(out["average"], eps_a)
    np.testing.assert_allclose(out["difference"], eps_d)
    with pytest.raises(ValueError, match="distinct indices"):
        pair_errors(demand, position, pairs=((0, 3),))


def test_signal_metrics_square_wave() -> None:
    t, y, demand, tau = _square_wave()
    m = signal_metrics(t, demand, y)
    e = demand - y
    assert m["iae"] == pytest.approx(float(iae(t, e)))
    assert m["ise"] == pytest.approx(float(ise(t, e)))
    assert m["itae"] == pytest.approx(float(itae(t, e)))
    assert m["rms"] == pytest.approx(float(rms(e, t)))
    assert m["max_abs"] == pytest.approx(0.04)
    assert m["steady_state_error"] == pytest.approx(abs(e[-1]))
    assert m["n_steps"] == 4 and m["n_unsettled"] == 0
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9.0), rel=2e-3)
    assert m["overshoot_pct"] == 0.0
    no_steps = signal_metrics(t, demand, y, steps=False)
    assert math.isnan(no_steps["settling_time_s"]) and no_steps["n_steps"] == 0


# --------------------------------------------------------------------------- validation


def test_input_validation_names_the_argument() -> None:
    t = np.linspace(0.0, 1.0, 10)
    with pytest.raises(ValueError, match="e has 9 samples"):
        iae(t, np.zeros(9))
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        ise(t[::-1], np.zeros(10))
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        ise(np.r_[t[:5], t[4:9]], np.zeros(10))
    with pytest.raises(ValueError, match="e contains NaN"):
        itae(t, np.r_[np.zeros(9), np.nan])
    with pytest.raises(ValueError, match="t contains NaN"):
        iae(np.r_[t[:9], np.nan], np.zeros(10))
    with pytest.raises(ValueError, match="y has 9 samples"):
        step_info(t, np.zeros(9), r=1.0)
    with pytest.raises(ValueError, match="r must be finite"):
        step_info(t, np.zeros(10), r=math.nan)
    with pytest.raises(ValueError, match="measured"):
        signal_metrics(t, np.zeros(10), np.zeros((10, 2)))
    with pytest.raises(ValueError, match="demand shape"):
        pair_errors(np.zeros((10, 3)), np.zeros((9, 3)))
    with pytest.raises(ValueError, match="position contains NaN"):
        pair_errors(np.zeros((2, 3)), np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="settling_band"):
        step_info(t, t, r=1.0, settling_band=2.0)
