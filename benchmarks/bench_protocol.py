"""Wall time of evaluating gain vectors on each benchmark suite.

Run with ``python benchmarks/bench_protocol.py`` (not part of ``make bench``). For every
registered suite, prints the simulated time, the wall time of one hand-tuned gain vector
(cooperative, one core, as one tuner evaluation without a batch), and the wall time per
gain vector of a batch of 16 (all cores, as a tuner evaluates a population), then the
paper-heave reference evaluation (20 s, one core) to compare machines and load::

    <suite> cases=<n> sim_s=<s> one_ms=<ms> batch16_ms_per_vector=<ms>
    paper_heave_ms_single=<ms>
"""

from __future__ import annotations

import os
import sys

import numba
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import best_of

from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.evaluation import evaluate
from pneuma_gym.protocol import evaluate_suite, get_suite, list_suites


def main() -> None:
    """Print the per-suite timings (best of several repeats)."""
    gains = np.array(hand_tuned("cooperative").values)
    batch = np.random.default_rng(0).uniform(-0.5, 0.5, (16, 4))
    evaluate_suite("cooperative", gains, "train-v0-quick")  # compile (or load the cache)
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"cooperative/shared, hand-tuned gains and 16 random ones, {cores} cores")
    for name in list_suites():
        suite = get_suite(name)
        one = best_of(lambda s=suite: evaluate_suite("cooperative", gains, s, threads=1), 3)
        many = best_of(lambda s=suite: evaluate_suite("cooperative", batch, s,
                                                      normalized=True), 2)
        print(f"{name} cases={len(suite)} sim_s={suite.duration_s:g} "
              f"one_ms={one * 1e3:.1f} batch16_ms_per_vector={many / 16 * 1e3:.1f}")
    single = best_of(lambda: evaluate("cooperative", gains, threads=1), 5)
    print(f"paper_heave_ms_single={single * 1e3:.1f}")


if __name__ == "__main__":
    main()
