"""Interval-env rewards add up to the episode cost J; failures cost more than finishing;
demand preview, action-rate cost, reward scale and base gains from a file."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from pneuma_gym import scenarios
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.cost import CostWeights
from pneuma_gym.envs.episodes import EpisodeCase
from pneuma_gym.envs.features import preview_names
from pneuma_gym.errors import ParameterError
from pneuma_gym.rollout import simulate

SHORT = scenarios.get_scenario("paper-heave", duration_s=0.6)
GAINS = (150.0, 30.0, 250.0, 20.0)


def _episode(env: gym.Env, action: np.ndarray, seed: int = 0) -> tuple[float, list[dict]]:
    """Return and infos of an episode of ``action`` held throughout; the episode's sensor
    noise is that of ``simulate(seed=seed)``."""
    env.reset(options={"case": EpisodeCase(env.unwrapped.task.config.scenario, None, seed)})
    ret, infos, done = 0.0, [], False
    while not done:
        _obs, r, term, trunc, info = env.step(action)
        ret += r
        infos.append(info)
        done = term or trunc
    return ret, infos


@pytest.mark.parametrize(("env_id", "kwargs", "action"), [
    ("PneumaGym/GainScheduling-v0", {"base_gains": GAINS}, np.zeros(4, np.float32)),
    ("PneumaGym/ValveControl-v0", {"mode": "residual", "base_gains": GAINS},
     np.zeros(3, np.float32)),
])
def test_return_of_a_fixed_gain_episode_is_minus_the_rollout_cost(env_id, kwargs,
                                                                 action) -> None:
    """Scheduling the base gains (or adding no residual) reproduces simulate(): the
    episode's return is -J of the rollout, the figure the tuners minimise."""
    env = gym.make(env_id, scenario=SHORT, **kwargs)
    ret, _ = _episode(env, action)
    j = simulate("cooperative", GAINS, scenario=SHORT, seed=0).cost.total
    assert ret == pytest.approx(-j, rel=1e-9)
    scaled = gym.make(env_id, scenario=SHORT, reward_scale=0.01, **kwargs)
    assert _episode(scaled, action)[0] == pytest.approx(0.01 * ret, rel=1e-12)


@pytest.mark.parametrize(("env_id", "kwargs"), [("PneumaGym/GainScheduling-v0", {}),
                                                 ("PneumaGym/ValveControl-v0",
                                                  {"mode": "residual"})])
def test_a_failure_costs_failure_penalty_times_two_minus_the_fraction_done(
        env_id, kwargs, diverging_plant) -> None:
    scenario = scenarios.get_scenario("paper-heave", duration_s=2.0)
    env = gym.make(env_id, scenario=scenario, plant=diverging_plant, decision_interval_s=0.02,
                   **kwargs)
    n_act = env.action_space.shape[0]
    ret, infos = _episode(env, np.zeros(n_act, np.float32))
    assert infos[-1]["failed"]
    # the fraction done is the time of the ticks completed, as simulate() counts it
    failed_at = simulate("cooperative", scenario=scenario, plant=diverging_plant
                         ).info["failed_at_s"]
    assert 0.0 < failed_at <= infos[-1]["t"]
    done = failed_at / 2.0
    penalty = CostWeights().failure_penalty
    assert ret == pytest.approx(-penalty * (2.0 - done), rel=1e-9)
    assert ret < -penalty  # any finished episode costs less than failure_penalty


def test_preview_channels_hold_the_demand_ahead_and_are_named() -> None:
    env = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT, preview_intervals=3)
    u = env.unwrapped
    assert env.observation_space.shape == (27 + 9 + 4,)
    assert u.observation_names[27:36] == preview_names(3)
    assert preview_names(1) == ("preview1_leg1_mm/30", "preview1_leg2_mm/30",
                                "preview1_leg3_mm/30")
    obs, _ = env.reset(seed=0)
    d = u.episode.demand
    for j in range(1, 4):
        np.testing.assert_allclose(obs[27 + 3 * (j - 1):30 + 3 * (j - 1)],
                                   (d[j * u.ticks] - d[0]) / 0.03, rtol=1e-6, atol=1e-7)
    for _ in range(11):  # near the end the preview holds the last demand
        obs, *_ = env.step(np.zeros(4, np.float32))
    k = u.kernel_state.tick
    np.testing.assert_allclose(obs[33:36], (d[-1] - d[k]) / 0.03, rtol=1e-6, atol=1e-7)


def test_action_rate_penalty_charges_changes_only() -> None:
    kw = dict(scenario=SHORT, base_gains=GAINS)
    plain = gym.make("PneumaGym/GainScheduling-v0", **kw)
    penalised = gym.make("PneumaGym/GainScheduling-v0", action_rate_penalty=2.0, **kw)
    still = np.zeros(4, np.float32)
    assert _episode(penalised, still)[0] == _episode(plain, still)[0]
    plain.reset(seed=0)
    penalised.reset(seed=0)
    a = np.array([0.5, -0.5, 0.0, 1.0], np.float32)
    _, r0, *_ = plain.step(a)
    _, r1, *_, info1 = penalised.step(a)
    n = plain.unwrapped.episode.demand.shape[0]
    cost = 2.0 * np.mean(a.astype(float) ** 2)
    assert info1["action_rate"] == pytest.approx(cost)
    assert r1 - r0 == pytest.approx(-cost * plain.unwrapped.ticks / n)
    *_, info2 = penalised.step(a)   # the same action again costs nothing more
    assert info2["action_rate"] == 0.0


def test_base_gains_from_a_best_gains_json(tmp_path) -> None:
    path = tmp_path / "best_gains.json"
    path.write_text(json.dumps({"controller": "cooperative", "layout": "shared",
                                "gains": dict(zip(("Kp_a", "Ki_a", "Kp_d", "Ki_d"), GAINS,
                                                  strict=True))}))
    env = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT, base_gains=str(path))
    np.testing.assert_array_equal(env.unwrapped.task.base_gains, GAINS)
    per_loop = gym.make("PneumaGym/GainScheduling-v0", scenario=SHORT, base_gains=path,
                        gain_layout="per-loop")
    np.testing.assert_array_equal(per_loop.unwrapped.task.base_gains, np.tile(GAINS, 3))
    valve = gym.make("PneumaGym/ValveControl-v0", scenario=SHORT, mode="residual",
                     base_gains=path)
    assert _episode(valve, np.zeros(3, np.float32))[0] == pytest.approx(
        -simulate("cooperative", GAINS, scenario=SHORT).cost.total, rel=1e-9)
    hand_tuned("pid").save(tmp_path / "pid.json")
    with pytest.raises(ParameterError, match="holds pid gains; this env runs the cooperative"):
        gym.make("PneumaGym/GainScheduling-v0", base_gains=tmp_path / "pid.json")
    with pytest.raises(ParameterError, match="does not exist"):
        gym.make("PneumaGym/GainScheduling-v0", base_gains=str(tmp_path / "none.json"))


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"preview_intervals": -1}, ValueError, r"preview_intervals = -1 must be a whole number"),
    ({"preview_intervals": 1.5}, ValueError, r"preview_intervals = 1.5"),
    ({"preview_intervals": True}, ValueError, r"preview_intervals = True"),
    ({"preview_intervals": 41}, ValueError, r"in \[0, 40\]"),
    ({"reward_scale": 0.0}, ValueError, r"reward_scale = 0.0 must be a finite number > 0"),
    ({"reward_scale": "big"}, TypeError, r"reward_scale must be a number, got 'big'"),
    ({"action_rate_penalty": -1.0}, ValueError, r"action_rate_penalty = -1.0 .* >= 0"),
    ({"action_rate_penalty": float("nan")}, ValueError, r"action_rate_penalty = nan"),
])
def test_bad_shaping_arguments_raise_naming_the_value(kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        gym.make("PneumaGym/GainScheduling-v0", **kwargs)


def test_the_per_episode_tuner_takes_reward_scale_but_no_interval_arguments() -> None:
    env = gym.make("PneumaGym/GainTuning-v0", scenario=SHORT, reward_scale=0.5)
    env.reset(seed=0)
    _obs, r, *_, info = env.step(np.zeros(4, np.float32))
    assert r == pytest.approx(-0.5 * info["cost"])
    for name in ("preview_intervals", "action_rate_penalty"):
        with pytest.raises(TypeError, match=name):
            gym.make("PneumaGym/GainTuning-v0", **{name: 1})


def test_the_per_episode_tuner_in_scale_mode_corrects_given_gains() -> None:
    env = gym.make("PneumaGym/GainTuning-v0", scenario=SHORT, action_mode="scale",
                   base_gains=GAINS, max_scale=2.0)
    ret, _ = _episode(env, np.zeros(4, np.float32))
    assert ret == pytest.approx(-simulate("cooperative", GAINS, scenario=SHORT).cost.total,
                                rel=1e-9)
    _, infos = _episode(env, np.array([1.0, -1.0, 0.0, 0.5], np.float32))
    assert list(infos[-1]["gains"].values()) == pytest.approx(
        [300.0, 15.0, 250.0, 20.0 * 2 ** 0.5])
    with pytest.raises(ValueError, match="unknown action_mode 'relative'; valid choices"):
        gym.make("PneumaGym/GainTuning-v0", action_mode="relative")


def test_the_per_episode_tuner_refuses_base_gains_it_would_ignore(tmp_path) -> None:
    """In absolute mode (GainTuning-v0's default) action 0 is the centre of the layout's
    bounds whatever base_gains say, so base gains there are refused, naming the mode that
    uses them; a best_gains.json too. Bad base gains still get their own error first."""
    for kw in ({}, {"action_mode": "absolute"}):
        with pytest.raises(ParameterError, match=r"base_gains = \(150\.0, 30\.0, 250\.0, "
                           r"20\.0\) has no effect with action_mode='absolute'.*"
                           r"pass action_mode='scale' or drop base_gains"):
            gym.make("PneumaGym/GainTuning-v0", scenario=SHORT, base_gains=GAINS, **kw)
    path = tmp_path / "best_gains.json"
    path.write_text(json.dumps({"controller": "cooperative", "layout": "shared",
                                "gains": dict(zip(("Kp_a", "Ki_a", "Kp_d", "Ki_d"), GAINS,
                                                  strict=True))}))
    with pytest.raises(ParameterError, match=r"best_gains\.json' has no effect with "
                                             r"action_mode='absolute'"):
        gym.make("PneumaGym/GainTuning-v0", scenario=SHORT, base_gains=path)
    with pytest.raises(ParameterError, match="base_gains must be 4 numbers"):
        gym.make("PneumaGym/GainTuning-v0", scenario=SHORT, base_gains=[1.0])
    # without base gains absolute mode is as before: action 0 plays the bounds' centre
    env = gym.make("PneumaGym/GainTuning-v0", scenario=SHORT)
    layout = env.unwrapped.layout
    _, infos = _episode(env, np.zeros(4, np.float32))
    assert list(infos[-1]["gains"].values()) == pytest.approx(
        list(layout.from_normalized(np.zeros(4))))


@pytest.mark.parametrize("mode", ["sync", "vector_entry_point"])
def test_the_log_cost_reward_is_minus_the_log_of_j_and_j_stays_in_the_info(mode) -> None:
    kw = {"scenario": SHORT, "action_mode": "scale", "reward_scale": 2.0}
    plain = gym.make_vec("PneumaGym/GainTuning-v0", num_envs=2, vectorization_mode=mode, **kw)
    logged = gym.make_vec("PneumaGym/GainTuning-v0", num_envs=2, vectorization_mode=mode,
                          reward="log-cost", **kw)
    action = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, -0.5, 0.2, 0.1]], dtype=np.float32)
    plain.reset(seed=3)
    logged.reset(seed=3)
    _, r_plain, *_, i_plain = plain.step(action)
    _, r_log, *_, i_log = logged.step(action)
    np.testing.assert_array_equal(i_log["cost"], i_plain["cost"])
    np.testing.assert_allclose(r_plain, -2.0 * i_plain["cost"], rtol=1e-12)
    np.testing.assert_allclose(r_log, -2.0 * np.log(i_log["cost"]), rtol=1e-12)
    plain.close()
    logged.close()
    with pytest.raises(ParameterError, match=r"reward = 'log' must be one of cost, log-cost"):
        gym.make("PneumaGym/GainTuning-v0", reward="log")


def test_evaluations_score_j_whatever_reward_the_training_used() -> None:
    from agents.baseline import eval_env_kwargs, play_suite

    kw = {"action_mode": "scale", "reward": "log-cost", "suite": "train-proc-v0"}
    assert "reward" not in eval_env_kwargs(kw) and "suite" not in eval_env_kwargs(kw)
    j = play_suite("PneumaGym/GainTuning-v0", kw, "val-v0-quick",
                   lambda obs: np.zeros((len(obs), 4), dtype=np.float32))
    from pneuma_gym.protocol import evaluate_suite

    want = evaluate_suite("cooperative", np.array(hand_tuned("cooperative").values),
                          "val-v0-quick").per_case[0]
    np.testing.assert_allclose(j, want, rtol=1e-9)
