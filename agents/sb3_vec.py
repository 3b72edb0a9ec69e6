"""Adapter: a PneumaGym native vector env as a stable-baselines3 ``VecEnv``.

Stable-baselines3 does not accept Gymnasium ``VectorEnv`` objects. This adapter keeps the
one-compiled-call-per-step speed of :class:`pneuma_gym.envs.vector.NativeVectorEnv` and
follows SB3's protocol as its ``DummyVecEnv`` does: ``step_async``/``step_wait`` with
auto-reset inside ``step_wait`` (the final observation in
``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]`` on every step),
``reset()`` consuming the seeds of :meth:`seed` and the options of ``set_options`` once,
and the reset infos in ``reset_infos``. It uses only the vector env's public API
(:meth:`~pneuma_gym.envs.vector.NativeVectorEnv.step_without_autoreset` and
:meth:`~pneuma_gym.envs.vector.NativeVectorEnv.reset_envs`).

>>> from agents.sb3_vec import make_sb3_vec_env
>>> venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=8, seed=0)
>>> venv.num_envs, venv.reset().shape, venv.action_space.shape
(8, (8, 31), (4,))
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

import pneuma_gym  # noqa: F401  (registers the environments)
from pneuma_gym.envs.vector import NativeVectorEnv


class NativeSB3VecEnv(VecEnv):
    """SB3 VecEnv over the sub-environments of a :class:`NativeVectorEnv`.

    The sub-environments share one task, so ``get_attr`` / ``env_method`` look the name
    up on the vector env, then on its task, and give every requested index the same
    value (``env_method`` calls the method once); ``set_attr`` is refused.

    Parameters
    ----------
    vec : NativeVectorEnv
    """

    def __init__(self, vec: NativeVectorEnv) -> None:
        self.vec = vec
        super().__init__(vec.num_envs, vec.single_observation_space,
                         vec.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every sub-environment with the pending seeds and options (used once)."""
        options = [opts or None for opts in self._options]
        obs, infos = self.vec.reset_envs(range(self.num_envs), seeds=self._seeds,
                                         options=options)
        self.reset_infos = infos
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.vec.action_space.shape)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        res = self.vec.step_without_autoreset(self._actions)
        obs, dones, infos = res.obs, res.terminated | res.truncated, res.info_dicts()
        for i, info in enumerate(infos):
            info["TimeLimit.truncated"] = bool(res.truncated[i] and not res.terminated[i])
        ended = np.flatnonzero(dones)
        if ended.size:
            for i in ended.tolist():
                infos[i]["terminal_observation"] = obs[i].copy()
            obs[ended], reset_infos = self.vec.reset_envs(ended)
            for i, info in zip(ended.tolist(), reset_infos, strict=True):
                self.reset_infos[i] = info
        return obs, res.reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.vec.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = self._lookup(attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(
            f"cannot set {attr_name!r}: the sub-environments of a native vector env share "
            "one task; build a new env with the argument instead")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = self._lookup(method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
                       ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but this method assumes "
                          "it is `rgb_array` to obtain images.", stacklevel=2)
            return [None for _ in range(self.num_envs)]
        return [self.vec.render_env(i) for i in range(self.num_envs)]

    def _lookup(self, name: str) -> Any:
        for owner in (self.vec, self.vec.task):
            try:
                return getattr(owner, name)
            except AttributeError:
                continue
        raise AttributeError(f"neither {type(self.vec).__name__} nor its task has {name!r}")


def make_sb3_vec_env(env_id: str, n_envs: int = 8, seed: int | None = 0,
                     **env_kwargs: Any) -> NativeSB3VecEnv:
    """The native vector env of ``env_id`` with ``n_envs`` sub-envs, adapted for SB3.

    Parameters
    ----------
    env_id : str
        A PneumaGym id.
    n_envs : int
    seed : int or None
        Sub-environment i is seeded with ``seed + i`` at the first ``reset()``; None
        leaves them unseeded (entropy).
    **env_kwargs
        Arguments of the env.
    """
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                       **env_kwargs)
    venv = NativeSB3VecEnv(vec.unwrapped if hasattr(vec, "unwrapped") else vec)
    if seed is not None:
        venv.seed(seed)
    return venv
