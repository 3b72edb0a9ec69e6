"""The compiled closed loop's records: Solver.stepping, LoopState, the plain-tuple form of
each record, continued calls and the batched kernels against single calls."""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import pack_controller
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.params import preset
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import METHODS, Solver, Stepping
from pneuma_gym.plant.pack import pack, stack_packed
from pneuma_gym.plant.sensors import platform_seeds
from pneuma_gym.plant.state import initial_state
from pneuma_gym.rollout_kernel import (
    N_REC_CL,
    LoopState,
    closed_loop,
    closed_loop_batch,
    closed_loop_batch_continue,
    new_loop_state,
)
from pneuma_gym.run_inputs import sample_demand

SOLVER = Solver()
DEMAND = sample_demand(scenarios.get_scenario("roll-pitch", duration_s=0.3),
                       preset("paper-rig"), SOLVER).legs
NO_RECORDS = np.zeros((0, N_REC_CL))


def _start(plant: str = "paper-rig") -> tuple:
    packed = pack(preset(plant), SOLVER.control_period)
    y, mode = initial_state(packed)
    return packed, new_loop_state(y, mode)


def _config(controller: str = "cooperative") -> np.ndarray:
    return pack_controller(hand_tuned(controller), None, SOLVER.control_period)


def _copy(state: LoopState) -> LoopState:
    return LoopState(*(a.copy() for a in state))


def _assert_same(a: LoopState, b: LoopState) -> None:
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_solver_stepping_record() -> None:
    s = Solver(control_period=2e-3, physics_dt=5e-4, method="heun", max_rate_dt=0.25)
    st = s.stepping
    assert isinstance(st, Stepping) and st is s.stepping
    assert st == (5e-4, 4, METHODS["heun"], 0.25)
    assert [type(v) for v in st] == [float, int, int, float]
    assert Solver(physics_dt=1e-3).stepping == Solver().stepping


def test_new_loop_state_shapes_and_batch_axis() -> None:
    _, state = _start()
    assert state.cost_sums.shape == (10,) and state.impact.shape == (3,)
    assert not state.cost_sums.any() and not state.ctrl_state.any()
    batch = new_loop_state(np.zeros((4, plant_layout.N_STATE)), np.zeros((4, 3), np.int64))
    assert [a.shape[0] for a in batch] == [4] * 5


def test_plain_tuples_give_the_same_run_as_records() -> None:
    packed, state = _start()
    other = _copy(state)
    seed = platform_seeds(1, 1)[0]
    rec_a = np.zeros((len(DEMAND), N_REC_CL))
    rec_b = np.zeros_like(rec_a)
    ff = np.zeros_like(DEMAND)
    fail_a = closed_loop(DEMAND, ff, _config(), packed, SOLVER.stepping, state, seed, 1,
                         rec_a)
    fail_b = closed_loop(DEMAND, ff, _config(), tuple(packed), tuple(SOLVER.stepping),
                         tuple(other), seed, 1, rec_b)
    assert fail_a == fail_b == -1
    np.testing.assert_array_equal(rec_a, rec_b)
    _assert_same(state, other)
    assert state.cost_sums.any() and np.abs(rec_a[:, plant_layout.R_X]).max() > 1e-3


def test_continued_calls_equal_one_call() -> None:
    packed, whole = _start()
    parts = _copy(whole)
    seed = platform_seeds(5, 1)[0]
    ff = np.zeros_like(DEMAND)
    closed_loop(DEMAND, ff, _config(), packed, SOLVER.stepping, whole, seed, 0, NO_RECORDS)
    for a, b in ((0, 7), (7, 120), (120, len(DEMAND))):
        assert closed_loop(DEMAND[a:b], ff[a:b], _config(), packed, SOLVER.stepping, parts,
                           seed, 0, NO_RECORDS) == -1
    _assert_same(whole, parts)


@pytest.mark.parametrize("controller", ["pid", "cooperative"])
def test_batch_kernels_equal_single_calls(controller: str) -> None:
    plants = [pack(preset(p), SOLVER.control_period) for p in ("paper-rig", "ideal", "paper-rig")]
    seeds = platform_seeds(2, 3)
    configs = np.stack([_config(controller)] * 3)
    ff = np.zeros_like(DEMAND)
    singles = []
    for j, packed in enumerate(plants):
        y, mode = initial_state(packed)
        state = new_loop_state(y, mode)
        closed_loop(DEMAND, ff, configs[j], packed, SOLVER.stepping, state, seeds[j], 0,
                    NO_RECORDS)
        singles.append(state)

    def batch_state() -> LoopState:
        starts = [initial_state(p) for p in plants]
        return new_loop_state(np.stack([s[0] for s in starts]), np.stack([s[1] for s in starts]))

    states = batch_state()
    fail_codes = np.zeros(3, dtype=np.int64)
    closed_loop_batch(DEMAND, ff, configs, stack_packed(plants), SOLVER.stepping, states, seeds,
                      fail_codes)
    assert (fail_codes == -1).all()
    for j in range(3):
        _assert_same(LoopState(*(a[j] for a in states)), singles[j])

    # continued batch: job 1 skipped (length 0), the others over the demand in two calls
    states = batch_state()
    cut = 100
    lengths = np.array([cut, 0, cut])
    demands = np.stack([DEMAND] * 3)
    ffs = np.zeros_like(demands)
    fail_codes[:] = 7
    closed_loop_batch_continue(demands, lengths, ffs, configs, tuple(stack_packed(plants)),
                               tuple(SOLVER.stepping), tuple(states), seeds, fail_codes)
    assert (fail_codes == -1).all()
    start_1 = initial_state(plants[1])[0]
    np.testing.assert_array_equal(states.y[1], start_1)
    rest = np.ascontiguousarray(demands[:, cut:])
    lengths = np.array([len(DEMAND) - cut, 0, len(DEMAND) - cut])
    closed_loop_batch_continue(rest, lengths, np.zeros_like(rest), configs,
                               stack_packed(plants), SOLVER.stepping, states, seeds, fail_codes)
    for j in (0, 2):
        _assert_same(LoopState(*(a[j] for a in states)), singles[j])
    np.testing.assert_array_equal(states.y[1], start_1)
