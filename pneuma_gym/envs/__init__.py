"""Gymnasium environments of pneuma-gym, registered under the namespace ``PneumaGym``.

``import pneuma_gym`` registers them; ``gym.make("pneuma_gym:PneumaGym/GainTuning-v0")``
also works without the import (Gymnasium imports the module named before the colon).
The package also declares the ``gymnasium.envs`` plugin entry point, which Gymnasium
versions that load plugins (0.26-0.29) use; Gymnasium 1.x no longer loads plugins.

| id | decision | action |
|---|---|---|
| ``PneumaGym/GainTuning-v0`` | once per episode | normalised gains |
| ``PneumaGym/GainScheduling-v0`` | every 50 ms | gains (scaled or absolute) |
| ``PneumaGym/ValveControl-v0`` | every 10 ms | valve commands (direct or residual) |
"""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = (
    "PneumaGym/GainTuning-v0",
    "PneumaGym/GainScheduling-v0",
    "PneumaGym/ValveControl-v0",
)

_ENTRY = {
    "PneumaGym/GainTuning-v0": "pneuma_gym.envs.gain_tuning:GainTuningEnv",
    "PneumaGym/GainScheduling-v0": "pneuma_gym.envs.gain_scheduling:GainSchedulingEnv",
    "PneumaGym/ValveControl-v0": "pneuma_gym.envs.valve_control:ValveControlEnv",
}
_VECTOR = {
    "PneumaGym/GainTuning-v0": "pneuma_gym.envs.vector:GainTuningVectorEnv",
    "PneumaGym/GainScheduling-v0": "pneuma_gym.envs.vector:GainSchedulingVectorEnv",
    "PneumaGym/ValveControl-v0": "pneuma_gym.envs.vector:ValveControlVectorEnv",
}


def register_envs() -> None:
    """Register the PneumaGym environments (idempotent)."""
    for env_id, entry in _ENTRY.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry, vector_entry_point=_VECTOR[env_id],
                     disable_env_checker=False)


register_envs()
