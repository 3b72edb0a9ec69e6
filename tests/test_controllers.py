"""Tests of the compiled controllers (controllers/kernel.py), their options and the
plug-in protocol (controllers/protocol.py).

The kernels are called directly, one control tick at a time, with ``cfg`` from
:func:`pack_controller` and a fresh controller state ``cs``.
"""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym import scenarios
from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.controllers.config import (
    CooperativeOptions,
    PIDOptions,
    pack_controller,
    pack_controllers,
)
from pneuma_gym.controllers.cooperative_errors import cooperative_errors
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.controllers.kernel import cooperative_step, pid_step
from pneuma_gym.controllers.protocol import Controller, PythonPID
from pneuma_gym.errors import ParameterError
from pneuma_gym.rollout import simulate

DT = 1e-3
INTEG = slice(controller_kernel.CS_INTEG, controller_kernel.CS_INTEG + 3)
INTEG_D = slice(controller_kernel.CS_INTEG_D, controller_kernel.CS_INTEG_D + 3)


def _pid(kp: float, ki: float, kd: float, **opts) -> np.ndarray:
    return pack_controller(GainSet("pid", "shared", (kp, ki, kd)), PIDOptions(**opts), DT)


def _coop(gains, layout: str = "shared", **opts) -> np.ndarray:
    return pack_controller(GainSet("cooperative", layout, tuple(gains)),
                           CooperativeOptions(**opts), DT)


def _run(step, cfg, r_seq, y_seq, cs=None) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``step`` for each (r, y) row; returns (commands (n, 3), cs)."""
    cs = np.zeros(controller_kernel.N_CS) if cs is None else cs
    out = np.zeros((len(r_seq), 3))
    u = np.zeros(3)
    for k, (r, y) in enumerate(zip(r_seq, y_seq, strict=True)):
        step(cfg, cs, np.asarray(r, dtype=float), np.asarray(y, dtype=float), u)
        out[k] = u
    return out, cs


def _const(v, n: int) -> np.ndarray:
    return np.tile(np.asarray(v, dtype=float), (n, 1))


# ============================================================================ PID


def test_pid_pure_p_is_clipped_kp_e() -> None:
    cfg = _pid(40.0, 0.0, 0.0)
    r = np.array([0.01, -0.005, 0.03])
    y = np.array([0.0, 0.0, 0.0])
    u, cs = _run(pid_step, cfg, _const(r, 5), _const(y, 5))
    expect = np.clip(40.0 * (r - y), -1.0, 1.0)
    assert expect[2] == 1.0  # 1.2 saturates
    for row in u:
        np.testing.assert_allclose(row, expect, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(cs[INTEG], 0.0)
    # controller_step dispatches to the same code
    u2, _ = _run(controller_kernel.controller_step, cfg, _const(r, 5), _const(y, 5))
    np.testing.assert_array_equal(u2, u)


def test_pid_integral_accumulates_ki_e_dt() -> None:
    ki = 20.0
    cfg = _pid(0.0, ki, 0.0)
    e = np.array([1e-3, -2e-3, 0.5e-3])
    n = 100
    u, cs = _run(pid_step, cfg, _const(e, n), _const(np.zeros(3), n))
    k = np.arange(1, n + 1)[:, None]
    np.testing.assert_allclose(u, k * ki * e * DT, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(cs[INTEG], n * ki * e * DT, rtol=1e-12)


def test_pid_derivative_on_measurement_no_kick_on_demand_step() -> None:
    n = 5
    r = np.zeros((n, 3))
    r[2:, :] = 0.01  # demand step at tick 2, measurement constant
    y = np.zeros((n, 3))
    kd = 0.01
    u_meas, _ = _run(pid_step, _pid(0.0, 0.0, kd, derivative_on_measurement=True), r, y)
    u_err, _ = _run(pid_step, _pid(0.0, 0.0, kd, derivative_on_measurement=False), r, y)
    np.testing.assert_array_equal(u_meas, 0.0)
    a = DT / (0.005 + DT)
    np.testing.assert_allclose(u_err[2], kd * a * 0.01 / DT, rtol=1e-12)   # the kick
    assert np.all(u_err[:2] == 0.0)
    assert np.all(u_err[3] > 0) and np.all(u_err[3] < u_err[2])             # decays


@pytest.mark.parametrize("tau", [0.005, 0.02, 0.0])
def test_pid_derivative_filter_time_constant(tau: float) -> None:
    dy = 1e-5
    n = 400
    y = np.zeros((n, 3))
    y[1:, :] = dy                                # step in the measurement at tick 1
    r = np.zeros((n, 3))
    cfg = _pid(0.0, 0.0, 1.0, deriv_filter_s=tau, derivative_on_measurement=True)
    cs = np.zeros(controller_kernel.N_CS)
    u = np.zeros(3)
    d = np.zeros(n)
    for k in range(n):
        controller_kernel.pid_step(cfg, cs, r[k], y[k], u)
        d[k] = cs[controller_kernel.CS_DFILT]
    raw = -dy / DT
    a = DT / (tau + DT) if tau > 0 else 1.0
    assert d[0] == 0.0                                    # first tick: no derivative
    np.testing.assert_allclose(d[1], a * raw, rtol=1e-12)  # one tick after the step
    # first-order decay (1 - a) = tau / (tau + dt) per tick
    np.testing.assert_allclose(d[2:6], a * raw * (1 - a) ** np.arange(1, 5), rtol=1e-9,
                               atol=1e-300)
    # unit DC gain: the filtered derivative integrates back to the step
    np.testing.assert_allclose(d.sum() * DT, -dy, rtol=1e-6)
    if tau > 0:
        # it falls to 1/e of its peak after ~ tau / dt ticks (discrete: 1 / ln(1 + dt/tau))
        k_e = np.argmax(np.abs(d[1:]) < abs(d[1]) / np.e)
        assert abs(k_e - tau / DT) <= 1.0
    # the command is Kd times the filtered derivative (Kp = Ki = 0)
    np.testing.assert_allclose(u[0], d[-1], rtol=1e-12, atol=1e-300)


def test_pid_anti_windup_stops_integral_growth() -> None:
    n = 1000
    r = _const([0.05, -0.05, 0.05], n)   # Kp e = +-5: saturated throughout
    y = np.zeros((n, 3))
    _, cs_on = _run(pid_step, _pid(100.0, 10.0, 0.0, anti_windup=True), r, y)
    _, cs_off = _run(pid_step, _pid(100.0, 10.0, 0.0, anti_windup=False), r, y)
    np.testing.assert_array_equal(cs_on[INTEG], 0.0)
    np.testing.assert_allclose(cs_off[INTEG],
                               n * 10.0 * np.array([0.05, -0.05, 0.05]) * DT, rtol=1e-12)
    # recovery after the error reverses: with anti-windup the output follows the error at
    # once, without it the wound-up integral keeps the valve the wrong way
    back = _const([-0.002, 0.002, -0.002], 1)
    u_on, _ = _run(pid_step, _pid(100.0, 10.0, 0.0, anti_windup=True), back, y[:1], cs_on)
    u_off, _ = _run(pid_step, _pid(100.0, 10.0, 0.0, anti_windup=False), back, y[:1],
                    cs_off)
    np.testing.assert_allclose(u_on[0], [-0.2, 0.2, -0.2], atol=1e-4)
    np.testing.assert_allclose(u_off[0], [0.3, -0.3, 0.3], atol=1e-4)


def test_pid_anti_windup_lets_integral_unwind() -> None:
    """Conditional integration: the integral may shrink while saturated (error against
    the saturation direction is never held)."""
    cs = np.zeros(controller_kernel.N_CS)
    cs[INTEG] = 2.0           # wound up
    cs[controller_kernel.CS_STARTED] = 1.0
    r = _const([-1e-3, -1e-3, -1e-3], 1)           # small negative error, output still > 1
    u, cs = _run(pid_step, _pid(10.0, 50.0, 0.0, anti_windup=True), r, np.zeros((1, 3)), cs)
    np.testing.assert_allclose(cs[INTEG], 2.0 - 50.0 * 1e-3 * DT)
    assert np.all(u[0] == 1.0)


def test_pid_per_loop_gains_per_cylinder() -> None:
    gs = GainSet("pid", "per-loop", (10.0, 20.0, 30.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1))
    cfg = pack_controller(gs, PIDOptions(), DT)
    u, _ = _run(pid_step, cfg, _const([0.01, 0.01, 0.01], 1), np.zeros((1, 3)))
    np.testing.assert_allclose(u[0], np.array([10.0, 20.0, 30.0]) * 0.01 + 1.0 * 0.01 * DT)


# ============================================================================ cooperative


@pytest.mark.parametrize("combination", ["mean", "pinv"])
def test_cooperative_equal_errors_is_ordinary_pi(combination: str) -> None:
    kp_a, ki_a = 30.0, 25.0
    cfg = _coop((kp_a, ki_a, 70.0, 40.0), combination=combination)
    e = 4e-3
    n = 200
    r = _const([0.02, 0.02, 0.02], n)
    y = r - e
    u, cs = _run(cooperative_step, cfg, r, y)
    k = np.arange(1, n + 1)
    expect = kp_a * e + ki_a * e * DT * k
    for c in range(3):
        np.testing.assert_allclose(u[:, c], expect, rtol=1e-12)
    np.testing.assert_allclose(cs[INTEG_D], 0.0, atol=1e-15)


def _opposite(gains, combination: str = "mean") -> np.ndarray:
    d = 2e-3
    r = np.zeros((1, 3))
    y = np.array([[-d, d, 0.0]])  # e1 = +d, e2 = -d, e3 = 0
    u, _ = _run(cooperative_step, _coop(gains, combination=combination), r, y)
    return u[0]


@pytest.mark.parametrize("combination", ["mean", "pinv"])
def test_cooperative_difference_loops_act_on_opposite_errors(combination: str) -> None:
    with_d = _opposite((40.0, 20.0, 60.0, 10.0), combination)
    no_d = _opposite((40.0, 20.0, 0.0, 0.0), combination)
    assert with_d[0] > no_d[0] > 0.0
    assert with_d[1] < no_d[1] < 0.0
    assert with_d[0] == pytest.approx(-with_d[1], rel=1e-12)     # symmetric pair
    assert with_d[2] == pytest.approx(0.0, abs=1e-12)
    if combination == "mean":
        # mean rule: differential-mode gain (Kp_a + 3 Kp_d) / 4 (+ one tick of integral)
        d = 2e-3
        kp = (40.0 + 3 * 60.0) / 4
        ki = (20.0 + 3 * 10.0) / 4
        assert with_d[0] == pytest.approx(kp * d + ki * d * DT, rel=1e-12)


@pytest.mark.parametrize("combination", ["mean", "pinv"])
def test_cooperative_equal_loop_gains_decouple(combination: str) -> None:
    """Kp_a = Kp_d (and Ki_a = Ki_d) makes both combination rules an independent PI per
    cylinder for any error pattern (each pair request equals K e of its own cylinder)."""
    cfg = _coop((40.0, 20.0, 40.0, 20.0), combination=combination)
    rng = np.random.default_rng(7)
    e = rng.uniform(-5e-3, 5e-3, size=(20, 3))
    u, _ = _run(cooperative_step, cfg, np.zeros_like(e), -e)
    integ = np.cumsum(e, axis=0) * DT * 20.0
    np.testing.assert_allclose(u, np.clip(40.0 * e + integ, -1, 1), rtol=1e-9, atol=1e-15)


def test_pair_errors_difference_form_fig4() -> None:
    cfg = _coop((1.0, 1.0, 1.0, 1.0))
    r = np.array([0.01, -0.02, 0.03])
    y = np.array([0.004, -0.01, 0.05])
    e = r - y
    for p, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        ea, ed = controller_kernel.pair_errors(cfg, r, y, p)
        assert ea == pytest.approx(0.5 * ((r[i] + r[j]) - (y[i] + y[j])), abs=1e-15)
        assert ea == pytest.approx(0.5 * (e[i] + e[j]), abs=1e-15)
        assert ed == pytest.approx((r[i] - r[j]) - (y[i] - y[j]), abs=1e-15)
        assert ed == pytest.approx(e[i] - e[j], abs=1e-15)
    # the numpy metrics module agrees
    eps_a, eps_d = cooperative_errors(r, y, form="difference")
    for p in range(3):
        assert controller_kernel.pair_errors(cfg, r, y, p) == pytest.approx(
            (eps_a[p], eps_d[p]), abs=1e-15)


def test_pair_errors_ratio_form() -> None:
    ratio = _coop((1.0, 1.0, 1.0, 1.0), difference="ratio")
    diff = _coop((1.0, 1.0, 1.0, 1.0))
    o = 0.05
    # equal demands: the ratio form, scaled back to metres, is the difference form
    r = np.array([0.02, 0.02, 0.02])
    y = np.array([0.013, 0.027, 0.021])
    for p in range(3):
        ea_r, ed_r = controller_kernel.pair_errors(ratio, r, y, p)
        ea_d, ed_d = controller_kernel.pair_errors(diff, r, y, p)
        assert ea_r == ea_d
        assert ed_r == pytest.approx(ed_d, rel=1e-12, abs=1e-15)
    # unequal demands: m (e_i / r_i' - e_j / r_j') with shifted demands, m = their mean;
    # = Eq. 19 (cooperative_errors form "ratio") times m; ~ e_i - e_j for small errors
    r = np.array([0.010, 0.012, 0.008])
    y = r - np.array([1e-4, -2e-4, 0.5e-4])
    e = r - y
    _, eps_ratio = cooperative_errors(r, y, form="ratio", offset_m=o)
    for p, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        _, ed = controller_kernel.pair_errors(ratio, r, y, p)
        m = 0.5 * (r[i] + r[j]) + o
        assert ed == pytest.approx(m * (e[i] / (r[i] + o) - e[j] / (r[j] + o)), rel=1e-10)
        assert ed == pytest.approx(m * eps_ratio[p], rel=1e-10)
        # weights m / r' differ from 1 by at most |r_i - r_j| / (2 min r')
        bound = 2 * np.abs(e).max() * abs(r[i] - r[j]) / (2 * (r.min() + o))
        assert abs(ed - (e[i] - e[j])) <= bound
        assert ed == pytest.approx(e[i] - e[j], rel=0.1)


def test_ratio_form_singular_demand_is_rejected_cleanly() -> None:
    sc = scenarios.steps((0.0, -0.05), 0.02, space="legs", channels="x1")
    with pytest.raises(ValueError):
        simulate("cooperative", scenario=sc, plant="ideal",
                 options=CooperativeOptions(difference="ratio"))


def test_per_pair_gains_mean_pair_a_only_moves_cylinders_1_and_2() -> None:
    base = [40.0, 20.0, 40.0, 10.0] * 3
    changed = list(base)
    changed[0:4] = [80.0, 50.0, 5.0, 1.0]           # pair A only
    rng = np.random.default_rng(3)
    r = rng.uniform(-0.02, 0.02, size=(30, 3))
    y = r - rng.uniform(-3e-3, 3e-3, size=(30, 3))
    u0, _ = _run(cooperative_step, _coop(base, "per-loop"), r, y)
    u1, _ = _run(cooperative_step, _coop(changed, "per-loop"), r, y)
    assert np.all(np.abs(u1[:, 0] - u0[:, 0]) > 1e-6)
    assert np.all(np.abs(u1[:, 1] - u0[:, 1]) > 1e-6)
    np.testing.assert_array_equal(u1[:, 2], u0[:, 2])  # pair A asks nothing of cylinder 3
    # per-loop with equal loops equals shared
    us, _ = _run(cooperative_step, _coop(base[:4]), r, y)
    np.testing.assert_array_equal(us, u0)


def test_per_pair_gains_pinv_spreads_to_all_cylinders() -> None:
    """Documented behaviour of ``pinv``: the least-squares solution mixes every pair's
    requests into every cylinder, so pair A's gains reach cylinder 3 too."""
    base = [40.0, 20.0, 40.0, 10.0] * 3
    changed = list(base)
    changed[0] = 80.0
    r = np.zeros((1, 3))
    y = np.array([[-2e-3, -1e-3, 0.0]])
    u0, _ = _run(cooperative_step, _coop(base, "per-loop", combination="pinv"), r, y)
    u1, _ = _run(cooperative_step, _coop(changed, "per-loop", combination="pinv"), r, y)
    assert abs(u1[0, 2] - u0[0, 2]) > 1e-3


def test_cooperative_anti_windup_holds_pair_integrators() -> None:
    n = 500
    r = _const([0.05, 0.05, 0.05], n)
    y = np.zeros((n, 3))
    _, on = _run(cooperative_step, _coop((40.0, 20.0, 40.0, 10.0), anti_windup=True), r, y)
    _, off = _run(cooperative_step, _coop((40.0, 20.0, 40.0, 10.0), anti_windup=False), r, y)
    np.testing.assert_array_equal(on[INTEG], 0.0)
    np.testing.assert_allclose(off[INTEG], n * 20.0 * 0.05 * DT)


def test_controller_step_kind_none_leaves_u() -> None:
    cfg = np.zeros(controller_kernel.N_CFG)
    u = np.array([0.3, -0.2, 0.1])
    controller_kernel.controller_step(cfg, np.zeros(controller_kernel.N_CS), np.ones(3),
                                      np.zeros(3), u)
    np.testing.assert_array_equal(u, [0.3, -0.2, 0.1])


# ============================================================================ options


def test_invalid_options_raise() -> None:
    with pytest.raises(ParameterError, match=r"unknown combination 'pinf'.*did you mean 'pinv'"):
        CooperativeOptions(combination="pinf")
    with pytest.raises(ParameterError, match=r"did you mean 'ratio'"):
        CooperativeOptions(difference="ration")
    for bad in (-0.001, 2.0, float("nan")):
        with pytest.raises(ParameterError, match="deriv_filter_s"):
            PIDOptions(deriv_filter_s=bad)
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ParameterError, match="ratio_offset_m"):
            CooperativeOptions(ratio_offset_m=bad)
    with pytest.raises(ParameterError, match="pid controller takes PIDOptions"):
        pack_controller(GainSet("pid", "shared", (1.0, 1.0, 1.0)), CooperativeOptions(), DT)
    with pytest.raises(ParameterError, match="takes CooperativeOptions"):
        pack_controller(GainSet("cooperative", "shared", (1.0, 1.0, 1.0, 1.0)), PIDOptions(),
                        DT)


def test_pack_controller_options_land_in_cfg() -> None:
    cfg = pack_controller(GainSet("pid", "shared", (1.0, 1.0, 1.0)),
                          PIDOptions(deriv_filter_s=0.01, derivative_on_measurement=False,
                                     anti_windup=False), 2e-3)
    assert cfg.shape == (controller_kernel.N_CFG,)
    assert (cfg[controller_kernel.K_DT], cfg[controller_kernel.K_DFILT],
            cfg[controller_kernel.K_D_ON_MEAS], cfg[controller_kernel.K_ANTIWINDUP]) == (
        2e-3, 0.01, 0.0, 0.0)
    cfg = pack_controller(GainSet("cooperative", "shared", (1.0, 1.0, 1.0, 1.0)),
                          CooperativeOptions(combination="pinv", difference="ratio",
                                             ratio_offset_m=0.07), DT)
    assert cfg[controller_kernel.K_KIND] == controller_kernel.KIND_COOPERATIVE
    assert (cfg[controller_kernel.K_COMBINE], cfg[controller_kernel.K_DIFF_FORM],
            cfg[controller_kernel.K_OFFSET]) == (1.0, 1.0, 0.07)


@pytest.mark.parametrize(("controller", "layout", "options"), [
    ("pid", "shared", None),
    ("pid", "per-loop", PIDOptions(deriv_filter_s=0.01, derivative_on_measurement=False)),
    ("cooperative", "shared", None),
    ("cooperative", "per-loop", CooperativeOptions(combination="pinv", difference="ratio",
                                                   ratio_offset_m=0.07)),
])
def test_pack_controllers_equals_stacked_pack_controller(controller: str, layout: str,
                                                         options) -> None:
    gain_layout = layout_for(controller, layout)
    gains = gain_layout.from_normalized(
        np.random.default_rng(4).uniform(-1.0, 1.0, (5, gain_layout.size)))
    batch = pack_controllers(gain_layout, gains, options, 2e-3)
    rows = np.stack([pack_controller(GainSet(controller, layout, tuple(g)), options, 2e-3)
                     for g in gains])
    assert batch.shape == (5, controller_kernel.N_CFG)
    np.testing.assert_array_equal(batch, rows)


def test_pack_controllers_rejects_bad_gains_and_options() -> None:
    gain_layout = layout_for("pid", "shared")
    with pytest.raises(ParameterError, match=r"shape \(M >= 1, 3\), got shape \(3,\)"):
        pack_controllers(gain_layout, np.ones(3), None, DT)
    with pytest.raises(ParameterError, match=r"got shape \(0, 3\)"):
        pack_controllers(gain_layout, np.ones((0, 3)), None, DT)
    with pytest.raises(ParameterError, match="must be finite and >= 0"):
        pack_controllers(gain_layout, np.array([[1.0, -1.0, 1.0]]), None, DT)
    with pytest.raises(ParameterError, match="pid controller takes PIDOptions"):
        pack_controllers(gain_layout, np.ones((2, 3)), CooperativeOptions(), DT)


# ============================================================================ plug-in


# up then down: both saturation directions (and so both anti-windup branches) are used
SHORT = scenarios.steps((0.03, -0.03), 0.3, space="pose", channels="h", name="up-down")


def test_python_pid_plugin_matches_compiled_pid() -> None:
    assert isinstance(PythonPID(1, 1, 1), Controller)
    plug = simulate(PythonPID(40.0, 20.0, 0.3), scenario=SHORT, plant="ideal", seed=5)
    comp = simulate("pid", (40.0, 20.0, 0.3), options=PIDOptions(), scenario=SHORT,
                    plant="ideal", seed=5)
    assert plug.controller == "PythonPID" and comp.controller == "pid"
    assert plug.x.shape == comp.x.shape == (600, 3)
    np.testing.assert_allclose(plug.x, comp.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plug.x_meas, comp.x_meas, rtol=0, atol=1e-9)  # same noise
    np.testing.assert_allclose(plug.command, comp.command, rtol=0, atol=1e-9)
    assert plug.cost.total == pytest.approx(comp.cost.total, rel=1e-9)
    assert plug.cost.tracking_mm == pytest.approx(comp.cost.tracking_mm, rel=1e-9)
    assert plug.cost.chatter == pytest.approx(comp.cost.chatter, rel=1e-9)
    # the rollout actually moved and saturated both ways (a vacuous comparison would agree)
    assert comp.command.max() == 1.0 and comp.command.min() == -1.0
    assert comp.x[299].min() > 0.02 and comp.x[-1].max() < -0.01


class _NaNAfter:
    def __init__(self, t_bad: float) -> None:
        self.t_bad = t_bad

    def reset(self, control_period: float) -> None:
        self.dt = control_period

    def __call__(self, t, demand, measured, pressures):
        return np.full(3, np.nan) if t >= self.t_bad - 1e-12 else 0.1 * np.ones(3)


def test_plugin_returning_nan_raises_with_time() -> None:
    with pytest.raises(ParameterError, match=r"at t = 0\.050 s"):
        simulate(_NaNAfter(0.05), scenario=SHORT, plant="ideal")


def test_plugin_returning_wrong_shape_raises() -> None:
    class Two:
        def reset(self, control_period):
            pass

        def __call__(self, t, demand, measured, pressures):
            return np.zeros(2)

    with pytest.raises(ParameterError, match="3 finite valve commands"):
        simulate(Two(), scenario=SHORT, plant="ideal")
