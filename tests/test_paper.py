"""The paper-quantity table: values computed from the rollout, formatting."""

from __future__ import annotations

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.paper import PAPER_REPORTED, QUANTITIES, markdown_table, paper_quantities
from pneuma_gym.rollout import simulate


def test_quantities_match_the_rollout() -> None:
    ro = simulate("cooperative", scenario=scenarios.get_scenario("paper-heave", duration_s=6.0),
                  plant="paper-rig")
    q = paper_quantities(ro)
    assert set(q) == set(QUANTITIES)
    e = ro.pose_demand - ro.pose
    assert q["alpha_max"] == np.max(np.abs(e[:, 0]))
    assert q["beta_max"] == np.max(np.abs(e[:, 1]))
    d = (ro.demand[:, 0] - ro.demand[:, 1]) - (ro.x[:, 0] - ro.x[:, 1])
    assert q["pair_diff_max"] >= np.max(np.abs(d))
    assert 0.0 < q["h_rms"] < 0.03


def test_markdown_table_has_paper_columns_and_mean_std() -> None:
    cols = {"pid": {"h_rms": [0.001, 0.003], "alpha_max": 0.02},
            "cooperative": {"h_settling": np.inf}}
    table = markdown_table(cols, PAPER_REPORTED)
    assert "pid (paper)" in table and "cooperative (paper)" in table
    assert "2.00 ± 1.00" in table  # mean +- std of 1 and 3 mm
    assert "did not settle" in table
    assert "~10" in table  # the paper's PID asynchrony, mm
