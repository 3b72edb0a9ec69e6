"""The env API around the tasks: EnvConfig, reset options and episode cases, observation
names, the vector env's public halves of an autoreset, and the docstring examples."""

from __future__ import annotations

import dataclasses
import doctest
import importlib

import gymnasium as gym
import numpy as np
import pytest

from pneuma_gym import scenarios
from pneuma_gym.cost import CostWeights
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.envs.config import EnvConfig
from pneuma_gym.envs.episodes import EpisodeCase
from pneuma_gym.envs.rows import KernelState
from pneuma_gym.randomization import DomainRandomization

SHORT = scenarios.get_scenario("paper-heave", duration_s=0.6)
DR = DomainRandomization()


# --- EnvConfig ----------------------------------------------------------------------
def test_env_config_is_frozen_and_fills_defaults() -> None:
    config = EnvConfig(scenario=[SHORT, "paper-heave"], weights=None, solver=None)
    assert config.scenario == (SHORT, "paper-heave")  # a list becomes a tuple
    assert config.weights == CostWeights() and config.solver.control_period == 1e-3
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.plant = "ideal"  # type: ignore[misc]
    assert EnvConfig(decision_interval_s=0.05).decision_ticks == 50


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"scenario": 3}, TypeError, "scenario must be"),
    ({"scenario": []}, ValueError, "scenario list is empty"),
    ({"plant": 1.0}, TypeError, "plant must be"),
    ({"randomization": "yes"}, TypeError, "randomization must be DomainRandomization"),
    ({"weights": {"tracking": 1}}, TypeError, "weights must be CostWeights"),
    ({"options": "mean"}, TypeError, "options must be"),
    ({"solver": 1e-3}, TypeError, "solver must be Solver"),
    ({"render_mode": "ansi"}, ValueError, "render_mode 'ansi' is not one of"),
    ({"decision_interval_s": 0.0005}, ValueError, "whole number"),
    ({"decision_interval_s": float("nan")}, ValueError, "whole number"),
    ({"decision_interval_s": "fast"}, TypeError, "must be a number"),
])
def test_env_config_rejects_bad_arguments(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        EnvConfig(**kwargs)


def test_unknown_keywords_name_a_suggestion_and_every_valid_argument() -> None:
    with pytest.raises(TypeError, match="did you mean 'max_scale'") as exc:
        gym.make("PneumaGym/GainScheduling-v0", max_scal=2.0)
    for name in ("controller", "gain_layout", "action_mode", "base_gains", "max_scale",
                 "scenario", "plant", "randomization", "weights", "options", "solver",
                 "decision_interval_s", "render_mode"):
        assert name in str(exc.value)
    with pytest.raises(TypeError, match="argument of GainTuningEnv 'decision_interval_s'"):
        gym.make("PneumaGym/GainTuning-v0", decision_interval_s=0.05)
    with pytest.raises(TypeError, match="did you mean 'residual_scale'"):
        gym.make("PneumaGym/ValveControl-v0", residual_scal=0.5)


def test_options_of_the_other_controller_raise_at_construction() -> None:
    from pneuma_gym.controllers.config import PIDOptions

    with pytest.raises(ValueError, match="cooperative controller takes CooperativeOptions"):
        gym.make("PneumaGym/GainTuning-v0", options=PIDOptions())


# --- reset options and episode cases --------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_options_none_and_empty_draw_and_unknown_keys_raise(env_id: str) -> None:
    env = gym.make(env_id, scenario=SHORT, randomization=DR)
    a, _ = env.reset(seed=4)
    b, _ = env.reset(seed=4, options={})
    c, _ = env.reset(seed=4, options=None)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    with pytest.raises(ValueError, match="unknown reset option 'scenario'; valid keys: case"):
        env.reset(options={"scenario": "paper-heave"})
    with pytest.raises(TypeError, match="EpisodeCase"):
        env.reset(options={"case": ("paper-heave", 1, 2)})


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_an_episode_case_plays_the_same_episode_whatever_the_generator(env_id: str) -> None:
    case = EpisodeCase(SHORT, plant_seed=3, sensor_seed=11)
    runs = []
    for seed in (0, 1):
        env = gym.make(env_id, scenario="paper-heave", randomization=DR)
        obs, info = env.reset(seed=seed, options={"case": case})
        assert info["scenario"] == "paper-heave"
        out = [obs]
        for _ in range(2):
            obs, r, term, trunc, _ = env.step(np.full(env.action_space.shape, 0.2, np.float32))
            out += [obs, np.array([r])]
            if term or trunc:
                break
        assert env.unwrapped.episode.demand.shape[0] == 600  # the case's scenario (0.6 s)
        runs.append(np.concatenate([np.ravel(x) for x in out]))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = gym.make(env_id, scenario=SHORT, randomization=DR).unwrapped
    other.reset(options={"case": dataclasses.replace(case, plant_seed=4)})
    assert other.episode.params != env.unwrapped.episode.params  # another plant


def test_episode_case_checks() -> None:
    with pytest.raises(ValueError, match="sensor_seed"):
        EpisodeCase("paper-heave", None, -1)
    with pytest.raises(ValueError, match="plant_seed"):
        EpisodeCase("paper-heave", -2, 0)
    env = gym.make("PneumaGym/GainTuning-v0", scenario=SHORT)
    with pytest.raises(ValueError, match="no randomization"):
        env.reset(options={"case": EpisodeCase(SHORT, 1, 0)})
    obs, _ = env.reset(options={"case": EpisodeCase(SHORT, None, 0)})
    assert not obs[:14].any()  # the nominal plant


# --- observation names ----------------------------------------------------------------
@pytest.mark.parametrize(("env_id", "kwargs"), [
    ("PneumaGym/GainTuning-v0", {}), ("PneumaGym/GainTuning-v0", {"gain_layout": "per-loop"}),
    ("PneumaGym/GainScheduling-v0", {"controller": "pid", "gain_layout": "per-loop"}),
    ("PneumaGym/GainScheduling-v0", {}), ("PneumaGym/ValveControl-v0", {})])
def test_observation_names_match_the_observation(env_id: str, kwargs: dict) -> None:
    env = gym.make(env_id, scenario=SHORT, **kwargs).unwrapped
    names = env.observation_names
    assert isinstance(names, tuple) and len(names) == env.observation_space.shape[0]
    assert len(set(names)) == len(names) and all(isinstance(n, str) for n in names)
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point",
                        scenario=SHORT, **kwargs)
    assert venv.observation_names == names


def test_observation_names_say_what_the_channel_is() -> None:
    gs = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT).unwrapped
    assert gs.observation_names[:3] == ("err_leg1_mm/30", "err_leg2_mm/30", "err_leg3_mm/30")
    assert gs.observation_names[27:] == ("gain_Kp_a_norm", "gain_Ki_a_norm", "gain_Kp_d_norm",
                                         "gain_Ki_d_norm")
    obs, _ = gs.reset(seed=0)
    i = gs.observation_names.index("demand_step_leg1_mm/30")
    demand = gs.episode.demand
    assert obs[i] == np.float32((demand[1, 0] - demand[0, 0]) / 0.03)
    gt = gym.make("PneumaGym/GainTuning-v0", scenario=SHORT).unwrapped
    obs, _ = gt.reset(seed=0)
    assert obs[gt.observation_names.index("duration_s/20")] == np.float32(0.6 / 20)


# --- the vector env's public API ------------------------------------------------------
def test_step_without_autoreset_and_reset_envs() -> None:
    n = 3
    venv = gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", scenario=SHORT).unwrapped
    assert not hasattr(venv, "envs")  # no whole sub-env objects
    assert len(venv.np_randoms) == n
    single = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT)
    obs, infos = venv.reset_envs([0, 1, 2], seeds=[5, 6, 7])
    assert infos == [{"scenario": "paper-heave"}] * n
    np.testing.assert_array_equal(obs[1], single.reset(seed=6)[0])
    zero = np.zeros((n, 4), dtype=np.float32)
    for _ in range(12):  # 0.6 s / 50 ms: the episodes end, nothing is reset
        res = venv.step_without_autoreset(zero)
    assert res.truncated.all() and res.obs.shape == (n, 31)
    with pytest.raises(RuntimeError, match="ended"):
        venv.step_without_autoreset(zero)
    obs, infos = venv.reset_envs(np.array([2]), options=[{"case": EpisodeCase(SHORT, None, 1)}])
    assert obs.shape == (1, 31) and len(infos) == 1
    with pytest.raises(ValueError, match="indices"):
        venv.reset_envs([3])
    with pytest.raises(ValueError, match="seeds"):
        venv.reset_envs([0, 1], seeds=[1])
    # step() autoresets the rows whose episode ended (0 and 1), steps row 2
    _, rew, _, _, infos = venv.step(zero)
    assert rew[0] == rew[1] == 0 and rew[2] != 0
    assert list(infos["_scenario"]) == [True, True, False]


def test_kernel_state_is_read_only_views() -> None:
    assert not hasattr(KernelState, "failed")
    env = gym.make("PneumaGym/ValveControl-v0", scenario=SHORT).unwrapped
    env.reset(seed=0)
    with pytest.raises(AttributeError):
        env.kernel_state.tick = 3  # type: ignore[misc]


# --- docstring examples ---------------------------------------------------------------
@pytest.mark.parametrize("module", ["gain_tuning", "gain_scheduling", "valve_control"])
def test_env_docstring_examples_run(module: str) -> None:
    mod = importlib.import_module(f"pneuma_gym.envs.{module}")
    tests = doctest.DocTestFinder().find(mod)
    assert sum(len(t.examples) for t in tests) >= 8
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for t in tests:
        runner.run(t)
    assert runner.failures == 0
