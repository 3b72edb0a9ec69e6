"""What every closed-loop run starts from: the plant packed and the scenario sampled.

:func:`prepare_run` resolves a plant and a scenario, packs the plant for the kernels and
samples the demand on the control grid (checked against the plant's stroke and the
controller options) -- once, the same way for ``simulate``, ``evaluate`` and the
environments. Callers that keep a scenario and vary the plant (randomised episodes, the
plants of an evaluation) use its two halves: :func:`sample_demand` per scenario and
:func:`pneuma_gym.plant.pack.pack` per plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import Options, check_demand
from pneuma_gym.params import PlantParams, resolve
from pneuma_gym.plant.integrator import Solver, pack_with_solver
from pneuma_gym.plant.pack import PackedPlant

ScenarioLike = str | Path | scenarios.Scenario
PlantLike = str | Path | PlantParams


@dataclass(frozen=True, eq=False)
class SampledDemand:
    """A scenario's demand on the control grid, as the kernels take it.

    ``legs`` (N, 3) C-contiguous leg demands from mid-stroke in m, ``pose`` (N, 3) pose
    demands (alpha rad, beta rad, h m), ``duration_s`` the time they span (N control
    periods), ``scenario`` the scenario's name.
    """

    legs: np.ndarray
    pose: np.ndarray
    duration_s: float
    scenario: str

    @property
    def n_ticks(self) -> int:
        """N, the control ticks of the demand."""
        return int(self.legs.shape[0])


@dataclass(frozen=True, eq=False)
class RunInputs:
    """A resolved plant, packed, and a resolved scenario, sampled for it; ``solver`` the
    solver the run takes (the one asked for, or its refinement for a stiff plant:
    :func:`~pneuma_gym.plant.integrator.solver_for`)."""

    params: PlantParams
    packed: PackedPlant
    scenario: scenarios.Scenario
    demand: SampledDemand
    solver: Solver


def sample_demand(scenario: scenarios.Scenario, params: PlantParams, solver: Solver,
                  options: Options | None = None) -> SampledDemand:
    """Sample ``scenario`` for the geometry and stroke of ``params`` at the control period
    of ``solver`` and check it against the controller ``options``.

    Parameters
    ----------
    scenario
        A resolved scenario (:func:`pneuma_gym.scenarios.resolve`).
    params
        The plant whose radius (m) and half-stroke (m) the demand is sampled for.
    solver
        Its ``control_period`` (s) is the sample interval.
    options
        Controller options (None: the defaults); see
        :func:`~pneuma_gym.controllers.config.check_demand`.

    Returns
    -------
    SampledDemand

    Raises
    ------
    ScenarioError
        A demand beyond the stroke or not finite.
    ParameterError
        A demand the controller options cannot run.
    """
    dem = scenario.sample(solver.control_period, radius=params.geometry.radius,
                          stroke_limit_m=params.cylinder.half_stroke)
    legs = np.ascontiguousarray(dem.legs)
    check_demand(options, legs, solver.control_period)
    return SampledDemand(legs=legs, pose=dem.pose, duration_s=dem.duration_s,
                         scenario=scenario.name)


def prepare_run(plant: PlantLike, scenario: ScenarioLike, solver: Solver | None = None,
                options: Options | None = None) -> RunInputs:
    """Resolve ``plant`` and ``scenario``, pack the plant, choose its step and sample the
    demand.

    Parameters
    ----------
    plant
        Preset name, TOML path or :class:`~pneuma_gym.params.PlantParams`.
    scenario
        Registry name, ``.toml``/``.csv`` path or :class:`~pneuma_gym.scenarios.Scenario`.
    solver
        Control period and stepping (default :class:`Solver`()); a stiff plant may take a
        finer physics step (``RunInputs.solver``, with a
        :class:`~pneuma_gym.errors.StepRefinedWarning`).
    options
        Controller options the demand is checked against (None: the defaults).

    Returns
    -------
    RunInputs

    Raises
    ------
    ParameterError, ScenarioError
        An unknown or invalid plant or scenario, a demand that cannot be run, or a plant
        too stiff for a ``Solver(adaptive=False)``.
    """
    solver = solver or Solver()
    params = resolve(plant)
    packed, run_solver = pack_with_solver(params, solver)
    scen = scenarios.resolve(scenario)
    return RunInputs(params=params, packed=packed, scenario=scen,
                     demand=sample_demand(scen, params, solver, options), solver=run_solver)


__all__ = ["RunInputs", "SampledDemand", "prepare_run", "sample_demand"]
