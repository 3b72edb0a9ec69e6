"""Numerical accuracy of the plant integrator (pneuma_gym.plant.integrator).

Two independent checks of docs/model.md (plant): (1) halving the physics step changes a 2 s
open-loop trajectory by less than 1 um, and the error of a lower-order method falls as
its step falls; (2) the fixed-step kernel agrees with scipy's implicit Radau IIA method at
tight tolerances, integrating the very same right-hand side
(:func:`pneuma_gym.plant.dynamics.rhs`) called from Python.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pneuma_gym.params import PlantParams, preset
from pneuma_gym.plant import PlantTrajectory, Solver, initial_state, pack, simulate_open_loop
from pneuma_gym.plant import layout as L
from pneuma_gym.plant.dynamics import rhs

PLANTS = {
    "ideal": preset("ideal"),
    "paper-rig": preset("paper-rig"),
    "paper-rig+plate": preset("paper-rig").replace(plate={"enabled": True}),
}


def _varied_commands(n: int = 2000) -> np.ndarray:
    """u1 = 0.4 sin(2 pi t), u2 = 0.3 sin(2 pi 0.7 t + 1), u3 = 0.2 sign(sin(2 pi 0.5 t)):
    smooth, slow and discontinuous commands; leg 3 reaches its upper stop."""
    t = np.arange(n) * 1e-3
    return np.stack([0.4 * np.sin(2 * np.pi * t), 0.3 * np.sin(2 * np.pi * 0.7 * t + 1.0),
                     0.2 * np.sign(np.sin(2 * np.pi * 0.5 * t))], axis=1)


# ----------------------------------------------------------------- step halving


@pytest.mark.parametrize("name", list(PLANTS))
def test_halving_the_step_changes_a_2s_trajectory_by_less_than_1um(name: str) -> None:
    """Halving means every segment length (Solver.halved): the physics step and the
    bound on the split segments. The default is also within 1 um of a 16-times finer
    solver, so the halving is not hiding a slowly converging error."""
    default = Solver()
    u = _varied_commands()
    a = simulate_open_loop(u, PLANTS[name], solver=default)
    b = simulate_open_loop(u, PLANTS[name], solver=default.halved())
    fine = simulate_open_loop(u, PLANTS[name], solver=default.halved(16))
    assert np.ptp(a.x) > 0.04  # a real workout: large strokes, a stop, reversals
    assert np.abs(a.x - b.x).max() < 1e-6  # m
    assert np.abs(a.x - fine.x).max() < 1e-6  # m


def test_splitting_at_fast_local_dynamics_is_what_makes_1ms_accurate() -> None:
    """Without the splits (max_rate_dt so large that no step is split) the 1 ms step is
    off a fine reference by several um on paper-rig (near-stick in the Stribeck zone and the
    stiff air spring near a stop); with them, by well under 1 um."""
    u = _varied_commands()
    p = PLANTS["paper-rig"]
    ref = simulate_open_loop(u, p, solver=Solver().halved(16)).x
    split = simulate_open_loop(u, p, solver=Solver()).x
    unsplit = simulate_open_loop(u, p, solver=Solver.fast()).x
    assert np.abs(split - ref).max() < 0.5e-6
    assert np.abs(unsplit - ref).max() > 4 * np.abs(split - ref).max()


def test_heun_error_decreases_with_the_step() -> None:
    """Heun (2nd order) at 1, 0.5, 0.25 ms (segments halved with the step): successive
    differences shrink, and so does the error against a fine RK4 reference; the halvings
    gain at least a factor 2 each."""
    u = _varied_commands()
    p = PLANTS["paper-rig"]
    ref = simulate_open_loop(u, p, solver=Solver().halved(16)).x
    heun = Solver(method="heun")
    runs = [simulate_open_loop(u, p, solver=heun.halved(f)).x for f in (1, 2, 4)]
    diffs = [np.abs(runs[i + 1] - runs[i]).max() for i in range(2)]
    errors = [np.abs(r - ref).max() for r in runs]
    assert diffs[1] < diffs[0]
    assert errors[0] > 2 * errors[1] > 4 * errors[2]


# ----------------------------------------------------------------- independent integrator


def _staggered_steps(n: int = 1000) -> np.ndarray:
    """Piecewise-constant commands (zero-order hold per 1 ms tick) that reverse each leg
    every 170, 230 and 290 ms: small enough to keep the pistons near mid-stroke, and
    staggered so that no two legs reverse in the same physics step."""
    k = np.arange(n)
    periods = (170, 230, 290)
    levels = ((0.05, -0.04, 0.03, -0.05, 0.04, -0.03),
              (-0.04, 0.05, -0.03, 0.04, -0.05, 0.03),
              (0.03, -0.05, 0.05, -0.04, 0.03, -0.04))
    return np.stack([np.asarray(levels[c])[(k // periods[c]) % 6] for c in range(3)], axis=1)


def _atol() -> np.ndarray:
    """Absolute tolerances per state component: 1e-10 m, 1e-9 m/s, 1e-3 Pa, spool 1e-10
    (and 1e-7 /s for its rate), 1e-13 kg for the mass-flow diagnostics."""
    per_leg = {L.S_X: 1e-10, L.S_V: 1e-9, L.S_P_CAP: 1e-3, L.S_P_ROD: 1e-3,
               L.S_SPOOL: 1e-10, L.S_SPOOL_RATE: 1e-7, L.S_MASS_IN_CAP: 1e-13,
               L.S_MASS_IN_ROD: 1e-13}
    atol = np.full(L.N_STATE, 1e-3)  # S_P_LINE, Pa
    for c in range(3):
        for k, v in per_leg.items():
            atol[c * L.N_CYL_STATE + k] = v
    return atol


def _radau_reference(params: PlantParams, u: np.ndarray) -> np.ndarray:
    """States (n, N_STATE) at the start of every tick from solve_ivp(Radau, rtol 1e-9) on
    the kernel's own rhs, restarted wherever the (tick-wise constant) command changes.

    Modes are frozen at MODE_SLIDING_UP: with zero Coulomb and static friction the mode
    only selects the direction of a zero friction force, so the hybrid model reduces to
    this smooth ODE as long as no piston touches a stop."""
    pk = pack(params)
    y, _ = initial_state(pk)
    mode = np.full(3, L.MODE_SLIDING_UP, dtype=np.int64)
    dydt = np.zeros(L.N_STATE)
    scratch = (np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((3, 4)))

    def f(_t: float, state: np.ndarray, uc: np.ndarray) -> np.ndarray:
        rhs(state, mode, uc, pk.cyl, pk.glob, pk.mass, pk.coupled, dydt, *scratch)
        return dydt.copy()

    n = u.shape[0]
    dt = Solver().control_period
    changes = np.flatnonzero(np.any(np.diff(u, axis=0) != 0.0, axis=1)) + 1
    bounds = np.concatenate([[0], changes, [n]])
    out = np.empty((n, L.N_STATE))
    atol = _atol()
    for a, b in itertools.pairwise(bounds):
        t_eval = np.arange(a, b + 1) * dt
        sol = solve_ivp(f, (t_eval[0], t_eval[-1]), y, method="Radau", rtol=1e-9, atol=atol,
                        t_eval=t_eval, args=(u[a].copy(),))
        assert sol.success, sol.message
        out[a:b] = sol.y[:, :-1].T
        y = sol.y[:, -1].copy()
    return out


def _channel(states: np.ndarray, k: int) -> np.ndarray:
    return states[:, [c * L.N_CYL_STATE + k for c in range(3)]]


def _reversal_ticks(tr: PlantTrajectory) -> list[np.ndarray]:
    return [np.flatnonzero(np.diff(np.sign(tr.v[:, c])) != 0)[1:] for c in range(3)]


@pytest.mark.parametrize("name", list(PLANTS))
def test_agrees_with_scipy_radau_on_the_same_rhs(name: str) -> None:
    """Frictionless (Coulomb = static = 0; viscous friction and gravity on), 1 s of
    staggered valve steps, no stop contact: the fixed-step kernel (default Solver) and
    Radau agree to < 1 um in position and < 5 Pa in pressure.

    Why 5 Pa: it is 7e-6 of the supply pressure, a piston force of 6 mN (A_d 5 Pa)
    against 30 N of Coulomb friction in normal use, and 1/20 of the pressure sensor's
    resolution (100 Pa); the default RK4 step's own truncation error is ~1 Pa (it shrinks
    ~10x at a quarter of the step, checked below), so 5 Pa would expose any modelling
    difference between the kernel and the right-hand side while not failing on
    truncation error.
    """
    p = PLANTS[name].replace(friction={"coulomb": 0.0, "static": 0.0})
    u = _staggered_steps()
    tr = simulate_open_loop(u, p)
    # preconditions: the regime the reference assumes
    hs = p.cylinder.half_stroke
    assert np.abs(tr.x).max() < 0.5 * hs and np.all(tr.impact_speed == 0.0)
    rev = _reversal_ticks(tr)
    assert all(len(r) >= 3 for r in rev)  # every leg reverses several times
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.abs(rev[i][:, None] - rev[j][None, :]).min() > 2

    ref = _radau_reference(p, u)
    assert np.abs(_channel(ref, L.S_X) - tr.x).max() < 1e-6  # m
    err_p = max(np.abs(_channel(ref, L.S_P_CAP) - tr.p_cap).max(),
                np.abs(_channel(ref, L.S_P_ROD) - tr.p_rod).max())
    assert err_p < 5.0  # Pa
    assert np.abs(_channel(ref, L.S_V) - tr.v).max() < 1e-4  # m/s
    assert np.abs(_channel(ref, L.S_SPOOL) - tr.spool).max() < 1e-8
    # the remaining difference is truncation error of the fixed step: it shrinks with it
    fine = simulate_open_loop(u, p, solver=Solver().halved(4))
    err_p_fine = max(np.abs(_channel(ref, L.S_P_CAP) - fine.p_cap).max(),
                     np.abs(_channel(ref, L.S_P_ROD) - fine.p_rod).max())
    assert err_p_fine < 0.5 * err_p
