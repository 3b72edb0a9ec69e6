"""Gymnasium environments: API conformance, determinism, vector env, SB3, bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pneuma_gym
from pneuma_gym import scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.randomization import DomainRandomization
from pneuma_gym.rollout import simulate

SHORT = scenarios.get_scenario("paper-heave", duration_s=0.6)


def test_registered_on_import_and_by_module_prefix() -> None:
    for env_id in ENV_IDS:
        assert env_id in gym.registry
    env = gym.make("pneuma_gym:PneumaGym/GainTuning-v0", scenario=SHORT)
    assert env.unwrapped.__class__.__name__ == "GainTuningEnv"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker_passes_without_warnings(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, scenario=SHORT)
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_and_step_types(env_id: str) -> None:
    env = gym.make(env_id, scenario=SHORT)
    assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert np.all(np.isfinite(env.observation_space.low))
    obs, _info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, r, term, trunc, _info = env.step(env.action_space.sample())
    assert type(term) is bool and type(trunc) is bool and isinstance(r, float)
    assert env.observation_space.contains(obs)
    assert np.isfinite(r)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_reset_is_reproducible(env_id: str) -> None:
    kw = {"scenario": SHORT, "randomization": DomainRandomization()}
    a, b = gym.make(env_id, **kw), gym.make(env_id, **kw)
    rng = np.random.default_rng(0)
    acts = [rng.uniform(-1, 1, a.action_space.shape).astype(np.float32) for _ in range(3)]
    runs = []
    for env in (a, b):
        o, _ = env.reset(seed=42)
        out = [o]
        for act in acts:
            o, r, term, trunc, _ = env.step(act)
            out += [o, np.array([r])]
            if term or trunc:
                break
        runs.append(np.concatenate([np.ravel(x) for x in out]))
    np.testing.assert_array_equal(runs[0], runs[1])
    o1, _ = a.reset(seed=1)
    o2, _ = a.reset(seed=2)
    assert not np.array_equal(o1, o2)  # different plants drawn


def test_gain_tuning_reward_is_minus_the_rollout_cost() -> None:
    """One step of GainTuning-v0 is exactly a simulate() rollout (same plant, same noise
    when the seeds agree is not required: compare the noise-free cost parts)."""
    env = gym.make("PneumaGym/GainTuning-v0", controller="pid", scenario=SHORT, plant="ideal")
    env.reset(seed=0)
    gs = hand_tuned("pid")
    z = env.unwrapped.layout.to_normalized(gs.values)
    _, r, term, trunc, info = env.step(z.astype(np.float32))
    assert term and not trunc
    assert info["gains"]["Kp"] == pytest.approx(gs.values[0], rel=1e-5)
    ro = simulate("pid", gs, scenario=SHORT, plant="ideal")
    assert r == pytest.approx(-info["cost"])
    assert info["tracking_mm"] == pytest.approx(ro.cost.tracking_mm, rel=0.05)


def test_gain_scheduling_with_zero_action_is_the_base_controller() -> None:
    """scale mode, action 0 every interval == the hand-tuned controller for the episode."""
    env = gym.make("PneumaGym/GainScheduling-v0", controller="cooperative", scenario=SHORT,
                   plant="ideal")
    env.reset(seed=0)
    total, n, done = 0.0, 0, False
    while not done:
        _, _r, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
        total += info["tracking_mm"]
        n += 1
        done = term or trunc
    assert trunc and n == 12  # 0.6 s / 50 ms, truncated at the scenario's end
    ro = simulate("cooperative", scenario=SHORT, plant="ideal")
    assert total / n == pytest.approx(ro.cost.tracking_mm, rel=0.05)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4, dtype=np.float32))


def test_valve_control_direct_commands_reach_the_valves() -> None:
    env = gym.make("PneumaGym/ValveControl-v0", scenario=SHORT, plant="ideal")
    env.reset(seed=0)
    for _ in range(20):
        obs, *_ = env.step(np.array([1.0, 0.0, -1.0], dtype=np.float32))
    x = pneuma_gym.envs.common.positions(env.unwrapped.kernel_state.y)
    assert x[0] > 0.01 and x[2] < -0.01 and abs(x[1]) < x[0]
    np.testing.assert_allclose(obs[-3:], [1.0, 0.0, -1.0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_actions_raise_and_out_of_range_clips(env_id: str) -> None:
    env = gym.make(env_id, scenario=SHORT)
    env.reset(seed=0)
    shape = env.action_space.shape
    with pytest.raises(ValueError, match="finite"):
        env.unwrapped.step(np.full(shape, np.nan))
    with pytest.raises(ValueError, match="shape"):
        env.unwrapped.step(np.zeros(shape[0] + 1))
    a = gym.make(env_id, scenario=SHORT)
    b = gym.make(env_id, scenario=SHORT)
    a.reset(seed=3)
    b.reset(seed=3)
    ra = a.unwrapped.step(np.full(shape, 5.0))[1]
    rb = b.unwrapped.step(np.full(shape, 1.0))[1]
    assert ra == rb


def test_unknown_arguments_list_the_valid_ones() -> None:
    with pytest.raises(TypeError, match="did you mean 'scenario'"):
        gym.make("PneumaGym/GainTuning-v0", scenaro="paper-heave")
    with pytest.raises(ValueError, match="controller"):
        gym.make("PneumaGym/GainTuning-v0", controller="lqr")
    with pytest.raises(ValueError, match="action_mode"):
        gym.make("PneumaGym/GainScheduling-v0", action_mode="relative")
    with pytest.raises(ValueError, match="whole number"):
        gym.make("PneumaGym/GainScheduling-v0", decision_interval_s=0.0125 + 1e-4)
    with pytest.raises(ValueError, match="scenario"):
        gym.make("PneumaGym/ValveControl-v0", scenario="paper-heav")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_render(env_id: str) -> None:
    env = gym.make(env_id, scenario=SHORT, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 5  # something is drawn
    env.close()


def test_native_vector_env_matches_single_envs_and_autoresets() -> None:
    n = 3
    venv = gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", scenario=SHORT)
    singles = [gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT) for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(obs[i], o)
    rng = np.random.default_rng(0)
    for step in range(14):
        acts = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        obs, rew, term, trunc, infos = venv.step(acts)
        if step < 12:
            for i, env in enumerate(singles):
                o, r, te, tr, _ = env.step(acts[i])
                np.testing.assert_allclose(obs[i], o, rtol=0, atol=0)
                assert rew[i] == r and term[i] == te and trunc[i] == tr
        if step == 11:
            assert trunc.all()
        if step == 12:  # NEXT_STEP autoreset: reward 0, flags cleared
            assert np.all(rew == 0) and not term.any() and not trunc.any()
    assert "cost" in infos and "_cost" in infos


def test_native_vector_env_is_thread_independent() -> None:
    import numba

    def run(threads: int) -> np.ndarray:
        old = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            venv = gym.make_vec("PneumaGym/ValveControl-v0", num_envs=4,
                                vectorization_mode="vector_entry_point", scenario=SHORT)
            venv.reset(seed=0)
            out = [venv.step(np.full((4, 3), 0.3 * k, dtype=np.float32))[0] for k in (1, -1)]
            return np.concatenate(out)
        finally:
            numba.set_num_threads(old)

    np.testing.assert_array_equal(run(1), run(2))


def test_human_render_draws_without_a_display() -> None:
    """'human' shows the same 3-D view in a matplotlib window (headless here: Agg)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    env = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT, render_mode="human")
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Agg is non-interactive
        env.step(np.zeros(4, dtype=np.float32))  # steps render in human mode
        assert env.render() is None
    renderer = env.unwrapped._renderer
    assert renderer is not None and renderer._window is not None
    img = renderer._window[1].get_array()
    assert img.shape[2] == 3 and np.asarray(img).std() > 5
    env.close()
    assert env.unwrapped._renderer is None
