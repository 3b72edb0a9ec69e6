"""pneuma-gym: simulator, controllers and Gymnasium environments for 3-DoF pneumatic
parallel mechanisms (Huang et al., Actuators 2024, 13, 89).

Main entry points::

    pneuma_gym.simulate(...)     # one closed-loop rollout -> Rollout (metrics, plots, files)
    pneuma_gym.evaluate(...)     # M gain vectors x K plants, compiled and parallel
    pneuma_gym.plant.simulate_open_loop(...)   # valve commands in, time series out
"""

# first: drops numba caches made from other kernel sources (see pneuma_gym.kernel_cache)
from pneuma_gym import kernel_cache as kernel_cache

# isort: split
from pneuma_gym import envs as envs  # registers the PneumaGym/* environments
from pneuma_gym.controllers.config import CooperativeOptions, PIDOptions
from pneuma_gym.controllers.gains import GainLayout, GainSet, layout_for
from pneuma_gym.cost import CostBreakdown, CostWeights
from pneuma_gym.evaluation import Evaluation, evaluate
from pneuma_gym.params import PlantParams, preset
from pneuma_gym.plant import InitialState, Solver, simulate_open_loop
from pneuma_gym.randomization import DomainRandomization
from pneuma_gym.rollout import Rollout, simulate

__version__ = "0.1.0"

__all__ = [
    "CooperativeOptions",
    "CostBreakdown",
    "CostWeights",
    "DomainRandomization",
    "Evaluation",
    "GainLayout",
    "GainSet",
    "InitialState",
    "PIDOptions",
    "PlantParams",
    "Rollout",
    "Solver",
    "evaluate",
    "layout_for",
    "preset",
    "simulate",
    "simulate_open_loop",
]
