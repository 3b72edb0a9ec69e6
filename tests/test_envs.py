"""Gymnasium environments: API conformance, determinism, vector env, SB3, bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pneuma_gym import scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.cost import A_TIME, cost_from_sums
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.envs.features import positions
from pneuma_gym.plant import layout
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
        # the checker also renders in "human" mode, which warns on this headless machine
        # (tested in test_human_render_without_a_display_warns_once_and_returns_none)
        warnings.filterwarnings("ignore", message=".*render_mode='human' needs a display")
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
    x = positions(env.unwrapped.kernel_state.y)
    assert x[0] > 0.01 and x[2] < -0.01 and abs(x[1]) < x[0]
    np.testing.assert_allclose(obs[-3:], [1.0, 0.0, -1.0])


def test_interval_reward_and_observation_follow_their_formulas() -> None:
    """The compiled interval math is, bit for bit, cost_from_sums of the interval's sums
    (weighted by the interval's share of the episode) and the observation table of
    GainScheduling-v0, demand preview included, written in numpy."""
    env = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT, preview_intervals=2,
                   randomization=DomainRandomization()).unwrapped
    env.reset(seed=3)
    st, ep, dt = env.kernel_state, env.episode, env.solver.control_period
    g = ep.packed.glob
    p_atm, span = g[layout.G_P_ATM], g[layout.G_P_SUPPLY] - g[layout.G_P_ATM]
    rng, integ, n = np.random.default_rng(1), np.zeros(3), ep.demand.shape[0]
    for _ in range(13):  # to the end of the 0.6 s episode
        a = rng.uniform(-1.5, 1.5, 4).astype(np.float32)
        before, k_before = st.cost_sums.copy(), st.tick
        obs, r, _term, trunc, info = env.step(a)
        delta, k = st.cost_sums - before, st.tick
        c = cost_from_sums(delta, delta[A_TIME], env.ticks, False, env.weights)
        assert (r, info["cost"], info["tracking_mm"], info["sync_mm"], info["chatter"],
                info["end_stop_fraction"], info["action_rate"], info["t"]) == (
            -c.total * (k - k_before) / n, c.total, c.tracking_mm, c.sync_mm, c.chatter,
            c.end_stop_fraction, 0.0, k * dt)
        cyl = st.y[: 3 * layout.N_CYL_STATE].reshape(3, layout.N_CYL_STATE)
        x, v = cyl[:, layout.S_X], cyl[:, layout.S_V]
        integ += (ep.demand[k - 1] - x) * delta[A_TIME]
        d, d_next = ep.demand[min(k, n - 1)], ep.demand[min(k + 1, n - 1)]
        e, j = d - x, [1, 2, 0]
        gains = env.layout.to_normalized(env.gains_for(np.clip(a.astype(float), -1, 1)))
        ref = np.concatenate([
            e / 0.03, 0.5 * (e + e[j]) / 0.01, (e - e[j]) / 0.01, integ / 0.03, d / 0.05,
            v / 0.3, (cyl[:, layout.S_P_CAP] - p_atm) / span,
            (cyl[:, layout.S_P_ROD] - p_atm) / span, (d_next - d) / 0.03,
            (ep.demand[min(k + env.ticks, n - 1)] - d) / 0.03,
            (ep.demand[min(k + 2 * env.ticks, n - 1)] - d) / 0.03, gains])
        np.testing.assert_array_equal(obs, np.clip(ref, -10.0, 10.0).astype(np.float32))
        if trunc:
            break
    assert trunc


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


def test_native_vector_env_autoresets_in_next_step_mode() -> None:
    n = 3
    venv = gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", scenario=SHORT)
    venv.reset(seed=10)
    for step in range(14):
        _, rew, term, trunc, infos = venv.step(np.zeros((n, 4), dtype=np.float32))
        if step == 11:
            assert trunc.all() and not term.any()  # 0.6 s / 50 ms
            assert infos["_cost"].all() and "scenario" not in infos
        if step == 12:  # NEXT_STEP autoreset: reward 0, flags cleared, the reset's info
            assert np.all(rew == 0) and not term.any() and not trunc.any()
            assert infos["_scenario"].all() and "cost" not in infos
            assert list(infos["scenario"]) == ["paper-heave"] * n
    assert infos["_cost"].all() and infos["cost"].dtype == np.float64


@pytest.mark.parametrize(("env_id", "steps"), [("PneumaGym/GainTuning-v0", 5),
                                               ("PneumaGym/GainScheduling-v0", 30),
                                               ("PneumaGym/ValveControl-v0", 110)])
def test_native_vector_env_is_exactly_independent_single_envs(env_id: str, steps: int) -> None:
    """Same seeds and actions: bit for bit the observations, rewards, flags and infos of
    independent single envs, through NEXT_STEP autoresets that the two episode lengths
    (0.6 s and 0.43 s, drawn per episode) stagger; 0.43 s ends in a partial interval."""
    n = 3
    kw = {"scenario": [SHORT, scenarios.get_scenario("paper-heave", duration_s=0.43)],
          "randomization": DomainRandomization()}
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=10 + i)[0])
    rng = np.random.default_rng(0)
    done, resets, lengths = np.zeros(n, dtype=bool), 0, set()
    for _ in range(steps):
        acts = rng.uniform(-1.2, 1.2, venv.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, infos = venv.step(acts)
        assert obs.dtype == np.float32 and rew.dtype == np.float64
        for i, env in enumerate(singles):
            if done[i]:
                (o, info), r, te, tr = env.reset(), 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, info = env.step(acts[i])
            np.testing.assert_array_equal(obs[i], o)
            assert (rew[i], term[i], trunc[i]) == (r, te, tr)
            for k in (k for k in infos if not k.startswith("_")):
                assert infos[f"_{k}"][i] == (k in info)
                if k in info and isinstance(info[k], dict):  # Gymnasium's nested form
                    assert {g: infos[k][g][i] for g in info[k]} == info[k], k
                elif k in info:
                    assert infos[k][i] == info[k], k
            if te or tr:
                lengths.add(env.unwrapped.kernel_state.tick)
        done = term | trunc
    assert resets >= n  # every sub-env was autoreset
    assert env_id.endswith("GainTuning-v0") or len(lengths) == 2  # both lengths ran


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


def test_human_render_without_a_display_warns_once_and_returns_none() -> None:
    """'human' shows the 3-D view in a matplotlib window; with a non-interactive backend
    (Agg: no display) it warns once, draws nothing and returns None."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    env = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT, render_mode="human")
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.step(np.zeros(4, dtype=np.float32))  # steps render in human mode
        assert env.render() is None
        env.step(np.zeros(4, dtype=np.float32))
    display = [w for w in caught if "needs a display" in str(w.message)]
    assert len(display) == 1 and "agg" in str(display[0].message).lower()
    renderer = env.unwrapped._renderer
    assert renderer is not None and renderer._window is None
    env.close()
    assert env.unwrapped._renderer is None
