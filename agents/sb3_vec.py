"""Adapter: a PneumaGym native vector env as a stable-baselines3 ``VecEnv``.

Stable-baselines3 does not accept Gymnasium ``VectorEnv`` objects. This adapter keeps the
one-compiled-call-per-step speed of :class:`pneuma_gym.envs.vector.NativeVectorEnv` and
speaks SB3's protocol: ``step_async``/``step_wait``, auto-reset inside ``step_wait`` with
the final observation in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` for truncations.

>>> from agents.sb3_vec import make_sb3_vec_env
>>> venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=8, seed=0)
>>> venv.num_envs, venv.reset().shape, venv.action_space.shape
(8, (8, 31), (4,))
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import pneuma_gym  # noqa: F401  (registers the environments)
from pneuma_gym.envs.vector import NativeVectorEnv


class NativeSB3VecEnv(VecEnv):
    """SB3 VecEnv over the sub-environments of a :class:`NativeVectorEnv`."""

    def __init__(self, vec: NativeVectorEnv) -> None:
        self.vec = vec
        super().__init__(vec.num_envs, vec.single_observation_space,
                         vec.single_action_space)
        self._actions: np.ndarray | None = None
        self._seeds: list[int | None] = [None] * vec.num_envs

    def reset(self) -> np.ndarray:
        obs = []
        for i, env in enumerate(self.vec.envs):
            o, _ = env.reset(seed=self._seeds[i])
            obs.append(o)
        self._seeds = [None] * self.num_envs
        self.vec._done[:] = False
        return np.stack(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.vec.action_space.shape)

    def step_wait(self):
        assert self._actions is not None, "step_async first"
        res = self.vec.step_envs(self._actions)
        obs, dones, infos = res.obs, res.terminated | res.truncated, res.info_dicts()
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(res.truncated[i] and not res.terminated[i])
            obs[i], _ = self.vec.envs[i].reset()
        return obs, res.reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.vec.close()

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        return self._seeds

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.vec.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for i in self._get_indices(indices):
            setattr(self.vec.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        return [getattr(self.vec.envs[i], method_name)(*method_args, **method_kwargs)
                for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        return [env.render() for env in self.vec.envs]


def make_sb3_vec_env(env_id: str, n_envs: int = 8, seed: int | None = 0,
                     **env_kwargs: Any) -> NativeSB3VecEnv:
    """The native vector env of ``env_id`` with ``n_envs`` sub-envs, adapted for SB3."""
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                       **env_kwargs)
    venv = NativeSB3VecEnv(vec.unwrapped if hasattr(vec, "unwrapped") else vec)
    venv.seed(seed)
    return venv
