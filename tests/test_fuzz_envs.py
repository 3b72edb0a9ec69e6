r"""Property-based tests (hypothesis) of the Gymnasium environments (issue 13).

Every registered id (:data:`pneuma_gym.envs.ENV_IDS`) is built through ``gym.make`` with a
random *valid* configuration: every choice the constructors declare (controller, gain
layout, action mode, base gains inside the layout's bounds, ``max_scale``, valve mode,
base controller, residual scale), the shared arguments (one to three scenarios of the
registry cut to one control period .. 150 ms, domain randomisation inside the default
ranges around ``paper-rig``, cost weights, controller options, five solvers around the
default, decision interval, ``preview_intervals``, ``action_rate_penalty``,
``reward_scale``) and random actions (the corners of the action box, its inside, values
far outside it, as float32, float16, float64, bool arrays or lists of ints).

Properties, with their example counts in CI:

* (80) observations in ``observation_space`` (dtype, shape, bounds, finite), finite float
  rewards, bool flags, the env kind's info keys at every step, truncation exactly at the
  scenario's end; the same seed replays bit for bit (in a new env, and in the same env
  after another episode);
* (30) ``reset(options={"case": EpisodeCase(...)})`` replays bit for bit whatever the seed;
* (30) a single env is bit for bit its row of the native vector env
  (``vectorization_mode="vector_entry_point"``), next-step autoreset included;
* (15) driven by ``step_without_autoreset`` / ``reset_envs`` (the SB3 adapter's protocol),
  every row of the native vector env is a single env;
* (20) the native vector env equals Gymnasium's ``SyncVectorEnv`` (observations, rewards,
  flags, infos with their masks);
* (80) NaN/inf, wrong shapes and non-numeric dtypes raise ``CommandError`` and leave the
  state as that of a twin env that never saw them; (40) the same in the vector env (one
  bad row, or a bad batch);
* (300, plus the 14 bugs found as explicit examples) out-of-range or wrong-type arguments
  of ``gym.make`` raise, naming the value and the range or choices; (30) so does a bad
  ``num_envs`` of ``gym.make_vec``;
* (25, plus 1 example) explicit steps of 20-200 ms, never split, still observe inside the
  space; (20) a run on conftest's ``diverging_plant`` fails in every env and
  configuration with observations in the space, finite rewards, ``info["failed"]``;
  (60) whatever a row's state holds (NaN, inf, huge), the interval observation lies in
  the space;

plus four fixed tests (numpy numbers, base gains an ulp beyond a bound, a reset with a
bad option changes nothing, a scenario the controller cannot run fails in ``gym.make``).
CI runs these counts, derandomised (the same examples on every run): about 15 s for the
module on 2 cores. A larger run sets ``max_examples`` of every property to N::

    PNEUMA_FUZZ_EXAMPLES=1000 .venv/bin/python -m pytest -q tests/test_fuzz_envs.py \
        --hypothesis-show-statistics

(still derandomised; the statistics list the outcomes, ``event``, of the examples, e.g.
how many episodes ended, failed or were cut at MAX_STEPS).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, event, example, given, reject, settings
from hypothesis import strategies as st

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import (
    COMBINATIONS,
    DIFFERENCE_FORMS,
    CooperativeOptions,
    PIDOptions,
)
from pneuma_gym.controllers.gains import CONTROLLERS, LAYOUTS, layout_for
from pneuma_gym.cost import CostWeights
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.envs.episodes import EpisodeCase
from pneuma_gym.envs.gain_actions import ACTION_MODES
from pneuma_gym.envs.valve_control import MODES
from pneuma_gym.errors import CommandError, ParameterError
from pneuma_gym.parallel import numba_threads
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.randomization import DomainRandomization

GAIN_TUNING, GAIN_SCHEDULING, VALVE_CONTROL = ENV_IDS
INTERVAL_IDS = (GAIN_SCHEDULING, VALVE_CONTROL)

#: the info keys of a step, per env kind (a reset's info holds "scenario" only)
STEP_INFO_KEYS = {
    GAIN_TUNING: {"gains", "cost", "tracking_mm", "sync_mm", "effort", "chatter",
                  "end_stop_fraction", "failed", "scenario"},
    GAIN_SCHEDULING: {"cost", "tracking_mm", "sync_mm", "chatter", "end_stop_fraction",
                      "action_rate", "failed", "t"},
}
STEP_INFO_KEYS[VALVE_CONTROL] = STEP_INFO_KEYS[GAIN_SCHEDULING]
#: the most steps of one episode a property runs (longer episodes are cut there)
MAX_STEPS = 40

_ENV_EXAMPLES = os.environ.get("PNEUMA_FUZZ_EXAMPLES")
if _ENV_EXAMPLES is not None and not (_ENV_EXAMPLES.isdigit() and int(_ENV_EXAMPLES) > 0):
    raise ValueError(f"PNEUMA_FUZZ_EXAMPLES = {_ENV_EXAMPLES!r} must be a whole number >= 1")


def fuzz(ci_examples: int) -> settings:
    """Hypothesis settings of a property: ``ci_examples`` examples, or
    ``PNEUMA_FUZZ_EXAMPLES`` if set; derandomised, no deadline, no example database."""
    n = int(_ENV_EXAMPLES) if _ENV_EXAMPLES else ci_examples
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    phases=(Phase.explicit, Phase.generate, Phase.shrink),
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.data_too_large,
                                           # diverging_plant: the same plant for every
                                           # example (a monkeypatch of the stiffness check)
                                           HealthCheck.function_scoped_fixture])


# --- valid configurations ---------------------------------------------------------------
#: solvers around the default: the default, never split, a halved step, 2 ms and 0.5 ms
#: control periods
SOLVERS = (Solver(), Solver.fast(), Solver(physics_dt=5e-4),
           Solver(control_period=2e-3, physics_dt=1e-3), Solver(control_period=5e-4,
                                                                physics_dt=5e-4))


@dataclass(frozen=True)
class EnvCase:
    """A valid env configuration: ``gym.make(env_id, **kwargs)``; ``shape`` is the action
    shape, ``seed`` the reset seed."""

    env_id: str
    kwargs: dict[str, Any]
    shape: tuple[int, ...]
    seed: int

    def make(self) -> gym.Env:
        return gym.make(self.env_id, **self.kwargs)


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats in [lo, hi] (lo > 0), uniform in log."""
    return st.floats(math.log(lo), math.log(hi)).map(
        lambda v: float(min(hi, max(lo, math.exp(v)))))


@st.composite
def physical_gains(draw: st.DrawFn, controller: str, gain_layout: str) -> tuple[float, ...]:
    """Gains of a layout, each inside its bounds."""
    layout = layout_for(controller, gain_layout)
    return tuple(draw(log_uniform(lo, hi)) for lo, hi in zip(layout.lower, layout.upper,
                                                             strict=True))


@st.composite
def randomizations(draw: st.DrawFn) -> DomainRandomization | None:
    """None, or ranges inside the default ones (plants near ``paper-rig``)."""
    if draw(st.booleans()):
        return None
    ranges = {}
    for f in fields(DomainRandomization):
        lo, hi = f.default
        a, b = draw(st.floats(lo, hi)), draw(st.floats(lo, hi))
        ranges[f.name] = (min(a, b), max(a, b))
    return DomainRandomization(**ranges)


@st.composite
def cost_weights(draw: st.DrawFn) -> CostWeights | None:
    if draw(st.booleans()):
        return None
    values = {f.name: draw(st.floats(0.0, 100.0)) for f in fields(CostWeights)}
    values["failure_penalty"] = draw(st.floats(0.0, 1e4))
    return CostWeights(**values)


@st.composite
def controller_options(draw: st.DrawFn, controller: str) -> PIDOptions | CooperativeOptions | None:
    if draw(st.booleans()):
        return None
    if controller == "pid":
        return PIDOptions(deriv_filter_s=draw(st.floats(0.0, 1.0)),
                          derivative_on_measurement=draw(st.booleans()),
                          anti_windup=draw(st.booleans()))
    difference = draw(st.sampled_from(DIFFERENCE_FORMS))
    # the ratio form divides by (leg demand + offset): an offset beyond the 50 mm stroke,
    # as its docs ask (a smaller one raises ParameterError for the demands that meet it)
    offset = (st.floats(0.051, 1.0) if difference == "ratio"
              else st.floats(0.0, 1.0, exclude_min=True))
    return CooperativeOptions(combination=draw(st.sampled_from(COMBINATIONS)),
                              difference=difference, ratio_offset_m=draw(offset),
                              anti_windup=draw(st.booleans()))


@st.composite
def scenario_lists(draw: st.DrawFn, control_period: float) -> list[scenarios.Scenario]:
    """One to three registered scenarios, each cut to one control period to 150 ms
    (random-smooth seeded)."""
    out = []
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(scenarios.list_scenarios()))
        over: dict[str, Any] = {"duration_s": draw(st.floats(control_period, 0.15))}
        if name == "random-smooth":
            over["seed"] = draw(st.integers(0, 10_000))
        out.append(scenarios.get_scenario(name, **over))
    return out


@st.composite
def env_cases(draw: st.DrawFn, env_ids: tuple[str, ...] = ENV_IDS) -> EnvCase:
    """A random valid configuration of one of ``env_ids``."""
    env_id = draw(st.sampled_from(env_ids))
    solver = draw(st.sampled_from(SOLVERS))
    scen = draw(scenario_lists(solver.control_period))
    kw: dict[str, Any] = {"scenario": scen if len(scen) > 1 else scen[0],
                          "randomization": draw(randomizations()),
                          "weights": draw(cost_weights()), "solver": solver,
                          "reward_scale": draw(log_uniform(1e-6, 1e6))}
    if env_id == VALVE_CONTROL:
        mode = draw(st.sampled_from(MODES))
        controller = draw(st.sampled_from(CONTROLLERS))
        kw.update(mode=mode, base_controller=controller,
                  residual_scale=draw(st.floats(0.0, 2.0, exclude_min=True)))
        if draw(st.booleans()):
            kw["base_gains"] = draw(physical_gains(controller, "shared"))
        if mode == "residual":
            kw["options"] = draw(controller_options(controller))
        shape: tuple[int, ...] = (3,)
        ticks = draw(st.integers(1, 50))
    else:
        controller = draw(st.sampled_from(CONTROLLERS))
        gain_layout = draw(st.sampled_from(LAYOUTS))
        action_mode = draw(st.sampled_from(ACTION_MODES))
        kw.update(controller=controller, gain_layout=gain_layout, action_mode=action_mode,
                  max_scale=draw(st.floats(1.0, 100.0, exclude_min=True)),
                  options=draw(controller_options(controller)))
        # GainTuning-v0 refuses base gains in absolute mode (they would have no effect)
        if (env_id != GAIN_TUNING or action_mode == "scale") and draw(st.booleans()):
            kw["base_gains"] = draw(physical_gains(controller, gain_layout))
        shape = (layout_for(controller, gain_layout).size,)
        ticks = draw(st.integers(1, 100))
    if env_id in INTERVAL_IDS:
        kw.update(decision_interval_s=ticks * solver.control_period,
                  preview_intervals=draw(st.integers(0, 40)),
                  action_rate_penalty=draw(st.one_of(st.just(0.0), st.floats(0.0, 10.0))))
    return EnvCase(env_id, kw, shape, draw(st.integers(0, 2**32 - 1)))


def valid_actions(shape: tuple[int, ...]) -> st.SearchStrategy[Any]:
    """Actions the env takes: the box's corners (float32, a list of ints, a bool array:
    True is 1), zeros, its inside (float32, float16), values far outside it (float64,
    clipped)."""
    n = int(np.prod(shape))
    corner = st.lists(st.sampled_from([-1, 1]), min_size=n, max_size=n)
    inside = st.lists(st.floats(-1.0, 1.0, width=32), min_size=n, max_size=n)
    beyond = st.lists(st.floats(-1e6, 1e6), min_size=n, max_size=n)
    return st.one_of(
        corner.map(lambda v: np.array(v, dtype=np.float32).reshape(shape)),
        corner.map(lambda v: np.array(v).reshape(shape).tolist()),
        corner.map(lambda v: np.array(v).reshape(shape) > 0),
        st.just(np.zeros(shape, dtype=np.float32)),
        inside.map(lambda v: np.array(v, dtype=np.float32).reshape(shape)),
        inside.map(lambda v: np.array(v, dtype=np.float16).reshape(shape)),
        beyond.map(lambda v: np.array(v, dtype=np.float64).reshape(shape)),
    )


# --- what a trajectory must satisfy ---------------------------------------------------
@dataclass
class Trace:
    """A trajectory, comparable bit for bit: the bytes of every observation, reward,
    flag and info value."""

    steps: list[tuple[Any, ...]]
    ended: bool = False

    def add(self, obs: np.ndarray, reward: float = 0.0, terminated: bool = False,
            truncated: bool = False, info: dict[str, Any] | None = None) -> None:
        self.steps.append((obs.dtype.str, obs.tobytes(), np.float64(reward).tobytes(),
                           terminated, truncated, _canonical(info or {})))


def _canonical(info: dict[str, Any]) -> tuple[Any, ...]:
    out = []
    for k in sorted(info):
        v = info[k]
        if isinstance(v, dict):
            v = tuple((name, np.float64(g).tobytes()) for name, g in v.items())
        elif isinstance(v, float):
            v = np.float64(v).tobytes()
        out.append((k, v))
    return tuple(out)


def check_obs(space: gym.spaces.Box, obs: Any) -> None:
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 == space.dtype
    assert obs.shape == space.shape
    assert np.isfinite(obs).all(), obs
    assert np.all(obs >= space.low) and np.all(obs <= space.high), obs
    assert space.contains(obs)


def check_reset(env: gym.Env, obs: Any, info: dict[str, Any]) -> None:
    check_obs(env.observation_space, obs)
    assert set(info) == {"scenario"} and isinstance(info["scenario"], str)


def check_step(env_id: str, env: gym.Env, out: tuple[Any, ...]) -> None:
    """The properties of one step's result ``out`` of a single env."""
    obs, reward, terminated, truncated, info = out
    check_obs(env.observation_space, obs)
    assert type(reward) is float and math.isfinite(reward)
    assert type(terminated) is bool and type(truncated) is bool
    assert not (terminated and truncated)
    assert set(info) == STEP_INFO_KEYS[env_id], sorted(info)
    assert type(info["failed"]) is bool
    for k, v in info.items():
        if isinstance(v, float):
            assert math.isfinite(v) and v >= 0.0, (k, v)
    task = env.unwrapped.task
    if env_id == GAIN_TUNING:
        assert terminated and not truncated  # one decision per episode
        assert isinstance(info["scenario"], str)
        layout = task.layout  # the physical gains played, inside their bounds (the
        assert list(info["gains"]) == list(layout.names)  # corners to an ulp: exp(log(hi)))
        g = np.array(list(info["gains"].values()))
        assert np.all(g >= layout.lower * (1 - 1e-15)), g
        assert np.all(g <= layout.upper * (1 + 1e-15)), g
    else:
        assert info["failed"] == terminated
        end = env.unwrapped.episode.demand.shape[0] * task.solver.control_period
        assert info["t"] <= end * (1 + 1e-12)
        assert truncated == (not terminated and info["t"] >= end * (1 - 1e-12))
        if task.action_rate_penalty == 0.0:
            assert info["action_rate"] == 0.0


def run(case: EnvCase, env: gym.Env, actions: list[Any], *, seed: int | None = None,
        options: dict[str, Any] | None = None) -> Trace:
    """Reset ``env`` (with ``seed``, default ``case.seed``) and step it with ``actions``
    (cycled) until its episode ends or MAX_STEPS, checking every result."""
    trace = Trace([])
    obs, info = env.reset(seed=case.seed if seed is None else seed, options=options)
    check_reset(env, obs, info)
    trace.add(obs)
    t_prev = 0.0
    for k in range(MAX_STEPS):
        out = env.step(actions[k % len(actions)])
        check_step(case.env_id, env, out)
        trace.add(*out)
        terminated, truncated, info = out[2], out[3], out[4]
        if case.env_id != GAIN_TUNING:
            assert info["t"] > t_prev  # every step advances the episode
            t_prev = info["t"]
        if terminated or truncated:
            trace.ended = True
            outcome(case.env_id, info, terminated, truncated)
            break
    else:
        event(f"{case.env_id}: cut at {MAX_STEPS} steps")
    return trace


def outcome(env_id: str, info: dict[str, Any], terminated: bool, truncated: bool) -> None:
    """Count an episode's end in the hypothesis statistics."""
    if terminated or truncated:
        event(f"{env_id}: episode {'failed' if info['failed'] else 'ended'}")


def assert_same(a: Trace, b: Trace) -> None:
    assert len(a.steps) == len(b.steps)
    for k, (x, y) in enumerate(zip(a.steps, b.steps, strict=True)):
        assert x == y, f"step {k} differs"


# --- valid configurations and actions ---------------------------------------------------
@fuzz(80)
@given(case=env_cases(), data=st.data())
def test_random_valid_configurations_and_actions_keep_every_property(case: EnvCase,
                                                                    data: st.DataObject
                                                                    ) -> None:
    """Observations in the space, finite rewards, bool flags, stable info keys at every
    step; the same seed replays the trajectory bit for bit, in a new env and in the same
    env after another episode; an interval env refuses a step after its episode ended."""
    actions = data.draw(st.lists(valid_actions(case.shape), min_size=1, max_size=6))
    env = case.make()
    first = run(case, env, actions)
    if first.ended and case.env_id in INTERVAL_IDS:
        with pytest.raises(RuntimeError, match="reset"):
            env.unwrapped.step(np.zeros(case.shape, np.float32))
    if case.env_id == GAIN_TUNING:  # stepping on replays the episode with the new gains
        again = Trace(first.steps[:1])
        again.add(*env.unwrapped.step(actions[0]))
        assert again.steps == first.steps
    run(case, env, actions[::-1], seed=case.seed + 1)  # another episode in between
    assert_same(first, run(case, env, actions))
    assert_same(first, run(case, case.make(), actions))


@fuzz(30)
@given(case=env_cases(), data=st.data())
def test_an_episode_case_replays_whatever_the_seed(case: EnvCase, data: st.DataObject) -> None:
    """``reset(options={"case": EpisodeCase(...)})`` plays the episode the case names
    (scenario, plant draw, sensor noise) bit for bit, whatever the reset seed."""
    actions = data.draw(st.lists(valid_actions(case.shape), min_size=1, max_size=4))
    scen = case.kwargs["scenario"]
    scen = data.draw(st.sampled_from(scen)) if isinstance(scen, list) else scen
    plant_seed = (None if case.kwargs["randomization"] is None
                  else data.draw(st.one_of(st.none(), st.integers(0, 2**32))))
    options = {"case": EpisodeCase(scen, plant_seed, data.draw(st.integers(0, 2**63 - 1)))}
    env = case.make()
    first = run(case, env, actions, options=options)
    assert_same(first, run(case, env, actions, seed=case.seed + 1, options=options))


@fuzz(30)
@given(case=env_cases(), data=st.data())
def test_a_single_env_is_the_row_of_the_native_vector_env(case: EnvCase,
                                                          data: st.DataObject) -> None:
    """Sub-environment 1 of a native vector env seeded [s', s] steps bit for bit as a single
    env seeded s, and after its episode ends it autoresets (next-step mode) to the single
    env's next reset; sub-environment 0 keeps every property too."""
    actions = data.draw(st.lists(valid_actions(case.shape), min_size=1, max_size=6))
    other = data.draw(valid_actions(case.shape))
    single = case.make()
    venv = gym.make_vec(case.env_id, num_envs=2, vectorization_mode="vector_entry_point",
                        **case.kwargs)
    space = venv.single_observation_space
    obs, info = venv.reset(seed=[case.seed + 1, case.seed])
    o1, i1 = single.reset(seed=case.seed)
    assert obs.shape == (2, *space.shape) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs[1], o1)
    assert info["scenario"][1] == i1["scenario"]
    check_obs(space, obs[0])
    for k in range(MAX_STEPS):
        a = actions[k % len(actions)]
        batch = np.stack([np.asarray(other, dtype=np.float64), np.asarray(a, np.float64)])
        obs, rew, term, trunc, infos = venv.step(batch)
        o, r, te, tr, inf = single.step(a)
        outcome(case.env_id, inf, te, tr)
        assert rew.dtype == np.float64 and term.dtype == bool and trunc.dtype == bool
        assert obs[1].tobytes() == o.tobytes()
        assert np.float64(rew[1]).tobytes() == np.float64(r).tobytes()
        assert (bool(term[1]), bool(trunc[1])) == (te, tr)
        for key, value in inf.items():
            assert infos[f"_{key}"][1]
            if isinstance(value, dict):  # GainTuning's gains, in Gymnasium's nested form
                assert {g: infos[key][g][1] for g in value} == value
            else:
                assert infos[key][1] == value, key
        check_obs(space, obs[0])
        assert np.isfinite(rew).all()
        if te or tr:
            obs, rew, term, trunc, infos = venv.step(batch)
            o, i = single.reset()
            assert obs[1].tobytes() == o.tobytes()
            assert (rew[1], term[1], trunc[1]) == (0.0, False, False)
            assert infos["scenario"][1] == i["scenario"]
            break


@fuzz(15)
@given(case=env_cases(), data=st.data())
def test_the_adapter_halves_of_an_autoreset_are_independent_single_envs(
        case: EnvCase, data: st.DataObject) -> None:
    """Driven as the SB3 adapter drives it (:meth:`step_without_autoreset`, then
    :meth:`reset_envs` of the sub-environments that ended), every row of a native vector
    env is bit for bit a single env seeded alike and reset when its episode ends."""
    actions = data.draw(st.lists(valid_actions((3, *case.shape)), min_size=1, max_size=4))
    with numba_threads(1):  # fast on a busy machine (the results do not depend on it)
        _drive_as_the_adapter(case, actions)


def _drive_as_the_adapter(case: EnvCase, actions: list[Any]) -> None:
    n = 3
    venv = gym.make_vec(case.env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        **case.kwargs).unwrapped
    singles = [case.make() for _ in range(n)]
    obs, infos = venv.reset_envs(range(n), seeds=[case.seed + i for i in range(n)])
    for i, env in enumerate(singles):
        o, info = env.reset(seed=case.seed + i)
        assert obs[i].tobytes() == o.tobytes() and infos[i] == info
    for k in range(MAX_STEPS):
        batch = np.asarray(actions[k % len(actions)], dtype=np.float64)
        res = venv.step_without_autoreset(batch)
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(batch[i])
            check_step(case.env_id, env, (o, r, te, tr, info))
            outcome(case.env_id, info, te, tr)
            assert res.obs[i].tobytes() == o.tobytes()
            assert (float(res.reward[i]), bool(res.terminated[i]), bool(res.truncated[i])) \
                == (r, te, tr)
            assert _canonical(res.info_dicts()[i]) == _canonical(info)
        ended = np.flatnonzero(res.terminated | res.truncated)
        if ended.size:
            obs, infos = venv.reset_envs(ended)
            for j, i in enumerate(ended.tolist()):
                o, info = singles[i].reset()
                assert obs[j].tobytes() == o.tobytes() and infos[j] == info


@fuzz(20)
@given(case=env_cases(), data=st.data())
def test_the_native_vector_env_equals_gymnasiums_sync_vector_env(case: EnvCase,
                                                                 data: st.DataObject) -> None:
    """``gym.make_vec(..., vectorization_mode="sync")`` (Gymnasium's SyncVectorEnv of
    single envs) and the native vector env give the same observations, rewards, flags and
    infos (keys, masks, dtypes, values), autoresets included."""
    actions = data.draw(st.lists(valid_actions((2, *case.shape)), min_size=1, max_size=4))
    with numba_threads(1):  # fast on a busy machine (the results do not depend on it)
        _compare_native_and_sync(case, actions)


def _assert_same_vector_info(a: dict[str, Any], b: dict[str, Any]) -> None:
    """The same keys, masks and masked values (nested dicts too)."""
    assert sorted(a) == sorted(b)
    for key in (key for key in b if not key.startswith("_")):
        mask = b[f"_{key}"]
        np.testing.assert_array_equal(a[f"_{key}"], mask)
        if isinstance(b[key], dict):
            _assert_same_vector_info(a[key], b[key])
        else:
            assert a[key].dtype == b[key].dtype, key
            assert list(a[key][mask]) == list(b[key][mask]), key


def _compare_native_and_sync(case: EnvCase, actions: list[Any]) -> None:
    native = gym.make_vec(case.env_id, num_envs=2, vectorization_mode="vector_entry_point",
                          **case.kwargs)
    sync = gym.make_vec(case.env_id, num_envs=2, vectorization_mode="sync", **case.kwargs)
    outs = [(*native.reset(seed=case.seed),), (*sync.reset(seed=case.seed),)]
    for k in range(MAX_STEPS + 1):
        (*arrays_a, info_a), (*arrays_b, info_b) = outs
        for x, y in zip(arrays_a, arrays_b, strict=True):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes()
        _assert_same_vector_info(info_a, info_b)
        if k < MAX_STEPS:
            act = np.asarray(actions[k % len(actions)], dtype=np.float32)
            outs = [native.step(act), sync.step(act)]
    sync.close()


# --- invalid actions --------------------------------------------------------------------
@st.composite
def nonfinite_actions(draw: st.DrawFn, shape: tuple[int, ...]) -> np.ndarray:
    """A valid action (float32 or float64) with NaN or +-inf in one or more places."""
    n = int(np.prod(shape))
    a = np.array(draw(st.lists(st.floats(-2.0, 2.0), min_size=n, max_size=n)),
                 dtype=draw(st.sampled_from((np.float32, np.float64)))).reshape(shape)
    bad = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True))
    a.reshape(-1)[bad] = draw(st.sampled_from((np.nan, np.inf, -np.inf)))
    return a


@st.composite
def invalid_actions(draw: st.DrawFn, shape: tuple[int, ...]) -> Any:
    """An action every env must refuse: NaN or +-inf somewhere in a valid one (an array or
    a list), a wrong shape (valid values), a non-numeric or complex dtype, a ragged list,
    None, a string, a dict."""
    n = int(np.prod(shape))
    kind = draw(st.sampled_from(("nonfinite", "shape", "dtype")))
    if kind == "nonfinite":
        a = draw(nonfinite_actions(shape))
        return a if draw(st.booleans()) else a.tolist()
    if kind == "shape":
        wrong = draw(st.one_of(
            st.just(()), st.just((0,)), st.just((n - 1,)), st.just((n + 1,)),
            st.just((1, *shape)), st.just((*shape, 1)), st.just((2, *shape)),
            st.lists(st.integers(1, 5), min_size=1, max_size=3).map(tuple),
        ).filter(lambda s: s != shape))
        return np.zeros(wrong, dtype=draw(st.sampled_from((np.float32, np.int64))))
    return draw(st.sampled_from((
        np.full(shape, "0.5"), np.zeros(shape, dtype=complex),
        np.full(shape, 0.5 + 0.5j), np.array([None] * n, dtype=object).reshape(shape),
        "0.5", None, [[0.1, 0.2], [0.3]], {"a": 1},
        np.array([0.1] * (n - 1) + ["x"], dtype=object).reshape(shape),
    )))


@fuzz(80)
@given(case=env_cases(), data=st.data())
def test_invalid_actions_raise_command_error_and_leave_the_state(case: EnvCase,
                                                                  data: st.DataObject) -> None:
    """A bad action raises CommandError (a ValueError) naming the action; the env's state
    is untouched: its next valid step is bit for bit that of a twin that never saw it."""
    actions = data.draw(st.lists(valid_actions(case.shape), min_size=1, max_size=3))
    before = data.draw(st.integers(0, 3))
    env, twin = case.make(), case.make()
    for e in (env, twin):
        e.reset(seed=case.seed)
    for k in range(before):
        outs = [e.step(actions[k % len(actions)]) for e in (env, twin)]
        if (outs[0][2] or outs[0][3]) and case.env_id in INTERVAL_IDS:
            for e in (env, twin):
                e.reset(seed=case.seed + k + 1)
    for _ in range(data.draw(st.integers(1, 3))):
        bad = data.draw(invalid_actions(case.shape))
        with pytest.raises(CommandError, match="action") as exc:
            env.step(bad)
        assert isinstance(exc.value, ValueError)
    a, b = env.step(actions[0]), twin.step(actions[0])
    check_step(case.env_id, env, a)
    assert a[0].tobytes() == b[0].tobytes()
    assert a[1:4] == b[1:4] and _canonical(a[4]) == _canonical(b[4])


@fuzz(40)
@given(case=env_cases(), data=st.data())
def test_invalid_actions_in_a_vector_env_raise_and_leave_every_row(case: EnvCase,
                                                                   data: st.DataObject) -> None:
    """The native vector env raises CommandError for a batch with one bad row or of the
    wrong shape or dtype, and steps on as a twin that never saw it."""
    n = 2
    actions = data.draw(valid_actions((n, *case.shape)))
    venv, twin = (gym.make_vec(case.env_id, num_envs=n,
                               vectorization_mode="vector_entry_point", **case.kwargs)
                  for _ in range(2))
    for v in (venv, twin):
        v.reset(seed=case.seed)
    if data.draw(st.booleans()):  # one bad row
        bad = np.array(actions, dtype=np.float64)
        bad[data.draw(st.integers(0, n - 1))] = data.draw(nonfinite_actions(case.shape))
    else:
        bad = data.draw(invalid_actions((n, *case.shape)))
    with pytest.raises(CommandError, match="action"):
        venv.step(bad)
    with numba_threads(1):  # fast on a busy machine (the results do not depend on it)
        ra, rb = venv.step(actions), twin.step(actions)
    for x, y in zip(ra[:4], rb[:4], strict=True):
        assert x.tobytes() == y.tobytes()


# --- invalid configurations -----------------------------------------------------------
def get_short(name: str, duration_s: float) -> scenarios.Scenario:
    """A registered scenario cut to ``duration_s``, s."""
    return scenarios.get_scenario(name, duration_s=duration_s)


SHORT = get_short("paper-heave", 0.05)
#: the arguments that take one of a few names: env ids, choices, the exact "valid" text
CHOICES = {
    "controller": ((GAIN_TUNING, GAIN_SCHEDULING), CONTROLLERS),
    "gain_layout": ((GAIN_TUNING, GAIN_SCHEDULING), LAYOUTS),
    "action_mode": ((GAIN_TUNING, GAIN_SCHEDULING), ACTION_MODES),
    "mode": ((VALVE_CONTROL,), MODES),
    "base_controller": ((VALVE_CONTROL,), CONTROLLERS),
    "render_mode": (ENV_IDS, ("rgb_array", "human")),
}
#: the numeric arguments: env ids, (lo, hi, lo_open, hi_open), the range as the error
#: states it
NUMBERS = {
    "max_scale": ((GAIN_TUNING, GAIN_SCHEDULING), (1.0, math.inf, True, False), "> 1"),
    "residual_scale": ((VALVE_CONTROL,), (0.0, 2.0, True, False), "in (0, 2]"),
    "reward_scale": (ENV_IDS, (0.0, math.inf, True, False), "> 0"),
    "action_rate_penalty": (INTERVAL_IDS, (0.0, math.inf, False, False), ">= 0"),
}
NOT_NUMBERS = st.one_of(st.text(max_size=5), st.none(), st.booleans(),
                        st.lists(st.floats(0.5, 1.5), min_size=1, max_size=2),
                        st.just(np.array([2.0])), st.just(1 + 1j))


def outside(lo: float, hi: float, lo_open: bool, hi_open: bool) -> st.SearchStrategy[float]:
    """Floats outside the interval, NaN and +-inf included."""
    below = st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False)
    parts = [below, st.just(math.nan), st.just(math.inf), st.just(-math.inf)]
    if math.isfinite(hi):
        parts.append(st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False))
    return st.one_of(parts)


@dataclass(frozen=True)
class BadConfig:
    """``gym.make(env_id, scenario=SHORT, **kwargs)`` must raise ``error`` with a message
    holding every string of ``says``."""

    env_id: str
    kwargs: dict[str, Any]
    error: type[Exception]
    says: tuple[str, ...]

    @property
    def argument(self) -> str:
        """The argument under test (the last one given)."""
        return list(self.kwargs)[-1]


@st.composite
def bad_configs(draw: st.DrawFn) -> BadConfig:
    kind = draw(st.sampled_from(("choice", "number", "not_number", "interval", "preview",
                                 "base_gains", "scenario", "plant", "type")))
    if kind == "choice":
        name = draw(st.sampled_from(sorted(CHOICES)))
        ids, choices = CHOICES[name]
        # Gymnasium's make reads render_mode before the env does: it needs a str, and one
        # with a "%" breaks its own warning (TypeError "not enough arguments for format
        # string", gymnasium 1.4)
        values = (st.text(st.characters(exclude_characters="%"), max_size=12)
                  if name == "render_mode"
                  else st.one_of(st.text(max_size=12), st.integers(), st.none(),
                                 st.floats(allow_nan=False)))
        value = draw(values.filter(lambda v: v not in choices))
        return BadConfig(draw(st.sampled_from(ids)), {name: value}, ValueError,
                         (repr(value), *choices))
    if kind in ("number", "not_number"):
        name = draw(st.sampled_from(sorted(NUMBERS)))
        ids, bounds, says = NUMBERS[name]
        if kind == "number":
            value = draw(outside(*bounds))
            return BadConfig(draw(st.sampled_from(ids)), {name: value}, ValueError,
                             (f"{name} = {value!r}", says))
        value = draw(NOT_NUMBERS)
        return BadConfig(draw(st.sampled_from(ids)), {name: value}, TypeError,
                         (f"{name} must be a number", repr(value)))
    if kind == "interval":
        env_id = draw(st.sampled_from(INTERVAL_IDS))
        value = draw(st.one_of(
            st.floats(max_value=0.0, allow_nan=False),  # no tick
            st.integers(1, 10**6).map(lambda k: k * 1e-3 + 4e-4),  # not whole ticks
            st.floats(86_400.001, 1e300), st.just(math.nan), st.just(math.inf)))
        if draw(st.booleans()):
            return BadConfig(env_id, {"decision_interval_s": value}, ValueError,
                             (f"decision_interval_s = {value}", "whole number",
                              "at most 86400 s"))
        value = draw(st.one_of(st.booleans(), st.text(max_size=5), st.just([0.05])))
        return BadConfig(env_id, {"decision_interval_s": value}, TypeError,
                         ("decision_interval_s must be a number", repr(value)))
    if kind == "preview":
        value = draw(st.one_of(st.integers(max_value=-1), st.integers(min_value=41),
                               st.floats(0.5, 40.5).filter(lambda v: v != int(v)),
                               st.booleans(), st.none(), st.text(max_size=3)))
        return BadConfig(draw(st.sampled_from(INTERVAL_IDS)), {"preview_intervals": value},
                         ValueError, (f"preview_intervals = {value!r}", "[0, 40]"))
    if kind == "base_gains":
        env_id = draw(st.sampled_from(ENV_IDS))
        controller = draw(st.sampled_from(CONTROLLERS))
        layout = "shared" if env_id == VALVE_CONTROL else draw(st.sampled_from(LAYOUTS))
        kw: dict[str, Any] = ({"base_controller": controller, "mode": draw(st.sampled_from(MODES))}
                              if env_id == VALVE_CONTROL
                              else {"controller": controller, "gain_layout": layout})
        spec = layout_for(controller, layout)
        gains = list(draw(physical_gains(controller, layout)))
        how = draw(st.sampled_from(("length", "below", "above", "nonfinite", "text")))
        if how == "length":
            size = draw(st.integers(0, 14).filter(lambda k: k != spec.size))
            return BadConfig(env_id, {**kw, "base_gains": [1.0] * size}, ParameterError,
                             ("base_gains must be", f"{spec.size} numbers", *spec.names))
        i = draw(st.integers(0, spec.size - 1))
        if how == "text":
            gains[i] = "x"
            return BadConfig(env_id, {**kw, "base_gains": gains}, ParameterError,
                             ("base_gains must be", f"{spec.size} numbers", repr(gains)[:60]))
        if how == "nonfinite" or (how == "below" and env_id == VALVE_CONTROL):
            gains[i] = draw(st.sampled_from((math.nan, math.inf, -1.0, -math.inf)))
            return BadConfig(env_id, {**kw, "base_gains": gains}, ParameterError,
                             (f"gain {spec.names[i]} = {gains[i]}", "finite and >= 0"))
        if env_id == VALVE_CONTROL:  # the residual controller's gains: only >= 0
            reject()
        lo, hi = spec.lower[i], spec.upper[i]  # beyond the check's 1e-9 of slack
        gains[i] = draw(st.floats(0.0, lo * (1 - 1e-8)) if how == "below"
                        else st.floats(hi * (1 + 1e-8), 1e300))
        return BadConfig(env_id, {**kw, "base_gains": gains}, ParameterError,
                         (f"base gain {spec.names[i]} = {gains[i]:g}", f"[{lo:g}, {hi:g}]"))
    if kind == "scenario":
        value = draw(st.text(max_size=12).filter(lambda v: v not in scenarios.list_scenarios()
                                                 and not v.endswith((".csv", ".toml"))))
        return BadConfig(draw(st.sampled_from(ENV_IDS)), {"scenario": value}, ValueError,
                         (f"scenario {value!r}",))  # unknown, or a folder such as ""
    if kind == "plant":
        value = draw(st.text(max_size=12).filter(lambda v: v not in ("ideal", "paper-rig")
                                                 and not v.endswith(".toml")))
        return BadConfig(draw(st.sampled_from(ENV_IDS)), {"plant": value}, ValueError,
                         ("plant", repr(value)))
    name = draw(st.sampled_from(("randomization", "weights", "options", "solver")))
    value = draw(st.one_of(st.text(max_size=4), st.integers(), st.just({"a": 1})))
    return BadConfig(draw(st.sampled_from(ENV_IDS)), {name: value}, TypeError,
                     (f"{name} must be", repr(value)))


def _bad(env_id: str, error: type[Exception], says: tuple[str, ...], **kwargs: Any
         ) -> BadConfig:
    return BadConfig(env_id, kwargs, error, says)


@fuzz(300)
@pytest.mark.filterwarnings("ignore:.*not in the possible render_modes")  # Gymnasium's
@given(bad=bad_configs())
# the bugs the fuzzing found, kept as examples (before the fixes: a TypeError from inside
# difflib or numpy without the argument's name, or no error at all)
@example(bad=_bad(GAIN_TUNING, ValueError, ("unknown controller 3", "cooperative, pid"),
                  controller=3))
@example(bad=_bad(VALVE_CONTROL, ValueError, ("unknown mode None", "direct, residual"),
                  mode=None))
@example(bad=_bad(VALVE_CONTROL, ValueError, ("unknown controller 'lqr'",),
                  mode="direct", base_controller="lqr"))
@example(bad=_bad(VALVE_CONTROL, ParameterError, ("gain Ki_d = -4.0",),
                  mode="direct", base_gains=[1.0, 2.0, 3.0, -4.0]))
@example(bad=_bad(GAIN_TUNING, TypeError, ("max_scale must be a number, got '2'",),
                  max_scale="2"))
@example(bad=_bad(VALVE_CONTROL, TypeError, ("residual_scale must be a number, got None",),
                  residual_scale=None))
@example(bad=_bad(VALVE_CONTROL, TypeError, ("residual_scale must be a number, got True",),
                  residual_scale=True))
@example(bad=_bad(GAIN_TUNING, TypeError, ("reward_scale must be a number, got True",),
                  reward_scale=True))
@example(bad=_bad(GAIN_SCHEDULING, TypeError, ("decision_interval_s must be a number",),
                  decision_interval_s="0.05"))
@example(bad=_bad(GAIN_SCHEDULING, TypeError, ("decision_interval_s must be a number",),
                  decision_interval_s=True))
@example(bad=_bad(GAIN_SCHEDULING, ValueError, ("decision_interval_s = 1e+300",
                                                "at most 86400 s"),
                  decision_interval_s=1e300))
@example(bad=_bad(GAIN_TUNING, ParameterError, ("base_gains must be 4 numbers",),
                  base_gains=[[40.0, 20.0, 40.0, 10.0]]))
@example(bad=_bad(GAIN_TUNING, ParameterError, ("base_gains must be 4 numbers", "'a'"),
                  base_gains=["a", "b", "c", "d"]))
@example(bad=_bad(GAIN_SCHEDULING, ParameterError, ("base gain Kp_a = 1e+30",
                                                    "[1, 1000]"),
                  base_gains=[1e30, 20.0, 40.0, 10.0]))
def test_invalid_configurations_raise_naming_the_value_and_the_range(bad: BadConfig) -> None:
    kwargs = {"scenario": SHORT, **bad.kwargs}
    with pytest.raises(bad.error) as exc:
        gym.make(bad.env_id, **kwargs)
    for text in bad.says:
        assert text in str(exc.value), (text, str(exc.value))
    event(f"{type(exc.value).__name__}: {bad.argument}")


@fuzz(30)
@given(num_envs=st.one_of(st.integers(max_value=0), st.floats(allow_nan=True),
                          st.booleans(), st.none(), st.text(max_size=3)))
def test_a_vector_env_of_a_bad_size_raises_naming_it(num_envs: Any) -> None:
    whole = isinstance(num_envs, int) and not isinstance(num_envs, bool)
    error = ValueError if whole else TypeError
    with pytest.raises(error, match="num_envs") as exc:
        gym.make_vec(GAIN_TUNING, num_envs=num_envs, vectorization_mode="vector_entry_point",
                     scenario=SHORT)
    assert repr(num_envs) in str(exc.value)


def test_numpy_numbers_are_numbers_and_intervals_longer_than_the_episode_run() -> None:
    """Numpy integers and floats are taken where numbers are; a decision interval longer
    than the episode (up to a day) makes one decision for the whole of it, with inputs no
    larger than the episode."""
    venv = gym.make_vec(GAIN_SCHEDULING, num_envs=np.int64(2),
                        vectorization_mode="vector_entry_point", scenario=SHORT,
                        max_scale=np.float32(2.0), reward_scale=np.float64(0.5),
                        decision_interval_s=86_400.0, preview_intervals=np.int64(2))
    assert venv.num_envs == 2 and type(venv.num_envs) is int
    venv.reset(seed=0)
    _obs, _rew, term, trunc, info = venv.step(np.zeros((2, 4)))
    assert trunc.all() and not term.any() and np.all(info["t"] == 0.05)
    assert venv.unwrapped._rows.window.shape == (2, 50, 3)  # not a day of ticks


def test_base_gains_at_a_bound_as_the_normalised_map_gives_them_are_taken() -> None:
    """GainLayout.from_normalized(1) is exp(log(hi)), an ulp above hi: tuned gains at a
    bound, as a best_gains.json holds them, pass the bounds check of the base gains."""
    layout = layout_for("cooperative")
    corner = layout.from_normalized(np.ones(4))
    assert np.any(corner > layout.upper)  # what the slack is for
    env = gym.make(GAIN_SCHEDULING, scenario=SHORT, base_gains=corner)
    np.testing.assert_array_equal(env.unwrapped.task.base_gains, corner)


def test_a_reset_with_a_bad_option_leaves_every_row_as_it_was() -> None:
    """``reset_envs`` with a bad option for one sub-environment raises before any row
    loads its new episode (it once loaded the rows before the bad one) and before any
    generator changes: the vector env steps on, through its autoresets, as a twin that
    was never asked; so does a single env after a reset with a bad option."""
    kw = {"scenario": [SHORT, get_short("roll", 0.03)], "decision_interval_s": 0.01,
          "randomization": DomainRandomization()}
    venv, twin = (gym.make_vec(GAIN_SCHEDULING, num_envs=2,
                               vectorization_mode="vector_entry_point", **kw).unwrapped
                  for _ in range(2))
    for v in (venv, twin):
        v.reset(seed=3)
        v.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="unknown reset option"):
        venv.reset_envs([0, 1], seeds=[11, None], options=[None, {"bad": 1}])
    too_short = EpisodeCase(get_short("paper-heave", 1e-4), None, 0)  # no control tick
    with pytest.raises(ValueError, match="gives no sample"):  # row 0 drew its plant first
        venv.reset_envs([0, 1], options=[None, {"case": too_short}])
    for _ in range(12):  # 50 ms and 30 ms episodes of 10 ms steps: autoresets in between
        a, b = venv.step(np.full((2, 4), 0.5)), twin.step(np.full((2, 4), 0.5))
        for x, y in zip(a[:4], b[:4], strict=True):
            assert x.tobytes() == y.tobytes()
    single, other = gym.make(GAIN_SCHEDULING, **kw), gym.make(GAIN_SCHEDULING, **kw)
    for env in (single, other):
        env.reset(seed=5)
    with pytest.raises(ValueError, match="unknown reset option"):
        single.reset(seed=6, options={"bad": 1})
    for env in (single, other):
        env.step(np.zeros(4))
    assert single.reset()[0].tobytes() == other.reset()[0].tobytes()


def test_a_scenario_the_controller_cannot_run_raises_at_construction() -> None:
    """The ratio difference form divides by (leg demand + ratio_offset_m): paper-heave
    retracts the legs by 30 mm, so an offset of 30 mm is singular -- gym.make says so, not
    the first reset."""
    with pytest.raises(ParameterError, match="singular"):
        gym.make(GAIN_TUNING, scenario=get_short("paper-heave", 6.0),
                 options=CooperativeOptions(difference="ratio", ratio_offset_m=0.03))


# --- coarse steps, failing runs, any state ----------------------------------------------
@fuzz(25)
@given(env_id=st.sampled_from(INTERVAL_IDS), mode=st.sampled_from(MODES),
       period=st.sampled_from((0.02, 0.05, 0.1, 0.2)), substeps=st.integers(1, 10),
       levels=st.lists(st.one_of(st.sampled_from((-1.0, 1.0)), st.floats(-1.5, 1.5)),
                       min_size=1, max_size=4))
@example(env_id=VALVE_CONTROL, mode="direct", period=0.1, substeps=10, levels=[1.0, -1.0])
def test_coarse_explicit_steps_still_observe_inside_the_space(env_id: str, mode: str,
                                                              period: float, substeps: int,
                                                              levels: list[float]) -> None:
    """Control periods of 20-200 ms and physics steps up to them, with ``max_rate_dt`` so
    large that the mechanics is never split, on paper-rig: every observation stays in the
    space and every reward finite, the run fails or not. (Before the integrator's split
    covered the chambers' rates, these runs diverged; the example's state turned NaN on the
    failing tick and its observation held NaN.)"""
    kw: dict[str, Any] = {"scenario": get_short("paper-heave", 2.0),
                          "solver": Solver(control_period=period, physics_dt=period / substeps,
                                           max_rate_dt=1e3),
                          "decision_interval_s": period}
    if env_id == VALVE_CONTROL:
        kw["mode"] = mode
    case = EnvCase(env_id, kw, (3,) if env_id == VALVE_CONTROL else (4,), 0)
    run(case, case.make(), [np.full(case.shape, v, np.float32) for v in levels])


@fuzz(20)
@given(case=env_cases(), data=st.data())
def test_a_failing_run_observes_inside_the_space_and_pays_the_penalty(
        case: EnvCase, data: st.DataObject, diverging_plant: Any) -> None:
    """On a plant that blows up in its first control tick (conftest's ``diverging_plant``,
    let past the stiffness check), any configuration of any env fails with observations
    in the space, finite rewards, ``info["failed"]`` and ``terminated``."""
    actions = data.draw(st.lists(valid_actions(case.shape), min_size=1, max_size=3))
    case = EnvCase(case.env_id, {**case.kwargs, "plant": diverging_plant,
                                 "randomization": None}, case.shape, case.seed)
    trace = run(case, case.make(), actions)
    assert trace.ended and trace.steps[-1][3]  # terminated


@fuzz(60)
@given(data=st.data(), env_id=st.sampled_from(INTERVAL_IDS),
       preview=st.integers(0, 5))
def test_any_state_observes_inside_the_space(data: st.DataObject, env_id: str,
                                             preview: int) -> None:
    """Whatever the kernel leaves in a row -- NaN, +-inf, huge values, as a state that
    diverged on its failing tick does -- the interval envs' observation lies in the space:
    NaN reads 0, the rest is clipped to [-10, 10]."""
    env = gym.make(env_id, scenario=SHORT, preview_intervals=preview).unwrapped
    env.reset(seed=0)
    rows = env._rows
    wild = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(math.nan))
    for name in ("y", "err_integral"):
        getattr(rows, name)[0] = data.draw(st.lists(wild, min_size=getattr(rows, name).shape[1],
                                                    max_size=getattr(rows, name).shape[1]))
    check_obs(env.observation_space, env.task.observe(rows, slice(0, 1))[0])
