"""Native vector environments: N sub-environments stepped by one compiled, parallel call.

``gym.make_vec("PneumaGym/GainScheduling-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` returns one of these. Each sub-environment is
an ordinary single env (its own ``np_random``, episode and bookkeeping); only the kernel
runs batched (:func:`pneuma_gym.rollout_kernel.closed_loop_batch_continue`), spread over
all cores. Autoreset follows Gymnasium's default NEXT_STEP mode: the step after a
sub-environment's episode ended resets it and returns its first observation with reward 0.

Stable-baselines3 does not take Gymnasium VectorEnvs; ``agents/sb3_vec.py`` adapts this
class to SB3's VecEnv interface.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pneuma_gym.envs.gain_scheduling import GainSchedulingEnv
from pneuma_gym.envs.gain_tuning import GainTuningEnv
from pneuma_gym.envs.valve_control import ValveControlEnv
from pneuma_gym.plant.openloop import stack_packed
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
        obs, infos = [], []
        for env, s in zip(self.envs, seeds, strict=True):
            o, i = env.reset(seed=s, options=options)
            obs.append(o)
            infos.append(i)
        self._done[:] = False
        return np.stack(obs), self._merge(infos)

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, "
                             f"got {actions.shape}")
        n = self.num_envs
        obs = [None] * n
        rew = np.zeros(n)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        jobs: list[int] = []
        prepared = []
        for i, env in enumerate(self.envs):
            if self._done[i]:
                obs[i], infos[i] = env.reset()
                continue
            prepared.append(env.prepare_step(actions[i]))
            jobs.append(i)
        if jobs:
            fails = self._run(jobs, prepared)
            for i, fail in zip(jobs, fails, strict=True):
                obs[i], rew[i], term[i], trunc[i], infos[i] = self.envs[i].finish_step(
                    int(fail))
        self._done = term | trunc
        return np.stack(obs), rew, term, trunc, self._merge(infos)

    def _run(self, jobs: list[int], prepared: list) -> np.ndarray:
        """One compiled call for all jobs: stack their inputs, run, scatter the state."""
        m = len(jobs)
        n_max = max(p[0].shape[0] for p in prepared)
        demand = np.zeros((m, n_max, 3))
        ff = np.zeros((m, n_max, 3))
        lengths = np.zeros(m, dtype=np.int64)
        for j, (dem, f, _) in enumerate(prepared):
            lengths[j] = dem.shape[0]
            demand[j, : dem.shape[0]] = dem
            ff[j, : dem.shape[0]] = f
        cfg = np.stack([p[2] for p in prepared])
        states = [self.envs[i].kernel_state for i in jobs]
        episodes = [self.envs[i]._episode for i in jobs]
        cp, gp, mass, coupled = stack_packed([e.packed for e in episodes])
        y = np.stack([s.y for s in states])
        mode = np.stack([s.mode for s in states])
        acc = np.stack([s.acc for s in states])
        impact = np.stack([s.impact for s in states])
        cs = np.stack([s.cs for s in states])
        seeds = np.array([e.noise_seed for e in episodes], dtype=np.uint64)
        fail = np.full(m, -1, dtype=np.int64)
        closed_loop_batch_continue(demand, lengths, ff, cfg, cp, gp, mass, coupled, y, mode,
                                   seeds, self.solver.physics_dt, self.solver.substeps,
                                   self.solver.method_id, self.solver.max_rate_dt, acc,
                                   impact, cs, fail)
        for j, s in enumerate(states):
            s.y[:], s.mode[:], s.acc[:], s.impact[:], s.cs[:] = (y[j], mode[j], acc[j],
                                                                 impact[j], cs[j])
        return fail

    @staticmethod
    def _merge(infos: list[dict[str, Any]]) -> dict[str, Any]:
        """Gymnasium's vector info convention: key -> array, plus ``_key`` masks."""
        out: dict[str, Any] = {}
        keys = {k for i in infos for k in i}
        for k in sorted(keys):
            vals = [i.get(k) for i in infos]
            mask = np.array([k in i for i in infos])
            if all(isinstance(v, (bool, np.bool_)) for v in vals if v is not None):
                arr = np.array([bool(v) if v is not None else False for v in vals])
            elif all(isinstance(v, (int, float, np.number)) for v in vals if v is not None):
                arr = np.array([float(v) if v is not None else 0.0 for v in vals])
            else:
                arr = np.array(vals, dtype=object)
            out[k] = arr
            out[f"_{k}"] = mask
        return out

    def render(self):
        return self.envs[0].render() if self.render_mode == "rgb_array" else None

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()


class GainTuningVectorEnv(NativeVectorEnv):
    env_class: ClassVar[type] = GainTuningEnv


class GainSchedulingVectorEnv(NativeVectorEnv):
    env_class: ClassVar[type] = GainSchedulingEnv


class ValveControlVectorEnv(NativeVectorEnv):
    env_class: ClassVar[type] = ValveControlEnv


__all__ = ["GainSchedulingVectorEnv", "GainTuningVectorEnv", "NativeVectorEnv",
           "ValveControlVectorEnv"]
