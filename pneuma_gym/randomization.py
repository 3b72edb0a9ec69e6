"""Domain randomisation: plants drawn around a nominal one, for robust tuning and RL.

Each draw perturbs, independently per branch where it makes sense: Coulomb/static and
viscous friction scales, valve null offsets, dead volumes, payloads; and, for the whole
platform, the supply pressure and the position-sensor noise. Draws come from a numpy
Generator, so a seed gives the same plants on every machine.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from pneuma_gym.errors import ParameterError
from pneuma_gym.params import PlantParams

Range = tuple[float, float]


@dataclass(frozen=True)
class DomainRandomization:
    """Uniform ranges (lo, hi) of the randomised quantities; (x, x) fixes one.

    ``friction_scale``, ``viscous_scale``, ``dead_volume_scale`` multiply the nominal
    branch values; ``null_offset`` (fraction of spool travel) and ``payload`` (kg) are added
    per branch; ``supply_pressure`` (Pa abs) replaces the nominal one;
    ``position_noise_scale`` multiplies the sensor noise.
    """

    friction_scale: Range = (0.7, 1.3)
    viscous_scale: Range = (0.7, 1.3)
    null_offset: Range = (-0.02, 0.02)
    dead_volume_scale: Range = (0.8, 1.25)
    payload: Range = (0.0, 0.5)
    supply_pressure: Range = (6.5e5, 7.5e5)
    position_noise_scale: Range = (0.5, 2.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            lo, hi = getattr(self, f.name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ParameterError(
                    f"DomainRandomization.{f.name} = ({lo}, {hi}) must be a finite range "
                    "with lo <= hi"
                )

    def sample(self, base: PlantParams, rng: np.random.Generator) -> PlantParams:
        """One plant drawn around ``base``."""
        def u(r: Range, size: int | None = None) -> np.ndarray:
            return rng.uniform(r[0], r[1], size)

        fs, vs, off = u(self.friction_scale, 3), u(self.viscous_scale, 3), u(self.null_offset, 3)
        dv, pl = u(self.dead_volume_scale, 3), u(self.payload, 3)
        branches = [
            dataclasses.replace(
                b, friction_scale=b.friction_scale * fs[i],
                viscous_scale=b.viscous_scale * vs[i], null_offset=b.null_offset + off[i],
                dead_volume_scale=b.dead_volume_scale * dv[i], payload=b.payload + pl[i])
            for i, b in enumerate(base.branches)
        ]
        return dataclasses.replace(
            base,
            branches=tuple(branches),
            supply=dataclasses.replace(base.supply, pressure=float(u(self.supply_pressure))),
            sensors=dataclasses.replace(
                base.sensors,
                position_noise=base.sensors.position_noise * float(
                    u(self.position_noise_scale))),
        )


def randomized_plants(base: PlantParams, n: int, seed: int,
                      randomization: DomainRandomization | None = None) -> list[PlantParams]:
    """``n`` plants drawn around ``base`` from ``seed`` (n = 0 gives ``[base]``)."""
    if n < 0:
        raise ParameterError(f"number of randomised plants = {n} must be >= 0")
    if n == 0:
        return [base]
    rng = np.random.default_rng(seed)
    randomization = randomization or DomainRandomization()
    return [randomization.sample(base, rng) for _ in range(n)]
