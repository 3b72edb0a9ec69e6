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

Beyond DummyVecEnv, per-sub-env ``reset_options`` are used at *every* reset (``reset()``
and the auto-resets of ``step_wait``): :func:`make_suite_vec_env` pins sub-env i to case
i of a benchmark suite that way, so an evaluation plays every case exactly once.

>>> from agents.sb3_vec import make_sb3_vec_env, make_suite_vec_env
>>> venv = make_sb3_vec_env("PneumaGym/GainScheduling-v0", n_envs=8, seed=0)
>>> venv.num_envs, venv.reset().shape, venv.action_space.shape
(8, (8, 31), (4,))
>>> evals = make_suite_vec_env("PneumaGym/GainScheduling-v0", "val-v0-quick")
>>> evals.num_envs, evals.reset_options
(3, [{'suite_case': 0}, {'suite_case': 1}, {'suite_case': 2}])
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
    reset_options : sequence of dict, length ``vec.num_envs``, or None
        Reset options of each sub-environment used at every one of its resets, the
        auto-resets of :meth:`step_wait` included (e.g. ``{"suite_case": i}``); the
        options of ``set_options`` are merged over them for the next :meth:`reset`.

    Raises
    ------
    ValueError
        ``reset_options`` of the wrong length.
    """

    def __init__(self, vec: NativeVectorEnv,
                 reset_options: Sequence[dict[str, Any]] | None = None) -> None:
        self.vec = vec
        super().__init__(vec.num_envs, vec.single_observation_space,
                         vec.single_action_space)
        self._actions: np.ndarray | None = None
        if reset_options is None:
            reset_options = [{} for _ in range(vec.num_envs)]
        if len(reset_options) != vec.num_envs:
            raise ValueError(f"got {len(reset_options)} reset_options for "
                             f"{vec.num_envs} sub-environments")
        self.reset_options: list[dict[str, Any]] = [dict(o) for o in reset_options]

    def reset(self) -> np.ndarray:
        """Reset every sub-environment with the pending seeds and options (used once),
        merged over the permanent ``reset_options``."""
        options = [{**fixed, **(opts or {})} or None
                   for fixed, opts in zip(self.reset_options, self._options, strict=True)]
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
            obs[ended], reset_infos = self.vec.reset_envs(
                ended, options=[self.reset_options[i] or None for i in ended.tolist()])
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
                     reset_options: Sequence[dict[str, Any]] | None = None,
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
    reset_options : sequence of dict, length ``n_envs``, or None
        Options of every reset of each sub-env (see :class:`NativeSB3VecEnv`).
    **env_kwargs
        Arguments of the env.
    """
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                       **env_kwargs)
    venv = NativeSB3VecEnv(vec.unwrapped if hasattr(vec, "unwrapped") else vec,
                           reset_options=reset_options)
    if seed is not None:
        venv.seed(seed)
    return venv


def make_suite_vec_env(env_id: str, suite: str, **env_kwargs: Any) -> NativeSB3VecEnv:
    """One sub-env per case of a benchmark suite, sub-env i pinned to case i.

    Every reset of sub-env i (the first and each auto-reset) plays case i
    (``{"suite_case": i}``), so ``n_cases`` episodes, one per sub-env, play every case
    of the suite exactly once, in suite order -- what an evaluation over the suite needs
    (SB3's ``evaluate_policy`` with ``n_eval_episodes = num_envs`` runs one episode per
    sub-env). The cases fix plant and sensor noise, so no seed is involved.

    Parameters
    ----------
    env_id : str
        A PneumaGym id.
    suite : str
        A registered suite (:func:`pneuma_gym.protocol.list_suites`).
    **env_kwargs
        Other arguments of the env (not ``suite``).

    Returns
    -------
    NativeSB3VecEnv
        ``len(get_suite(suite))`` sub-environments.

    Raises
    ------
    ParameterError
        An unknown suite (with a suggestion).
    """
    from pneuma_gym.protocol import get_suite

    n = len(get_suite(suite))
    return make_sb3_vec_env(env_id, n_envs=n, seed=None,
                            reset_options=[{"suite_case": i} for i in range(n)],
                            suite=suite, **env_kwargs)
