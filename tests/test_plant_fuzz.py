"""No numerical failure anywhere inside the declared parameter ranges (property-based).

Hypothesis draws cases of :mod:`pneuma_gym.robustness`: a plant anywhere in the declared
ranges (about 30 % of its fields perturbed, log-uniformly where a range is wide), a
controller with random gains and a library scenario; the closed loop must never leave its
physical bounds. The CI runs ``PNEUMA_FUZZ_PLANTS`` cases (default 120, ~15 s); the full
count is ``reliability/fuzz_plants.py --n 10000`` (docs/reliability.md).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneuma_gym.errors import ParameterError
from pneuma_gym.params import from_dict, to_dict
from pneuma_gym.plant import Solver, pack
from pneuma_gym.plant.integrator import check_stiffness
from pneuma_gym.random_params import draw_value, perturbed_fields, random_valid_params
from pneuma_gym.robustness import fuzz, run_case

N_CASES = int(os.environ.get("PNEUMA_FUZZ_PLANTS", "120"))


@pytest.mark.slow
@settings(max_examples=N_CASES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(index=st.integers(0, 2**31 - 1), seed=st.integers(0, 2**16))
def test_no_valid_plant_fails_numerically(index: int, seed: int) -> None:
    case = run_case(index, seed, duration=0.3)
    assert not case.error, (case.fields, case.controller, case.gains, case.scenario)


def test_the_drawn_plants_pass_every_check_and_spread_over_the_ranges() -> None:
    """Each draw is a valid plant (it packs) that differs from paper-rig in about 30 % of
    its fields, some by decades."""
    fields = []
    for i in range(40):
        params = random_valid_params(np.random.default_rng([7, i]))
        pack(params)  # the run-time checks
        assert from_dict(to_dict(params)) == params
        fields.append(perturbed_fields(params))
    counts = [len(f) for f in fields]
    assert 8 < np.mean(counts) < 25  # of ~60 fields
    areas = [f["valve.effective_area"] for f in fields if f.get("valve.effective_area", 0) > 0]
    assert max(areas) / min(areas) > 100


def test_draws_are_reproducible() -> None:
    a = random_valid_params(np.random.default_rng(3))
    assert a == random_valid_params(np.random.default_rng(3))
    assert a != random_valid_params(np.random.default_rng(4))
    first, again = vars(run_case(5, 1, 0.1)), vars(run_case(5, 1, 0.1))
    first.pop("wall_s"), again.pop("wall_s")
    assert first == again


def test_draw_value_respects_the_range_and_its_scale() -> None:
    rng = np.random.default_rng(0)
    wide = [draw_value(rng, 1e-6, 1.0) for _ in range(2000)]
    assert min(wide) >= 1e-6 and max(wide) <= 1.0
    assert np.mean(np.array(wide) < 1e-3) > 0.4  # log-uniform: half the draws below 1e-3
    narrow = [draw_value(rng, 0.9, 0.999) for _ in range(200)]
    assert min(narrow) >= 0.9 and max(narrow) <= 0.999
    zero = [draw_value(rng, 0.0, 1e-3) for _ in range(2000)]
    assert 0.05 < np.mean(np.array(zero) == 0.0) < 0.15
    with pytest.raises(ParameterError, match=r"fraction = 1.5"):
        random_valid_params(rng, fraction=1.5)


def test_the_report_counts_refusals_and_failures() -> None:
    """fuzz() runs every case; a draw the stiffness check refuses is redrawn, and counted
    with its message (a few percent of draws)."""
    report = fuzz(40, seed=11, duration=0.1)
    assert report.n == 40 and not report.failures and not report.rejected
    cases = [run_case(i, 11, 0.1) for i in range(40)]
    assert report.refused == sum(len(c.refused) for c in cases)
    assert report.refusals == [c.refused[0] for c in cases if c.refused]
    for message in report.refusals:
        assert "too fast for this model" in message and "Solver(physics_dt=...)" in message
    refused = 0
    for i in range(200):
        params = random_valid_params(np.random.default_rng([11, i]))
        try:
            check_stiffness(pack(params), Solver())
        except ParameterError:
            refused += 1
    assert 0 < refused < 30
