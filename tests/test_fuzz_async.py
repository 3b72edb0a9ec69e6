"""Gymnasium's ``AsyncVectorEnv`` over every PneumaGym id, and Gymnasium's env checker on
the modes the default-argument check (tests/test_envs.py) does not build.

* Two worker processes (``context="fork"``, Linux's default: the workers inherit the
  compiled kernels; forking a parent whose numba threads have run is fine here, since
  the workers run the serial path of a one-row env) give bit for bit the observations,
  rewards and flags of ``SyncVectorEnv`` through autoresets, and close.
* A bad action (NaN/inf anywhere, a wrong width, strings, complex numbers, None) raises
  :class:`~pneuma_gym.errors.CommandError` in the parent, with the worker's message
  naming the value, and the vector env closes afterwards (Gymnasium ends a worker whose
  env raised, so it cannot step again). Out-of-range actions are clipped, as in one env.
* A batch of the wrong size never reaches an env: Gymnasium's own ``ValueError``.

Episodes are 0.1 s of paper-heave: GainTuning-v0 ends after 1 step, GainScheduling-v0
after 2, ValveControl-v0 after 10.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneuma_gym import scenarios
from pneuma_gym.envs import ENV_IDS
from pneuma_gym.errors import CommandError

SHORT = scenarios.get_scenario("paper-heave", duration_s=0.1)
GAIN_TUNING, GAIN_SCHEDULING, VALVE_CONTROL = ENV_IDS
WORKERS = 2


def _async(env_id: str, **kw: Any) -> gym.vector.VectorEnv:
    return gym.make_vec(env_id, num_envs=WORKERS, vectorization_mode="async",
                        vector_kwargs={"context": "fork"}, scenario=SHORT, **kw)


@pytest.mark.parametrize(("env_id", "kw"), [
    (GAIN_TUNING, {"action_mode": "scale", "gain_layout": "per-loop"}),
    (GAIN_TUNING, {"controller": "pid"}),
    (GAIN_SCHEDULING, {"action_mode": "absolute", "controller": "pid",
                       "preview_intervals": 2}),
    (VALVE_CONTROL, {"mode": "residual"}),
])
def test_gymnasium_env_checker_passes_in_the_other_modes(env_id: str, kw: dict) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*render_mode='human' needs a display")
        check_env(gym.make(env_id, scenario=SHORT, **kw).unwrapped)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_async_workers_match_the_sync_vector_env_through_autoresets(env_id: str) -> None:
    steps = 12  # through the autoreset of every env (ValveControl: 10 steps)
    rng = np.random.default_rng(0)
    async_env = _async(env_id)
    sync_env = gym.make_vec(env_id, num_envs=WORKERS, vectorization_mode="sync",
                            scenario=SHORT)
    try:
        actions = [rng.uniform(-1.2, 1.2, async_env.action_space.shape).astype(np.float32)
                   for _ in range(steps)]
        a_obs, _ = async_env.reset(seed=7)
        s_obs, _ = sync_env.reset(seed=7)
        assert a_obs.tobytes() == s_obs.tobytes()
        done = np.zeros(WORKERS, dtype=bool)
        for action in actions:
            ra, rs = async_env.step(action), sync_env.step(action)
            for x, y in zip(ra[:4], rs[:4], strict=True):
                assert x.tobytes() == y.tobytes()
            done |= ra[2] | ra[3]
        assert done.all()  # every sub-env ended an episode and was reset
    finally:
        async_env.close()
        sync_env.close()
    assert async_env.closed


#: bad actions: how to spoil a valid batch, and what the error says
_KINDS = ("nan", "inf", "wide", "narrow", "text", "complex", "none")


@st.composite
def bad_batches(draw: st.DrawFn) -> tuple[str, Any, str]:
    """(env id, a batch of WORKERS actions with one bad, a text the error must hold)."""
    env_id = draw(st.sampled_from(ENV_IDS))
    width = 3 if env_id == VALVE_CONTROL else 4
    kind = draw(st.sampled_from(_KINDS))
    row, col = draw(st.integers(0, WORKERS - 1)), draw(st.integers(0, width - 1))
    rows: list[list[Any]] = [[draw(st.floats(-1.0, 1.0)) for _ in range(width)]
                             for _ in range(WORKERS)]
    if kind in ("nan", "inf"):
        rows[row][col] = math.nan if kind == "nan" else draw(st.sampled_from(
            [math.inf, -math.inf]))
        return env_id, np.array(rows), "action must be finite, got ["
    if kind in ("wide", "narrow"):
        rows[row] = rows[row] + [0.0] if kind == "wide" else rows[row][:-1]
        got = width + 1 if kind == "wide" else width - 1
        batch = np.empty(WORKERS, dtype=object)  # ragged: one row per worker
        for i, r in enumerate(rows):
            batch[i] = np.array(r)
        return env_id, batch, f"action must have shape ({width},), got shape ({got},)"
    if kind == "text":
        rows[row][col] = draw(st.text(max_size=4))
        return env_id, np.array(rows, dtype=object), "action must be"
    if kind == "complex":
        return (env_id, np.array(rows, dtype=complex),
                "action must be real numbers (bool, int or float)")
    rows[row][col] = None
    return env_id, np.array(rows, dtype=object), "None"


@settings(max_examples=24, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(bad=bad_batches())
def test_a_bad_action_in_a_worker_is_raised_in_the_parent_naming_it(
        bad: tuple[str, Any, str]) -> None:
    env_id, batch, says = bad
    venv = _async(env_id)
    try:
        venv.reset(seed=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Gymnasium warns the worker's traceback
            with pytest.raises(CommandError) as exc:
                venv.step(batch)
        assert says in str(exc.value), (says, str(exc.value))
    finally:
        venv.close()
    assert venv.closed


def test_out_of_range_actions_are_clipped_and_a_wrong_batch_is_gymnasiums_error() -> None:
    venv, twin = _async(GAIN_TUNING), _async(GAIN_TUNING)
    try:
        venv.reset(seed=3)
        twin.reset(seed=3)
        far = np.array([[5.0, -7.0, 1e30, 0.5], [-1e300, 2.0, 0.0, -3.0]], np.float64)
        a, b = venv.step(far), twin.step(np.clip(far, -1.0, 1.0).astype(np.float32))
        for x, y in zip(a[:4], b[:4], strict=True):
            assert x.tobytes() == y.tobytes()
        with pytest.raises(ValueError):  # Gymnasium splits the batch before any env
            venv.step(np.zeros((WORKERS + 1, 4), np.float32))
    finally:
        venv.close()
        twin.close()
    assert venv.closed and twin.closed
