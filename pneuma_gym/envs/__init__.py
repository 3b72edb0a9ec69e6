"""Gymnasium environments of pneuma-gym, registered under the namespace ``PneumaGym``.

``import pneuma_gym`` registers them without importing Gymnasium: at once if Gymnasium is
already imported, else as soon as it is (:mod:`pneuma_gym.gym_registration`).
``gym.make("pneuma_gym:PneumaGym/GainTuning-v0")`` also works without the import
(Gymnasium imports the module named before the colon). The package also declares the
``gymnasium.envs`` plugin entry point (:func:`register_envs`), which Gymnasium versions
that load plugins (0.26-0.29) use; Gymnasium 1.x no longer loads plugins.

| id | decision | action |
|---|---|---|
| ``PneumaGym/GainTuning-v0`` | once per episode | normalised gains |
| ``PneumaGym/GainScheduling-v0`` | every 50 ms | gains (scaled or absolute) |
| ``PneumaGym/ValveControl-v0`` | every 10 ms | valve commands (direct or residual) |
"""

from __future__ import annotations

from pneuma_gym.gym_registration import ENV_IDS, register_envs

__all__ = ["ENV_IDS", "register_envs"]
