"""The hindsight oracles of agents/oracle.py on a short case with tiny budgets: the schedule
evaluation is the env's and evaluate_suite's J, and no search returns worse than its start."""

from __future__ import annotations

import numpy as np
import pytest

from agents import oracle
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.protocol import evaluate_suite

SUITE = "test-v0-quick"
CASE = "random-smooth-a"  # 3 s
BASE = np.array(hand_tuned("cooperative").values)


@pytest.fixture(scope="module")
def schedule() -> oracle.ScheduleObjective:
    venv = oracle.make_schedule_env(SUITE, BASE, 4)
    yield oracle.ScheduleObjective(venv, SUITE, oracle.case_index(SUITE, CASE), 3)
    venv.close()


def test_constant_schedules_cost_what_evaluate_suite_says(
        schedule: oracle.ScheduleObjective) -> None:
    """Constant schedules played through GainScheduling-v0 (J rebuilt from the interval
    infos) cost what evaluate_suite gives their gains, J and parts."""
    i = schedule.index
    actions = np.array([[0.0, 0.0, 0.0, 0.0], [0.3, -0.2, 0.5, -1.0], [-1.0, 1.0, 0.1, 0.0]])
    x = np.tile(actions, (1, schedule.segments))  # the same action in every segment
    played = schedule(x)
    gains = schedule.gains(x[1])
    assert gains.shape == (3, 4) and np.allclose(gains, gains[0])
    ev = evaluate_suite("cooperative", oracle.schedule_gains(schedule.venv, actions), SUITE)
    np.testing.assert_allclose(played.cost, ev.per_case[:, i], rtol=1e-9, atol=0)
    for k in oracle.PARTS:
        np.testing.assert_allclose(played.parts[k], ev.parts[k][:, i], rtol=1e-9, atol=1e-12)
    assert not played.failed.any()
    # action 0 is the base gains; the single-case evaluation is evaluate_suite's column
    np.testing.assert_allclose(oracle.fixed_gain_costs(BASE, SUITE, i).cost,
                               ev.per_case[0, i], rtol=1e-12)
    # more rows than the env has: played in chunks, same numbers
    many = schedule(np.repeat(x, 2, axis=0))
    np.testing.assert_array_equal(many.cost, np.repeat(played.cost, 2))


def test_searches_never_return_worse_than_their_start(
        schedule: oracle.ScheduleObjective) -> None:
    res = oracle.oracle_schedule(schedule, budget=13, popsize=4, seed=1)
    start = schedule(np.zeros((1, 4 * schedule.segments))).cost[0]
    assert res.start_cost == pytest.approx(start, rel=1e-12)
    assert res.cost <= res.start_cost and 1 < res.evaluations <= 13
    assert [b for _, b in res.history] == sorted((b for _, b in res.history), reverse=True)
    # the reported cost is the cost of the reported point
    assert schedule(res.x[None]).cost[0] == pytest.approx(res.cost, rel=1e-12)
    fixed = oracle.oracle_fixed(SUITE, schedule.index, BASE, budget=9, popsize=4, seed=1)
    assert fixed.cost <= fixed.start_cost
    assert fixed.start_cost == pytest.approx(
        oracle.fixed_gain_costs(BASE, SUITE, schedule.index).cost[0], rel=1e-12)
    # deterministic given the seed
    again = oracle.oracle_schedule(schedule, budget=13, popsize=4, seed=1)
    np.testing.assert_array_equal(again.x, res.x)


def test_schedule_shapes_and_resampling() -> None:
    p = np.arange(2 * 3 * 4, dtype=float).reshape(2, 3, 4)
    a = oracle.piecewise_constant(p, 7)
    assert a.shape == (2, 7, 4)
    np.testing.assert_array_equal(a[0, :, 0], [0, 0, 0, 4, 4, 8, 8])
    lin = oracle.piecewise_linear(p, 5)
    np.testing.assert_allclose(lin[0, [0, 2, 4], 0], [0, 4, 8])
    assert oracle.removed(2.0, 1.5) == pytest.approx(0.25)


def test_rate_limited_follower() -> None:
    """A 10 mm step followed at 0.1 m/s lags 0.1 s: IAE = 10 mm * 0.1 s / 2."""
    r = np.zeros(1000)
    r[100:] = 0.01
    iae = oracle.rate_limited_iae(r, 0.1, 0.2, 1e-3)
    assert iae == pytest.approx(0.5 * 0.01 * 0.1, rel=0.02)
