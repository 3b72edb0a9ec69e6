"""Native vector environments: N sub-environments stepped by one compiled, parallel call.

``gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` returns one of these. The vector env holds one
:class:`~pneuma_gym.envs.task.Task` (spaces, episode source, batched functions), N
generators (one per sub-environment, seeded as N single envs would be) and one
:class:`~pneuma_gym.envs.rows.KernelRows` with a row per sub-environment: a step checks
and configures all rows at once, runs the kernel in place on them (one parallel call) and
computes all observations, rewards and infos at once -- with the code a single env runs
on its one row, so the results are bit for bit those of independent single envs.
Autoreset follows Gymnasium's default NEXT_STEP mode: the step after a sub-environment's
episode ended resets it and returns its first observation with reward 0.

For adapters that reset sub-environments themselves (``agents/sb3_vec.py`` adapts this
class to stable-baselines3's VecEnv), :meth:`NativeVectorEnv.step_without_autoreset` and
:meth:`NativeVectorEnv.reset_envs` are the public halves of that protocol.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pneuma_gym.envs.base import PneumaEnv
from pneuma_gym.envs.config import is_number
from pneuma_gym.envs.gain_scheduling import GainSchedulingEnv
from pneuma_gym.envs.gain_tuning import GainTuningEnv
from pneuma_gym.envs.render import PlatformRenderer
from pneuma_gym.envs.rows import Rows, StepBatch, info_dicts, run_closed_loop
from pneuma_gym.envs.task import Task, action_array
from pneuma_gym.envs.valve_control import ValveControlEnv
from pneuma_gym.plant.integrator import Solver

ResetOptions = Mapping[str, Any] | None


class NativeVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """Vectorised version of ``env_class``: its task on ``num_envs`` rows.

    Parameters
    ----------
    num_envs : int
        >= 1 (a numpy integer too).
    render_mode : {"rgb_array"} or None
        ``render()`` draws sub-environment 0.
    **kwargs
        The arguments of ``env_class`` (the same for every sub-environment).

    Attributes
    ----------
    task : Task
        Spaces, episode source and batched functions shared by the sub-environments.
    np_randoms : list of numpy.random.Generator or None
        The generator of each sub-environment (None until its first reset).
    observation_names : tuple of str
        One readable name per channel of a sub-environment's observation.

    Raises
    ------
    TypeError
        ``num_envs`` not a whole number (a bool, a float), or an argument of the env of
        the wrong type.
    ValueError
        ``num_envs`` < 1, or an argument of the env out of its range.
    """

    env_class: ClassVar[type[PneumaEnv]] = GainTuningEnv
    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                          "render_modes": ["rgb_array"]}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        if not is_number(num_envs) or not isinstance(num_envs, int | np.integer):
            raise TypeError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} must be a whole number >= 1")
        num_envs = int(num_envs)
        # the env constructor checks the arguments and builds the task (an env holds
        # nothing else until its first reset)
        self.task: Task = self.env_class(render_mode=render_mode, **kwargs).task
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.single_observation_space = self.task.observation_space
        self.single_action_space = self.task.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_names = self.task.observation_names
        self.np_randoms: list[np.random.Generator | None] = [None] * num_envs
        self._rows = self.task.make_rows(num_envs)
        self._index = np.arange(num_envs)
        self._done = np.zeros(num_envs, dtype=bool)
        self._renderer: PlatformRenderer | None = None

    @property
    def solver(self) -> Solver:
        """The integrator settings the rows run at: the env's solver, or the finest step
        any of the current episodes' plants needs (each ``Episode.solver``)."""
        return self.task.solver

    # --- gymnasium API --------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: ResetOptions = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment.

        Parameters
        ----------
        seed : int, sequence of (int or None), or None
            An int seeds sub-environment i with ``seed + i``; a sequence gives each its
            seed; None keeps the generators (seeding new ones from entropy).
        options : dict or None
            Passed to every sub-environment (see :meth:`PneumaEnv.reset
            <pneuma_gym.envs.base.PneumaEnv.reset>`).

        Returns
        -------
        obs : ndarray, shape (num_envs, O), float32
        info : dict
            Gymnasium's vector info: key -> (num_envs,) array, plus ``_key`` masks (a
            dict-valued key, GainTuning's ``"gains"``, as a dict of them).

        Raises
        ------
        ValueError
            A seed list of the wrong length, or an unknown option key.
        """
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        obs, info = self._reset_rows(self._index, seeds, [options] * self.num_envs)
        return obs, self._merge(self.num_envs, [(self._index, info)])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        """Step every sub-environment; those whose episode ended at the previous step are
        reset instead (reward 0, flags False, the reset's info).

        Parameters
        ----------
        actions : array_like, shape (num_envs, *action shape)
            Real numbers; out-of-range values are clipped to the box. The action of a
            sub-environment that is being reset is ignored.

        Raises
        ------
        CommandError
            (a ValueError) A wrong shape, not real numbers, or NaN/inf in the action of
            a sub-environment that steps. No sub-environment moves then: the next valid
            step goes on as if the bad actions had not been sent.
        RuntimeError
            Before the first reset.
        """
        actions = self._check(actions)
        n = self.num_envs
        done = self._done
        if not done.any():
            res = self._step_rows(actions, slice(None))
            obs, rew, term, trunc = res.obs, res.reward, res.terminated, res.truncated
            parts = [(self._index, res.info)]
        else:
            obs = np.zeros(self.observation_space.shape,
                           dtype=self.single_observation_space.dtype)
            rew = np.zeros(n)
            term, trunc = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
            parts = []
            idx = np.flatnonzero(~done)
            if idx.size:
                res = self._step_rows(actions[idx], idx)
                obs[idx], rew[idx] = res.obs, res.reward
                term[idx], trunc[idx] = res.terminated, res.truncated
                parts.append((idx, res.info))
            again = np.flatnonzero(done)
            obs[again], info = self.task.reset_rows(
                self._rows, again, [self.np_randoms[i] for i in again.tolist()])
            parts.append((again, info))
        self._done = term | trunc
        return obs, rew, term, trunc, self._merge(n, parts)

    # --- the public halves of an autoreset, for adapters ------------------------------
    def step_without_autoreset(self, actions: np.ndarray) -> StepBatch:
        """Step every sub-environment once; none is reset.

        Sub-environments whose episode ended stay so until :meth:`reset_envs` (stepping
        them again raises, except GainTuning-v0, which replays its episode).

        Parameters
        ----------
        actions : ndarray, shape (num_envs, *action shape)

        Returns
        -------
        StepBatch
            ``obs`` (num_envs, O), ``reward``, ``terminated``, ``truncated`` (num_envs,),
            ``info`` key -> (num_envs,) array.

        Raises
        ------
        CommandError
            As :meth:`step`; no sub-environment moves then.
        RuntimeError
            Before the first reset, or a sub-environment whose episode ended (except
            GainTuning-v0).
        """
        res = self._step_rows(self._check(actions), slice(None))
        self._done = res.terminated | res.truncated
        return res

    def reset_envs(self, indices: Sequence[int] | np.ndarray,
                   seeds: Sequence[int | None] | None = None,
                   options: Sequence[ResetOptions] | None = None
                   ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Reset the sub-environments ``indices`` (the others keep running).

        Parameters
        ----------
        indices : sequence of int, length m
        seeds : sequence of (int or None), length m, or None
            A seed per sub-environment (None: keep its generator).
        options : sequence of (dict or None), length m, or None
            Reset options per sub-environment.

        Returns
        -------
        obs : ndarray, shape (m, O), float32
        infos : list of dict
            The reset info of each, Python scalars.

        Raises
        ------
        ValueError
            Lengths that do not match, an index out of range or an unknown option key.
        """
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_envs):
            raise ValueError(f"indices must be in [0, {self.num_envs}), got {idx.tolist()}")
        m = idx.size
        seeds = [None] * m if seeds is None else list(seeds)
        opts = [None] * m if options is None else list(options)
        if len(opts) != m:
            raise ValueError(f"got {len(opts)} options for {m} sub-environments")
        obs, info = self._reset_rows(idx, seeds, opts)
        return obs, info_dicts(info)

    # --- internals ------------------------------------------------------------------
    def _reset_rows(self, idx: np.ndarray, seeds: list[int | None],
                    options: list[ResetOptions]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        if len(seeds) != idx.size:
            raise ValueError(f"got {len(seeds)} seeds for {idx.size} envs")
        rngs = [seeding.np_random(s)[0] if s is not None or self.np_randoms[i] is None
                else self.np_randoms[i] for i, s in zip(idx.tolist(), seeds, strict=True)]
        obs, info = self.task.reset_rows(self._rows, idx, rngs, options)
        for i, rng in zip(idx.tolist(), rngs, strict=True):  # kept once the reset worked
            self.np_randoms[i] = rng
        self._done[idx] = False
        return obs, info

    def _check(self, actions: Any) -> np.ndarray:
        """(num_envs, *action shape) float64 actions (finiteness is checked for the rows
        that step: a row being autoreset ignores its action)."""
        if not self._rows.n_ticks.all():  # a row without an episode
            raise RuntimeError("call reset() before step()")
        return action_array(actions, self.action_space.shape, "actions")

    def _step_rows(self, actions: np.ndarray, idx: Rows) -> StepBatch:
        """Step the sub-envs ``idx`` with ``actions`` (m, *action shape)."""
        self.task.prepare(self._rows, idx, actions)
        run_closed_loop(self._rows, self.task.solver)
        return self.task.finish(self._rows, idx)

    @staticmethod
    def _merge(n: int, parts: list[tuple[np.ndarray, dict[str, np.ndarray]]]
               ) -> dict[str, Any]:
        """Gymnasium's vector info convention: key -> (n,) array, plus ``_key`` masks.

        ``parts``: (rows (m,), key -> values (m,) of those rows). A key's array is bool if
        all its values are, float64 if all are numbers, else object; rows without the
        key hold False, 0.0 or None. A key whose values are dicts (GainTuning's
        ``"gains"``) is a dict of such arrays and masks, one per dict key, as Gymnasium's
        own vector envs give it.
        """
        keys = sorted({k for _, cols in parts for k in cols})
        whole = len(parts) == 1 and len(parts[0][0]) == n
        out: dict[str, Any] = {}
        for k in keys:
            chunks = [(rows, cols[k]) for rows, cols in parts if k in cols]
            if all(isinstance(x, dict) for _, v in chunks for x in v):
                out[k] = NativeVectorEnv._merge(n, _dict_parts(chunks))
                out[f"_{k}"] = np.zeros(n, dtype=bool)
                for rows, _ in chunks:
                    out[f"_{k}"][rows] = True
                continue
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

    def render(self) -> np.ndarray | None:
        """Sub-environment 0 as an RGB array (``render_mode="rgb_array"``), else None."""
        return self.render_env(0) if self.render_mode == "rgb_array" else None

    def render_env(self, i: int) -> np.ndarray:
        """Sub-environment ``i`` as an RGB array (H, W, 3) uint8."""
        if self._renderer is None:
            self._renderer = PlatformRenderer(self.task.source.base, "rgb_array")
        return self._renderer.draw(*self.task.view(self._rows, i))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _dict_parts(chunks: list[tuple[np.ndarray, np.ndarray]]
                ) -> list[tuple[np.ndarray, dict[str, np.ndarray]]]:
    """The parts of :meth:`NativeVectorEnv._merge` of dict values: (rows, key -> values)
    per chunk (rows (m,), dicts (m,)) and dict key."""
    out = []
    for rows, dicts in chunks:
        for key in sorted({key for d in dicts for key in d}):
            have = np.array([key in d for d in dicts])
            out.append((np.asarray(rows)[have],
                        {key: np.asarray([d[key] for d in dicts if key in d])}))
    return out


def _merged_dtype(columns: list[np.ndarray]) -> type:
    kinds = {c.dtype.kind for c in columns}
    if kinds == {"b"}:
        return bool
    return float if kinds <= {"b", "i", "u", "f"} else object


class GainTuningVectorEnv(NativeVectorEnv):
    """GainTuning-v0 on ``num_envs`` rows (see :class:`NativeVectorEnv`)."""

    env_class: ClassVar[type[PneumaEnv]] = GainTuningEnv


class GainSchedulingVectorEnv(NativeVectorEnv):
    """GainScheduling-v0 on ``num_envs`` rows (see :class:`NativeVectorEnv`)."""

    env_class: ClassVar[type[PneumaEnv]] = GainSchedulingEnv


class ValveControlVectorEnv(NativeVectorEnv):
    """ValveControl-v0 on ``num_envs`` rows (see :class:`NativeVectorEnv`)."""

    env_class: ClassVar[type[PneumaEnv]] = ValveControlEnv


__all__ = ["GainSchedulingVectorEnv", "GainTuningVectorEnv", "NativeVectorEnv",
           "ValveControlVectorEnv"]
