"""Wall time of ``pneuma-tune fit``: 8 parameters (the default set) fitted to one 20 s
three-cylinder log on all cores, kernels already compiled. Part of ``make bench``; prints
the recovery beside the time and, as its last line::

    fit_s=<seconds>

The log: the cooperative controller on the README's "mystery" plant
(``examples/mystery_rig.py``) over the 20 s ``random-smooth`` scenario, logged at 1 kHz
with the sensor noise on. The fit uses the defaults of ``pneuma-tune fit`` (open loop,
0.1 s restarts, CMA-ES over 1500 replays, then least_squares, then the intervals).

Run it on a quiet machine: a second job halves the replays per second.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import pneuma_gym
from pneuma_gym.fitting.logs import log_from_arrays
from tuning.fit import fit

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from mystery_rig import mystery_plant

TRUTH = {"branches[0].friction_scale": 1.5, "branches[1].friction_scale": 1.1,
         "branches[2].friction_scale": 0.6, "branches[0].null_offset": 0.03,
         "branches[1].null_offset": -0.025, "branches[2].null_offset": 0.015,
         "valve.effective_area": 2.3e-6, "friction.viscous": 240.0}


def main() -> None:
    ro = pneuma_gym.simulate("cooperative", scenario="random-smooth", plant=mystery_plant(),
                             seed=1)
    log = log_from_arrays(ro.t, ro.x_meas, u=ro.command, name="rig")
    fit([log], budget=24, batch=24, polish=False)  # compile / load the kernels
    t0 = time.perf_counter()
    res = fit([log])
    wall = time.perf_counter() - t0
    conf = res.confidence
    worst = max(abs(v - TRUTH[n]) / abs(TRUTH[n]) for n, v in res.values.items())
    inside = sum(lo <= TRUTH[n] <= hi for n, lo, hi in zip(conf.names, conf.low, conf.high,
                                                           strict=True))
    rms = res.fits[0].rms_fitted["x_um"]
    print(f"fit of {len(conf.names)} parameters to a {ro.t[-1]:.0f} s log: "
          f"{res.n_evaluations} replays, cost {res.start_cost:.4g} -> {res.cost:.4g}, "
          f"RMS {rms:.1f} um ({rms / (res.position_sigma * 1e6):.2f} x noise), worst error "
          f"{100 * worst:.2f} %, truth inside {inside}/{len(conf.names)} intervals, "
          f"identifiable {int(np.sum(conf.identifiable))}/{len(conf.names)}")
    print(f"fit_s={wall:.1f}")


if __name__ == "__main__":
    main()
