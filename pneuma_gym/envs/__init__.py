"""Gymnasium environments of pneuma-gym, registered under the namespace ``PneumaGym``.

``import pneuma_gym`` registers them without importing Gymnasium: at once if Gymnasium is
already imported, else as soon as it is (:mod:`pneuma_gym.envs.registration`).
``gym.make("pneuma_gym:PneumaGym/GainTuning-v0")`` also works without the import
(Gymnasium imports the module named before the colon). The package also declares the
``gymnasium.envs`` plugin entry point (:func:`register_envs`), which Gymnasium versions
that load plugins (0.26-0.29) use; Gymnasium 1.x no longer loads plugins.

| id | decision | action |
|---|---|---|
| ``PneumaGym/GainTuning-v0`` | once per episode | normalised gains |
| ``PneumaGym/GainScheduling-v0`` | every 50 ms | gains (scaled or absolute) |
| ``PneumaGym/ValveControl-v0`` | every 10 ms | valve commands (direct or residual) |

How the package is built (one responsibility per module):

* :mod:`~pneuma_gym.envs.config` -- :class:`EnvConfig`, the shared arguments, checked;
* :mod:`~pneuma_gym.envs.episodes` -- episode draws and :class:`EpisodeCase` (a fixed
  episode, ``reset(options={"case": case})``);
* :mod:`~pneuma_gym.envs.features` -- observation features and channel names;
* :mod:`~pneuma_gym.envs.rows` -- the kernel's rows and the one call of the compiled loop;
* :mod:`~pneuma_gym.envs.controller_configs` -- controller configuration vectors;
* :mod:`~pneuma_gym.envs.task` -- the task base: spaces and batched reset / step
  functions on rows; the tasks are in :mod:`~pneuma_gym.envs.gain_tuning`,
  :mod:`~pneuma_gym.envs.interval` (with :mod:`~pneuma_gym.envs.interval_math`),
  :mod:`~pneuma_gym.envs.gain_scheduling` and :mod:`~pneuma_gym.envs.valve_control`;
* :mod:`~pneuma_gym.envs.base` -- the single env, a one-row wrapper of a task;
  :mod:`~pneuma_gym.envs.vector` -- the native vector env, a task on N rows;
  :mod:`~pneuma_gym.envs.render` -- the 3-D view.
"""

from __future__ import annotations

from pneuma_gym.envs.registration import ENV_IDS, register_envs

__all__ = ["ENV_IDS", "register_envs"]
