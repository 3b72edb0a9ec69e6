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

import numba
import numpy as np

from pneuma_gym import scenarios as S
from pneuma_gym.controllers.config import Options, check_demand, pack_controller
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.cost import N_ACC, CostWeights, cost_from_sums
from pneuma_gym.errors import ParameterError
from pneuma_gym.params import PlantParams, resolve
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.openloop import platform_seeds, stack_packed
from pneuma_gym.plant.pack import pack
from pneuma_gym.plant.state import InitialState, initial_state
from pneuma_gym.randomization import DomainRandomization, randomized_plants
from pneuma_gym.rollout_kernel import closed_loop_batch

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

    @property
    def best(self) -> int:
        """Index of the lowest cost."""
        return int(np.argmin(self.cost))


def evaluate(
    controller: str,
    gains: np.ndarray | Sequence[float] | GainSet,
    *,
    scenario: str | Path | S.Scenario | Sequence[str | Path | S.Scenario] = "paper-heave",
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
    """
    gl = layout_for(controller, layout)
    if isinstance(gains, GainSet):
        gl = gains.gain_layout
        g = np.array([gains.values])
    else:
        g = np.atleast_2d(np.asarray(gains, dtype=float))
        g = gl.from_normalized(g) if normalized else gl.check(g)
    solver = solver or Solver()
    weights = weights or CostWeights()
    base = resolve(plant)
    plants = randomized_plants(base, n_plants, seed, randomization)
    scen_list = (list(scenario) if isinstance(scenario, (list, tuple)) else [scenario])
    if not scen_list:
        raise ParameterError("evaluate needs at least one scenario")
    m, k = g.shape[0], len(plants)
    packed = [pack(p, solver.control_period) for p in plants]
    cp, gp, mass, coupled = (np.ascontiguousarray(np.tile(a, (m,) + (1,) * (a.ndim - 1)))
                             for a in stack_packed(packed))
    seeds = np.tile(platform_seeds(seed, k), m)
    cfg = np.stack([pack_controller(GainSet(gl.controller, gl.layout, tuple(row)), options,
                                    solver.control_period) for row in g])
    cfg = np.repeat(cfg, k, axis=0)
    total = np.zeros((m, k))
    parts = {p: np.zeros((m, k)) for p in PARTS}
    failed = np.zeros((m, k), dtype=bool)
    old = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        for sc in scen_list:
            scen = S.resolve(sc)
            dem = scen.sample(solver.control_period, radius=base.geometry.radius,
                              stroke_limit_m=base.cylinder.half_stroke)
            demand = np.ascontiguousarray(dem.legs)
            check_demand(options, demand, solver.control_period)
            y = np.empty((m * k, len(initial_state(packed[0], initial)[0])))
            mode = np.empty((m * k, 3), dtype=np.int64)
            for j in range(m * k):
                y[j], mode[j] = initial_state(packed[j % k], initial)
            acc = np.zeros((m * k, N_ACC))
            impact = np.zeros((m * k, 3))
            fail = np.full(m * k, -1, dtype=np.int64)
            closed_loop_batch(demand, np.zeros_like(demand), cfg, cp, gp, mass, coupled, y,
                              mode, seeds, solver.physics_dt, solver.substeps,
                              solver.method_id, solver.max_rate_dt, acc, impact, fail)
            for j in range(m * k):
                c = cost_from_sums(acc[j], dem.duration_s, demand.shape[0], fail[j] >= 0,
                                   weights)
                a, b = divmod(j, k)
                total[a, b] += c.total / len(scen_list)
                for p in PARTS:
                    parts[p][a, b] += getattr(c, p) / len(scen_list)
                failed[a, b] |= c.failed
    finally:
        numba.set_num_threads(old)
    return Evaluation(gains=g, cost=total.mean(axis=1), per_plant=total, parts=parts,
                      failed=failed, plants=plants)


__all__ = ["Evaluation", "evaluate"]
