"""Native vector environments: N sub-environments stepped by one compiled, parallel call.

``gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` returns one of these. Each sub-environment is
an ordinary single env (its own ``np_random``, episode draws and resets), but all of them
keep their episodes in the rows of one shared
:class:`~pneuma_gym.envs.common.KernelRows`: a step validates and configures all rows at
once, runs the kernel (:func:`pneuma_gym.rollout_kernel.closed_loop_batch_continue`,
spread over all cores) in place on them, and computes all observations, rewards and
infos at once -- with the code a single env runs on its one row, so the results are bit
for bit those of independent single envs. The batched code uses the arguments of the
first sub-environment (all are built from the same keyword arguments). Autoreset follows
Gymnasium's default NEXT_STEP mode: the step after a sub-environment's episode ended
resets it and returns its first observation with reward 0.

Stable-baselines3 does not take Gymnasium VectorEnvs; ``agents/sb3_vec.py`` adapts this
class to SB3's VecEnv interface.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pneuma_gym.envs.common import Rows, StepBatch, object_array
from pneuma_gym.envs.gain_scheduling import GainSchedulingEnv
from pneuma_gym.envs.gain_tuning import GainTuningEnv
from pneuma_gym.envs.valve_control import ValveControlEnv
from pneuma_gym.rollout_kernel import closed_loop_batch_continue


class NativeVectorEnv(VectorEnv):
    """Vectorised version of ``env_class``; keyword arguments go to every sub-env."""

    env_class: ClassVar[type] = GainTuningEnv
    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                          "render_modes": ["rgb_array"]}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} must be a whole number >= 1")
        self.num_envs = num_envs
        self.envs = [self.env_class(render_mode=render_mode, **kwargs)
                     for _ in range(num_envs)]
        self.render_mode = render_mode
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.solver = first.solver
        self._rows = first._make_rows(num_envs)
        for i, env in enumerate(self.envs):
            env._bind(self._rows, i)
        self._index = np.arange(num_envs)
        self._done = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            if len(seed) != self.num_envs:
                raise ValueError(f"got {len(seed)} seeds for {self.num_envs} envs")
            seeds = list(seed)
        obs = self._new_obs()
        parts = [self._reset_env(i, obs, seed=s, options=options)
                 for i, s in enumerate(seeds)]
        self._done[:] = False
        return obs, self._merge(self.num_envs, parts)

    def step(self, actions):
        actions = self._check(actions)
        n = self.num_envs
        done = self._done
        if not done.any():
            res = self._step_rows(actions, slice(None))
            obs, rew, term, trunc = res.obs, res.reward, res.terminated, res.truncated
            parts = [(self._index, res.info)]
        else:
            obs, rew = self._new_obs(), np.zeros(n)
            term, trunc = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
            parts = []
            idx = np.flatnonzero(~done)
            if idx.size:
                res = self._step_rows(actions[idx], idx)
                obs[idx], rew[idx] = res.obs, res.reward
                term[idx], trunc[idx] = res.terminated, res.truncated
                parts.append((idx, res.info))
            parts += [self._reset_env(i, obs) for i in np.flatnonzero(done)]
        self._done = term | trunc
        return obs, rew, term, trunc, self._merge(n, parts)

    def step_envs(self, actions) -> StepBatch:
        """Step every sub-environment once, without autoreset (for adapters that reset
        sub-environments themselves, e.g. ``agents/sb3_vec.py``)."""
        return self._step_rows(self._check(actions), slice(None))

    def _check(self, actions) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, "
                             f"got {actions.shape}")
        if not self._rows.n_ticks.all():  # a row without an episode
            raise RuntimeError("call reset() before step()")
        return actions

    def _new_obs(self) -> np.ndarray:
        return np.zeros(self.observation_space.shape, dtype=self.single_observation_space.dtype)

    def _reset_env(self, i: int, obs: np.ndarray, **kwargs: Any
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reset sub-env ``i`` into ``obs[i]``; its info as a part for :meth:`_merge`."""
        obs[i], info = self.envs[i].reset(**kwargs)
        return np.array([i]), {k: _column([v]) for k, v in info.items()}

    def _step_rows(self, actions: np.ndarray, idx: Rows) -> StepBatch:
        """Step the sub-envs ``idx`` with ``actions`` (m, *action shape)."""
        lead = self.envs[0]
        lead._prepare_rows(self._rows, idx, actions)
        self._run()
        return lead._finish_rows(self._rows, idx)

    def _run(self) -> None:
        """One compiled call over all rows (rows with length 0 are skipped)."""
        r, s = self._rows, self.solver
        demand, ff = r.batch_inputs()
        closed_loop_batch_continue(demand, r.lengths, ff, r.cfg, r.cp, r.gp, r.mass,
                                   r.coupled, r.y, r.mode, r.seeds, s.physics_dt, s.substeps,
                                   s.method_id, s.max_rate_dt, r.acc, r.impact, r.cs, r.fail)

    @staticmethod
    def _merge(n: int, parts: list[tuple[np.ndarray, dict[str, np.ndarray]]]
               ) -> dict[str, Any]:
        """Gymnasium's vector info convention: key -> (n,) array, plus ``_key`` masks.

        ``parts``: (rows (m,), key -> values (m,) of those rows). A key's array is bool if
        all its values are, float64 if all are numbers, else object; rows without the
        key hold False, 0.0 or None.
        """
        keys = sorted({k for _, cols in parts for k in cols})
        whole = len(parts) == 1 and len(parts[0][0]) == n
        out: dict[str, Any] = {}
        for k in keys:
            chunks = [(rows, cols[k]) for rows, cols in parts if k in cols]
            dtype = _merged_dtype([v for _, v in chunks])
            if whole:
                arr, mask = chunks[0][1].astype(dtype, copy=False), np.ones(n, dtype=bool)
            else:
                arr = np.full(n, None, dtype=object) if dtype is object else np.zeros(n, dtype)
                mask = np.zeros(n, dtype=bool)
                for rows, v in chunks:
                    arr[rows] = v
                    mask[rows] = True
            out[k] = arr
            out[f"_{k}"] = mask
        return out

    def render(self):
        return self.envs[0].render() if self.render_mode == "rgb_array" else None

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()


def _column(values: list[Any]) -> np.ndarray:
    """Info values of several sub-envs as an array: bool, float64 or object."""
    if all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.array([bool(v) for v in values])
    if all(isinstance(v, (int, float, np.number)) for v in values):
        return np.array([float(v) for v in values])
    return object_array(values)


def _merged_dtype(columns: list[np.ndarray]) -> type:
    kinds = {c.dtype.kind for c in columns}
    if kinds == {"b"}:
        return bool
    return float if kinds <= {"b", "i", "u", "f"} else object


class GainTuningVectorEnv(NativeVectorEnv):
    env_class: ClassVar[type] = GainTuningEnv


class GainSchedulingVectorEnv(NativeVectorEnv):
    env_class: ClassVar[type] = GainSchedulingEnv


class ValveControlVectorEnv(NativeVectorEnv):
    env_class: ClassVar[type] = ValveControlEnv


__all__ = ["GainSchedulingVectorEnv", "GainTuningVectorEnv", "NativeVectorEnv",
           "ValveControlVectorEnv"]
