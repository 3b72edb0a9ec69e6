"""Environments that draw their episodes from a benchmark suite (``suite=``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pneuma_gym  # noqa: F401  (registers the environments)
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.errors import ParameterError
from pneuma_gym.protocol import evaluate_suite, get_suite

SUITE = "train-v0-quick"
HAND = hand_tuned("cooperative").values


def _hand_action() -> np.ndarray:
    return layout_for("cooperative", "shared").to_normalized(np.array(HAND))


def test_gain_tuning_episode_of_a_suite_case_costs_the_case_j() -> None:
    """A suite case played in the env is the case the protocol evaluates: the reward is
    minus its J, bit for bit."""
    expected = evaluate_suite("cooperative", np.array(HAND), SUITE).per_case[0]
    env = gym.make("PneumaGym/GainTuning-v0", suite=SUITE)
    for i, j in enumerate(expected):
        env.reset(options={"suite_case": i})
        _, reward, *_ = env.step(_hand_action())
        assert reward == pytest.approx(-j, rel=1e-12, abs=0.0)


def test_draws_are_the_suites_cases_only() -> None:
    env = gym.make("PneumaGym/GainScheduling-v0", suite=SUITE)
    names = {c.scenario.name for c in get_suite(SUITE).realize_all()}
    seen = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        seen.add(info["scenario"])
    assert seen == names  # every case comes up, nothing else does
    # a random-smooth case keeps the seed the suite gave it (no re-draw per episode)
    source = env.unwrapped.task.source
    (k,) = [i for i, c in enumerate(source.suite_cases) if c.scenario.name == "random-smooth"]
    first = source.suite_episode(k).demand.copy()
    for seed in range(3):
        env.reset(seed=100 + seed, options={"suite_case": k})
        assert np.array_equal(env.unwrapped.episode.demand, first)


def test_vector_env_plays_suite_cases() -> None:
    venv = gym.make_vec("PneumaGym/GainTuning-v0", num_envs=3, suite=SUITE,
                        vectorization_mode="vector_entry_point")
    expected = evaluate_suite("cooperative", np.array(HAND), SUITE).per_case[0]
    venv.reset(seed=0)
    venv.unwrapped.reset_envs([0, 1, 2], options=[{"suite_case": i} for i in range(3)])
    res = venv.unwrapped.step_without_autoreset(np.tile(_hand_action(), (3, 1)))
    assert np.allclose(-res.reward, expected, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"suite": "train-v9"}, ParameterError, "train-v0"),
    ({"suite": SUITE, "scenario": "steps"}, ValueError, "drop scenario"),
    ({"suite": SUITE, "plant": "ideal"}, ValueError, "drop plant"),
])
def test_bad_suite_arguments_raise(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        gym.make("PneumaGym/GainTuning-v0", **kwargs)


def test_suite_case_option_is_checked() -> None:
    env = gym.make("PneumaGym/GainTuning-v0", suite=SUITE)
    with pytest.raises(ValueError, match=r"suite_case = 3 must be a case index in 0\.\.2"):
        env.reset(options={"suite_case": 3})
    plain = gym.make("PneumaGym/GainTuning-v0")
    with pytest.raises(ValueError, match="needs an env made with suite"):
        plain.reset(options={"suite_case": 0})


def test_episode_case_sensor_seed_means_what_simulate_takes() -> None:
    """``EpisodeCase(..., sensor_seed=s)`` has the sensor noise of ``simulate(seed=s)``."""
    from pneuma_gym import simulate
    from pneuma_gym.envs.episodes import EpisodeCase

    short = "paper-single-0.5"
    env = gym.make("PneumaGym/GainTuning-v0", scenario=short)
    for s in (0, 7):
        env.reset(options={"case": EpisodeCase(short, None, s)})
        _, reward, *_ = env.step(_hand_action())
        j = simulate(hand_tuned("cooperative"), scenario=short, plant="paper-rig", seed=s)
        assert reward == pytest.approx(-j.cost.total, rel=1e-12, abs=0.0)
