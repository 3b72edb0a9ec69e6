"""Plant physics of the pneumatic platform: valves, chambers, pistons, sensors, integrator.

No gymnasium here: the plant is a pure function of parameters, state and commands.
"""

from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.openloop import PlantTrajectory, simulate_open_loop
from pneuma_gym.plant.pack import PackedPlant, pack
from pneuma_gym.plant.state import InitialState, initial_state

__all__ = [
    "InitialState",
    "PackedPlant",
    "PlantTrajectory",
    "Solver",
    "initial_state",
    "pack",
    "simulate_open_loop",
]
