"""Batched evaluation: M gain vectors x K plants in one compiled, parallel call.

The workhorse of the tuner and of the gain-tuning environment. Every gain vector meets
the same K plants and the same sensor noise (common random numbers), so differences in
cost are differences between the gains. Each (gain, plant) job depends only on its own
inputs: results are identical for any number of threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import Options, pack_controllers
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.cost import CostWeights, cost_from_sums
from pneuma_gym.errors import ParameterError
from pneuma_gym.kernel_cache import kernel_array
from pneuma_gym.parallel import numba_threads
from pneuma_gym.params import PlantParams, resolve
from pneuma_gym.plant.integrator import Solver, pack_for, solver_for
from pneuma_gym.plant.pack import PlantBatch, stack_packed
from pneuma_gym.plant.sensors import platform_seeds
from pneuma_gym.plant.state import InitialState, initial_state
from pneuma_gym.randomization import DomainRandomization, randomized_plants
from pneuma_gym.rollout_kernel import closed_loop_batch, new_loop_state
from pneuma_gym.run_inputs import sample_demand

ScenarioLike = str | Path | scenarios.Scenario
PARTS = ("tracking_mm", "sync_mm", "effort", "chatter", "end_stop_fraction")


@dataclass(frozen=True)
class Evaluation:
    """Costs of M gain vectors on K plants (and one or more scenarios, averaged)."""

    gains: np.ndarray        #: (M, G) physical gains
    cost: np.ndarray         #: (M,) J averaged over plants and scenarios
    per_plant: np.ndarray    #: (M, K) J per plant (averaged over scenarios)
    parts: dict[str, np.ndarray]  #: each (M, K): tracking_mm, sync_mm, ...
    failed: np.ndarray       #: (M, K) True where a rollout diverged in any scenario
    plants: list[PlantParams]
    #: the solver the runs took: the one asked for, or (a stiff plant among the K) its
    #: refinement, the finest step any plant needs, for all of them
    solver: Solver | None = None

    @property
    def best(self) -> int:
        """Index of the lowest cost."""
        return int(np.argmin(self.cost))


def evaluate(
    controller: str,
    gains: np.ndarray | Sequence[float] | GainSet,
    *,
    scenario: ScenarioLike | Sequence[ScenarioLike] = "paper-heave",
    plant: str | Path | PlantParams = "paper-rig",
    n_plants: int = 0,
    randomization: DomainRandomization | None = None,
    seed: int = 0,
    layout: str = "shared",
    normalized: bool = False,
    options: Options | None = None,
    weights: CostWeights | None = None,
    solver: Solver | None = None,
    initial: InitialState | None = None,
    threads: int | None = None,
) -> Evaluation:
    """Evaluate gain vectors (M, G) -- or one (G,) -- of ``controller`` in ``layout``.

    ``normalized`` True reads the gains as the [-1, 1] vectors of
    :meth:`GainLayout.to_normalized`. ``n_plants`` = 0 evaluates the nominal plant only;
    K > 0 draws K plants around it from ``seed`` (:mod:`pneuma_gym.randomization`).
    ``threads`` numba worker threads for the call (default: all cores). The K plants share
    one physics step: ``solver``'s, or the finest one of them needs
    (:func:`~pneuma_gym.plant.integrator.solver_for`; ``Evaluation.solver``).
    """
    gain_layout = layout_for(controller, layout)
    if isinstance(gains, GainSet):
        gain_layout = gains.gain_layout
        gain_values = np.array([gains.values])
    else:
        gain_values = np.atleast_2d(np.asarray(gains, dtype=float))
        gain_values = (gain_layout.from_normalized(gain_values) if normalized
                       else gain_layout.check(gain_values))
    solver = solver or Solver()
    weights = weights or CostWeights()
    base = resolve(plant)
    plants = randomized_plants(base, n_plants, seed, randomization)
    scenario_list = (list(scenario) if isinstance(scenario, (list, tuple)) else [scenario])
    if not scenario_list:
        raise ParameterError("evaluate needs at least one scenario")
    m, k = gain_values.shape[0], len(plants)
    packed = [pack_for(p, solver) for p in plants]
    solver = solver_for(packed, solver)
    plant_batch = PlantBatch(*(np.ascontiguousarray(np.tile(a, (m,) + (1,) * (a.ndim - 1)))
                               for a in stack_packed(packed)))
    seeds = np.tile(platform_seeds(seed, k), m)
    configs = np.repeat(pack_controllers(gain_layout, gain_values, options,
                                         solver.control_period), k, axis=0)
    total = np.zeros((m, k))
    parts = {p: np.zeros((m, k)) for p in PARTS}
    failed = np.zeros((m, k), dtype=bool)
    # the start state of each plant (a root search per cylinder), the same for every gain
    # vector and scenario: computed once, copied into each job's row
    starts = [initial_state(p, initial) for p in packed]
    y0 = np.tile(np.stack([y for y, _ in starts]), (m, 1))
    mode0 = np.tile(np.stack([mode for _, mode in starts]), (m, 1))
    with numba_threads(threads):
        for sc in scenario_list:
            demand = sample_demand(scenarios.resolve(sc), base, solver, options)
            legs = kernel_array(demand.legs)  # one compiled signature for every caller
            states = new_loop_state(y0.copy(), mode0.copy())
            fail_codes = np.full(m * k, -1, dtype=np.int64)
            closed_loop_batch(legs, np.zeros_like(legs), configs, plant_batch,
                              solver.stepping, states, seeds, fail_codes)
            for j in range(m * k):
                c = cost_from_sums(states.cost_sums[j], demand.duration_s, demand.n_ticks,
                                   fail_codes[j] >= 0, weights)
                a, b = divmod(j, k)
                total[a, b] += c.total / len(scenario_list)
                for p in PARTS:
                    parts[p][a, b] += getattr(c, p) / len(scenario_list)
                failed[a, b] |= c.failed
    return Evaluation(gains=gain_values, cost=total.mean(axis=1), per_plant=total,
                      parts=parts, failed=failed, plants=plants, solver=solver)


__all__ = ["Evaluation", "evaluate"]
