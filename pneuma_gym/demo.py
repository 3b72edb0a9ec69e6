"""A 2 s open-loop demo of the paper rig (``python -m pneuma_gym.demo``), printed and plotted.

(``make demo`` is the paper comparison, ``pneuma-tune compare``; this is the quick look at
the plant alone.)

Runs 2 s of the ``paper-rig`` preset with valve steps, prints the response at a few
instants and writes ``runs/demo/open_loop.png`` (positions and chamber pressures).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pneuma_gym.plant import simulate_open_loop


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pneuma_gym.demo", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("runs/demo"),
                        help="folder for the figure (default: runs/demo)")
    args = parser.parse_args(argv)

    n = 2000  # 2 s at 1 kHz
    u = np.zeros((n, 3))
    u[100:900] = [0.25, 0.20, 0.30]    # extend, each branch at its own opening
    u[900:1700] = [-0.25, -0.20, -0.30]  # retract
    t0 = time.perf_counter()
    traj = simulate_open_loop(u, "paper-rig", seed=0)
    wall = time.perf_counter() - t0
    print(f"simulated {n / 1000:.1f} s of the paper rig open loop in {wall:.2f} s wall "
          "(first run includes compilation)")
    print(f"{'t [s]':>6} {'u1':>6} {'x1 [mm]':>8} {'x2 [mm]':>8} {'x3 [mm]':>8} "
          f"{'p_cap1 [bar]':>12} {'p_rod1 [bar]':>12}")
    for k in (0, 200, 400, 800, 1000, 1200, 1600, 1999):
        print(f"{traj.t[k]:6.2f} {traj.command[k, 0]:6.2f} "
              + " ".join(f"{1e3 * x:8.2f}" for x in traj.x[k])
              + f" {traj.p_cap[k, 0] / 1e5:12.3f} {traj.p_rod[k, 0] / 1e5:12.3f}")
    print("the branches differ (paper-rig friction, null offsets, dead volumes): "
          f"spread of x at t = 0.8 s is {1e3 * np.ptp(traj.x[800]):.2f} mm")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for c in range(3):
        ax1.plot(traj.t, 1e3 * traj.x[:, c], label=f"cylinder {c + 1}")
        ax2.plot(traj.t, traj.p_cap[:, c] / 1e5, label=f"p_cap {c + 1}")
    ax1.set_ylabel("position [mm]")
    ax1.legend()
    ax2.set_ylabel("cap pressure [bar abs]")
    ax2.set_xlabel("time [s]")
    fig.suptitle("paper-rig, open loop: valve steps +0.2..0.3 then -0.2..-0.3")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "open_loop.png"
    fig.savefig(path, dpi=100)
    print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
