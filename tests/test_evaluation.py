"""Batched evaluation: agreement with single rollouts, determinism, threads, randomisation."""

from __future__ import annotations

import numpy as np
import pytest

from pneuma_gym import scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.errors import ParameterError
from pneuma_gym.evaluation import evaluate
from pneuma_gym.params import preset
from pneuma_gym.randomization import DomainRandomization, randomized_plants
from pneuma_gym.rollout import simulate

SHORT = scenarios.get_scenario("paper-heave", duration_s=3.0)


def test_batch_equals_single_rollouts() -> None:
    """Each job of the batch is the rollout simulate() runs for the same gains and seed."""
    gains = np.array([[40.0, 20.0, 0.3], [20.0, 5.0, 0.1], [80.0, 40.0, 0.5]])
    ev = evaluate("pid", gains, scenario=SHORT, plant="paper-rig", seed=3)
    for i, g in enumerate(gains):
        ro = simulate("pid", g, scenario=SHORT, plant="paper-rig", seed=3)
        assert ev.cost[i] == pytest.approx(ro.cost.total, rel=1e-12)
        assert ev.parts["sync_mm"][i, 0] == pytest.approx(ro.cost.sync_mm, rel=1e-12)
    assert ev.best == int(np.argmin(ev.cost))


def test_results_do_not_depend_on_threads_or_batch_composition() -> None:
    z = np.random.default_rng(1).uniform(-1, 1, (6, 4))
    one = evaluate("cooperative", z, normalized=True, scenario=SHORT, n_plants=2, seed=5,
                   threads=1)
    two = evaluate("cooperative", z, normalized=True, scenario=SHORT, n_plants=2, seed=5,
                   threads=2)
    np.testing.assert_array_equal(one.per_plant, two.per_plant)
    part = evaluate("cooperative", z[2:4], normalized=True, scenario=SHORT, n_plants=2, seed=5)
    np.testing.assert_array_equal(part.per_plant, one.per_plant[2:4])


def test_common_plants_for_all_gains_and_seeded_draws() -> None:
    base = preset("paper-rig")
    a = randomized_plants(base, 4, seed=9)
    b = randomized_plants(base, 4, seed=9)
    c = randomized_plants(base, 4, seed=10)
    assert a == b and a != c
    assert randomized_plants(base, 0, seed=9) == [base]
    for p in a:  # every draw stays inside its ranges
        r = DomainRandomization()
        assert r.supply_pressure[0] <= p.supply.pressure <= r.supply_pressure[1]
        for b0, b1 in zip(base.branches, p.branches, strict=True):
            assert (r.friction_scale[0] * b0.friction_scale <= b1.friction_scale
                    <= r.friction_scale[1] * b0.friction_scale)
            assert abs(b1.null_offset - b0.null_offset) <= 0.02
    ev = evaluate("pid", hand_tuned("pid").values, scenario=SHORT, n_plants=4, seed=9)
    assert ev.per_plant.shape == (1, 4)
    assert len(set(np.round(ev.per_plant[0], 9))) == 4  # the plants really differ
    assert ev.cost[0] == pytest.approx(ev.per_plant[0].mean())


def test_several_scenarios_average() -> None:
    s2 = scenarios.get_scenario("paper-single-0.5", duration_s=3.0)
    g = hand_tuned("pid").values
    both = evaluate("pid", g, scenario=[SHORT, s2])
    each = [evaluate("pid", g, scenario=s).cost[0] for s in (SHORT, s2)]
    assert both.cost[0] == pytest.approx(np.mean(each), rel=1e-12)


def test_diverging_rollouts_get_a_finite_flagged_cost(diverging_plant) -> None:
    """A rollout that diverges stops early and is charged a finite penalty, never NaN;
    the same gains on a sound plant are not."""
    gains = [[1000.0, 2000.0, 5.0], [40.0, 20.0, 0.3]]
    broken = evaluate("pid", gains, scenario=SHORT, plant=diverging_plant)
    assert np.all(np.isfinite(broken.cost)) and broken.failed.all()
    assert np.all(broken.cost >= 1000.0)
    fine = evaluate("pid", gains, scenario=SHORT)
    assert not fine.failed.any() and np.all(fine.cost < 10.0)


def test_bad_input() -> None:
    with pytest.raises(ParameterError, match="need 4 values"):
        evaluate("cooperative", [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="controller"):
        evaluate("pdi", [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="finite"):
        evaluate("pid", [np.nan, 1.0, 1.0])
    with pytest.raises(ParameterError, match="lo <= hi"):
        DomainRandomization(payload=(1.0, 0.0))
    with pytest.raises(ParameterError, match=">= 0"):
        randomized_plants(preset("ideal"), -1, seed=0)
