"""A "mystery" rig for the README's worked example of ``pneuma-tune fit``.

    python examples/mystery_rig.py logs runs/mystery     # two logs, as a rig records them
    python examples/mystery_rig.py check runs/mystery    # both tuned gains on the mystery

``logs`` runs the hand-tuned cooperative controller on a plant that differs from
``paper-rig`` in friction, valve offsets, valve size and damping, and writes what a rig
would log (sensor readings, commands, pressures, demand): ``rig.csv`` (random-smooth, to
fit on) and ``rig_check.csv`` (roll-heave, to validate on). The plant itself stays in
this file, as a real rig's parameters stay in the rig.

``check`` runs the gains of ``tuned-on-fitted/`` and ``tuned-on-paper-rig/`` (two
``pneuma-tune run`` folders) on the mystery plant and prints their costs (the mean over 5
sensor-noise seeds).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pneuma_gym
from pneuma_gym.params import PlantParams, preset


def mystery_plant() -> PlantParams:
    """The hidden plant: paper-rig with another rig's friction, offsets, valve and damping."""
    return preset("paper-rig").replace(
        valve={"effective_area": 2.3e-6}, friction={"viscous": 240.0},
        branches=[{"friction_scale": 1.5, "null_offset": 0.03},
                  {"friction_scale": 1.1, "null_offset": -0.025},
                  {"friction_scale": 0.6, "null_offset": 0.015}])


def write_logs(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, scenario, seed in (("rig", "random-smooth", 1), ("rig_check", "roll-heave", 2)):
        ro = pneuma_gym.simulate("cooperative", scenario=scenario, plant=mystery_plant(),
                                 seed=seed)
        ro.save_csv(folder / f"{name}.csv", measured=True)
        print(f"wrote {folder / f'{name}.csv'} ({ro.t[-1]:.0f} s of {scenario})")


def check(folder: Path, scenario: str = "paper-heave", seeds: int = 5) -> None:
    print(f"on the mystery plant, {scenario}, mean over sensor seeds 0..{seeds - 1}:")
    print(f"{'gains':32} {'J':>8} {'tracking_mm':>12} {'sync_mm':>9}")
    for label in ("tuned-on-fitted", "tuned-on-paper-rig"):
        path = folder / label / "best_gains.json"
        if not path.is_file():
            sys.exit(f"{path} is missing: run the README's pneuma-tune run step first")
        costs = [pneuma_gym.simulate("cooperative", path, scenario=scenario,
                                     plant=mystery_plant(), seed=s).cost
                 for s in range(seeds)]
        mean = {k: sum(getattr(c, k) for c in costs) / seeds
                for k in ("total", "tracking_mm", "sync_mm")}
        print(f"{label:32} {mean['total']:8.4f} {mean['tracking_mm']:12.4f} "
              f"{mean['sync_mm']:9.4f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("command", choices=("logs", "check"))
    parser.add_argument("folder", type=Path)
    args = parser.parse_args(argv)
    if args.command == "logs":
        write_logs(args.folder)
    else:
        check(args.folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
