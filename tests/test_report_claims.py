"""The sentences of the generated reports (results/*.md) state a difference only where its
95 % interval excludes zero, and say "no clear difference" otherwise: the sweep of
``pneuma-tune bench`` (tuning/bench_report.py), its headline, the agents' headline
(agents/benchmark_report.py) and the oracles' reading (agents/oracle_report.py), each
given a table whose interval straddles zero and one whose interval excludes it."""

from __future__ import annotations

import numpy as np
import pytest

from agents.benchmark_report import lowest_agent
from agents.oracle_report import reading_lines
from pneuma_gym.stats import Difference, difference_ci
from tuning.bench import SweepPoint
from tuning.bench_report import headline_ranking, sweep_text

RNG = np.random.default_rng(0)


def test_difference_ci_excludes_zero_only_for_a_clear_difference() -> None:
    a = np.array([[1.0, 1.1], [0.9, 1.0], [1.05, 0.95]])
    clear = difference_ci(a, a + 1.0, np.mean)
    assert clear.value == pytest.approx(-1.0) and clear.upper < 0 and clear.clear
    mixed = difference_ci(np.array([0.0, 0.0, 1.2]), np.array([0.9, 1.0, 0.4]), np.mean)
    assert mixed.lower < 0 < mixed.upper and not mixed.clear
    assert difference_ci(a, a + 1.0, np.mean) == clear  # seeded: reproducible
    assert Difference(-0.69, -0.98, -0.4).interval(unit="mm") == \
        "-0.69 [-0.98, -0.40] mm, 95 % CI"
    with pytest.raises(ValueError, match="same tasks"):
        difference_ci(np.ones((3, 2)), np.ones((3, 4)))


def _point(controller: str, level: float, runs: list[list[float]] | None) -> SweepPoint:
    a = np.array(runs if runs is not None else [[1.0]])
    return SweepPoint(controller, level, 1.0, 1.0, 1.0, float(a.mean()), float(a.std()),
                      () if runs is None else tuple(map(tuple, runs)))


def test_sweep_text_says_no_clear_difference_when_the_interval_straddles_zero() -> None:
    # 0x: sub-millimetre asynchrony whose spread exceeds its mean (one tuning seed of the
    # cooperative controller lands far from the other two) -- the report's own case
    coop0 = [[0.0] * 5, [0.0] * 5, [1.2, 1.1, 1.3, 1.2, 1.0]]
    pid0 = [[0.9, 1.0, 1.1, 0.9, 1.0], [1.3, 1.2, 1.4, 1.3, 1.2], [0.5, 0.4, 0.6, 0.5, 0.4]]
    # 4x: every cooperative run far below every PID run
    coop4 = (19.0 + RNG.normal(0, 0.5, (3, 5))).tolist()
    pid4 = (33.0 + RNG.normal(0, 0.5, (3, 5))).tolist()
    text = sweep_text([_point("pid", 0, pid0), _point("cooperative", 0, coop0),
                       _point("pid", 4, pid4), _point("cooperative", 4, coop4)])
    assert "no clear difference at scatter 0x (" in text, text
    assert "less asynchrony with the cooperative controller at scatter 4x (-14." in text, text
    assert "halves" not in text and "more asynchrony" not in text
    assert text.startswith("Tuned asynchrony, cooperative / PID: 0.42 at 0x, 0.57 at 4x.")


def test_sweep_text_claims_nothing_without_the_runs() -> None:
    text = sweep_text([_point("pid", 1, None), _point("cooperative", 1, None)])
    assert "no difference claimed at scatter 1x" in text
    assert "less asynchrony" not in text and "no clear difference" not in text


def test_headline_ranks_the_lowest_method_with_its_interval() -> None:
    base = 0.4 + RNG.normal(0, 0.02, (5, 16))
    close = {"de": base, "nsga2": base + RNG.normal(0, 0.02, (5, 16)) + 0.001}
    text = headline_ranking(close)
    assert "no clear difference from the next" in text and "lower than" not in text, text
    apart = {"cmaes": base, "random": base + 0.1}
    text = headline_ranking(apart)
    assert text.startswith("cmaes (") and "; lower than the next, random 0.5" in text, text
    assert "-0.100 [" in text


def _agent_row(task: str, scores: np.ndarray) -> dict[str, object]:
    from pneuma_gym.stats import iqm

    return {"task": task, "algo": "ppo", "over_fixed": (iqm(scores), 0.0, 0.0),
            "ratio_scores": scores}


def test_lowest_agent_says_whether_it_is_clearly_lowest() -> None:
    a = 1.0 + RNG.normal(0, 0.02, (5, 16))
    rows = [_agent_row("tuning", a + 0.002), _agent_row("scheduling", a)]
    text = lowest_agent(rows)
    assert text.startswith("scheduling/ppo") and "no clear difference from the next, " \
        "tuning/ppo" in text, text
    rows = [_agent_row("residual", a - 0.08), _agent_row("scheduling", a)]
    text = lowest_agent(rows)
    assert text.startswith("residual/ppo") and "; lower than the next, scheduling/ppo" in text


def _case(fixed: float, const: float, sched: float) -> dict[str, dict[str, float]]:
    """One case's records: fixed gains, the oracle-fixed / K=1 constant and a K=8
    schedule, raw J = smoothed J (no lottery)."""
    def rec(j: float) -> dict[str, float]:
        return {"J": j, "smoothed_J": j, "smoothed_std": 0.01 * j}

    return {"fixed": rec(fixed), "oracle-fixed": rec(const), "schedule-K1": rec(const + 0.01),
            "schedule-K8": rec(sched)}


def test_oracle_reading_states_the_time_variation_only_if_clear() -> None:
    # schedules against the best constant gains: up on two cases, down on two
    mixed = {f"c{i}": _case(2.0, 1.8, 1.8 * f) for i, f in enumerate((0.9, 1.08, 0.95, 1.05))}
    text = "\n".join(reading_lines(mixed, {}, {}))
    assert "shows no clear difference from the best constant gains" in text, text
    assert "removes a further" not in text
    assert "the best oracle removes" in text  # every case gains against the fixed gains
    clear = {f"c{i}": _case(2.0, 1.8, 1.8 * f) for i, f in enumerate((0.9, 0.92, 0.95, 0.93))}
    text = "\n".join(reading_lines(clear, {}, {}))
    assert "removes a further 7.5 % [" in text, text
    assert "no clear difference" not in text
