"""Tuning efficiency. Run with ``python benchmarks/bench_tune.py`` (part of ``make bench``;
several minutes). Prints, as its last lines::

    evals_to_5pct=<evaluations cmaes needs to come within 5 % of the best cost found with a
                   10x larger budget, paper-heave, cooperative, shared; median over 5 seeds>
    tune_wall_s=<median wall seconds of one budget-sized run>

Default solver, nominal paper-rig plant, batch 16, warm start from the hand-tuned gains.
"""

from __future__ import annotations

import sys
import tempfile
import time

import numpy as np

from tuning.config import TuneConfig
from tuning.run import tune

BUDGET = 300
SEEDS = (0, 1, 2, 3, 4)


def run(seed: int, budget: int, out: str) -> tuple[np.ndarray, float]:
    cfg = TuneConfig(controller="cooperative", optimizer="cmaes", budget=budget, batch=16,
                     seed=seed, out=out, progress=False)
    t0 = time.perf_counter()
    res = tune(cfg)
    return np.array([r.cost for r in res.history]), time.perf_counter() - t0


def main(budget: int = BUDGET) -> None:
    needed, walls = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in SEEDS:
            long_costs, _ = run(seed, 10 * budget, f"{tmp}/long{seed}")
            target = 1.05 * long_costs.min()
            short_costs, wall = run(seed, budget, f"{tmp}/short{seed}")
            best = np.minimum.accumulate(short_costs)
            hit = np.nonzero(best <= target)[0]
            n = int(hit[0]) + 1 if hit.size else -1
            needed.append(n if n > 0 else 10 * budget)
            walls.append(wall)
            print(f"seed {seed}: best of {10 * budget} = {long_costs.min():.4f}, "
                  f"best of {budget} = {short_costs.min():.4f}, within 5 % after "
                  f"{n if n > 0 else 'not reached in ' + str(budget)} evaluations, "
                  f"{wall:.1f} s", flush=True)
    print(f"evals_to_5pct={int(np.median(needed))}")
    print(f"tune_wall_s={np.median(walls):.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else BUDGET)
