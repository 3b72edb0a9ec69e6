"""Where episodes come from: the scenario and plant of each episode, packed for the kernel.

An :class:`EpisodeSource` resolves the scenarios and the base plant once. At a reset it
either draws an episode from the env's generator (:meth:`EpisodeSource.draw`) or builds
the one an :class:`EpisodeCase` names (:meth:`EpisodeSource.from_case`) -- the hook for a
fixed list of cases, passed as ``reset(options={"case": case})``. With a benchmark suite
the draws are the suite's cases, or, for a procedural suite (``"train-proc-v0"``), a new
case per reset: the draw of an index the reset generator draws.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pneuma_gym import scenarios
from pneuma_gym.controllers.config import Options
from pneuma_gym.envs.config import ScenarioLike
from pneuma_gym.params import PlantParams, resolve
from pneuma_gym.plant.integrator import Solver, pack_for, solver_for
from pneuma_gym.plant.pack import PackedPlant
from pneuma_gym.plant.sensors import platform_seeds
from pneuma_gym.protocol import ProceduralSuite, RealizedCase, resolve_suite
from pneuma_gym.protocol.procedural import DRAW_INDEX_END
from pneuma_gym.randomization import DomainRandomization
from pneuma_gym.run_inputs import SampledDemand, sample_demand

#: noise seeds are drawn from [0, NOISE_SEED_END)
NOISE_SEED_END = 2**63


@dataclass
class Episode:
    """The plant and demand of one episode, packed for the kernel.

    Attributes
    ----------
    params : PlantParams
        The plant of the episode (randomised or nominal).
    packed : PackedPlant
        ``params`` packed for the kernel.
    demand : ndarray, shape (N, 3)
        Leg demands, m, one row per control tick (C-contiguous).
    pose_demand : ndarray, shape (N, 3)
        Pose demands (alpha rad, beta rad, h m).
    scenario : str
        Scenario name.
    noise_seed : numpy.uint64
        Seed of the sensor noise.
    solver : Solver or None
        The solver its plant takes: the env's, or for a stiff plant its refinement
        (:func:`~pneuma_gym.plant.integrator.solver_for`); None: the env's.
    """

    params: PlantParams
    packed: PackedPlant
    demand: np.ndarray
    pose_demand: np.ndarray
    scenario: str
    noise_seed: np.uint64
    solver: Solver | None = None


@dataclass(frozen=True)
class EpisodeCase:
    """One episode named in full, independent of the env's generator.

    Parameters
    ----------
    scenario : str, Path or Scenario
        The demand trajectory (resolved as the env's ``scenario`` argument).
    plant_seed : int or None
        None plays the nominal plant; an int seeds ``numpy.random.default_rng`` for one
        draw of the env's ``randomization`` (which must then be set).
    sensor_seed : int
        Seed of the sensor noise, in [0, 2**63), as ``pneuma_gym.simulate(seed=...)``
        takes it (the kernel's noise seed is derived from it the same way, so the
        episode's sensor noise is that of ``simulate`` with this seed).

    Raises
    ------
    ValueError
        A negative seed or a sensor seed >= 2**63.
    """

    scenario: ScenarioLike
    plant_seed: int | None
    sensor_seed: int

    def __post_init__(self) -> None:
        if self.plant_seed is not None and int(self.plant_seed) < 0:
            raise ValueError(f"plant_seed = {self.plant_seed} must be >= 0 or None")
        if not 0 <= int(self.sensor_seed) < NOISE_SEED_END:
            raise ValueError(f"sensor_seed = {self.sensor_seed} must be in [0, 2**63)")


class EpisodeSource:
    """Draws episodes: one of the scenarios (``random-smooth`` with a seed drawn per
    episode) and the nominal or a randomised plant; or a case of a benchmark suite.

    Parameters
    ----------
    scenario : sequence of (str, Path or Scenario)
        The scenarios an episode draws from (uniformly; no draw for one).
    plant : str, Path or PlantParams
        The base plant.
    randomization : DomainRandomization or None
        Randomises the base plant per episode.
    solver : Solver
    options : PIDOptions, CooperativeOptions or None
        Checked against every sampled demand.
    suite : str or None
        A benchmark suite name (:func:`pneuma_gym.protocol.resolve_suite`): every episode
        is one of its cases, or for a procedural suite a new draw; replaces the scenarios,
        plant and randomisation.

    Raises
    ------
    ScenarioError
        An unknown scenario (with a suggestion), or one that cannot be sampled (shorter
        than a control period, beyond the stroke); checked here for every scenario but
        ``random-smooth``, whose seed is drawn per episode.
    ParameterError
        An unknown plant preset, or a demand the controller options cannot run.
    """

    def __init__(self, scenario: Sequence[ScenarioLike], plant: str | Path | PlantParams,
                 randomization: DomainRandomization | None, solver: Solver,
                 options: Options | None = None, suite: str | None = None) -> None:
        self.scenarios = [scenarios.resolve(s) for s in scenario]
        self.base = resolve(plant)
        self.randomization = randomization
        self.solver = solver
        self.options = options
        self._cache: dict[int, SampledDemand] = {}
        self.suite_cases: tuple[RealizedCase, ...] = ()
        self.procedural: ProceduralSuite | None = None
        if suite is not None:
            resolved = resolve_suite(suite)
            if isinstance(resolved, ProceduralSuite):
                self.procedural = resolved
            else:
                self.suite_cases = tuple(resolved.realize_all())
        self._suite_episodes: dict[int, Episode] = {}
        self._warned = False  # a refined step is said once per env, not per episode
        if suite is None:  # sample the fixed scenarios now: one that cannot run raises here
            for i, scen in enumerate(self.scenarios):
                if scen.name != "random-smooth":
                    self._cache[i] = sample_demand(scen, self.base, self.solver, options)

    def draw(self, rng: np.random.Generator) -> Episode:
        """A new episode from ``rng``.

        Draws, in this order: the scenario index (only with several scenarios), the
        ``random-smooth`` seed (only for that scenario), the plant (only with
        randomisation), the noise seed. With a suite: the case index; with a procedural
        suite: the draw index, in ``0 .. 2**63 - 1``.
        """
        if self.procedural is not None:
            return self.suite_episode(int(rng.integers(0, DRAW_INDEX_END, dtype=np.int64)))
        if self.suite_cases:
            n = len(self.suite_cases)
            return self.suite_episode(int(rng.integers(n)) if n > 1 else 0)
        i = int(rng.integers(len(self.scenarios))) if len(self.scenarios) > 1 else 0
        scen = self.scenarios[i]
        if scen.name == "random-smooth":
            scen = scen.with_overrides(seed=int(rng.integers(0, 1000)))
            demand = sample_demand(scen, self.base, self.solver, self.options)
        else:
            if i not in self._cache:
                self._cache[i] = sample_demand(scen, self.base, self.solver, self.options)
            demand = self._cache[i]
        params = (self.randomization.sample(self.base, rng) if self.randomization
                  else self.base)
        noise_seed = np.uint64(rng.integers(0, NOISE_SEED_END, dtype=np.int64))
        return self._episode(scen.name, demand, params, noise_seed)

    def suite_episode(self, i: int) -> Episode:
        """Case ``i`` of the suite: its scenario, plant and sensor-noise seed exactly as
        :func:`pneuma_gym.protocol.evaluate_suite` runs them (the episode's cost is the
        case's J). For a procedural suite, draw ``i`` (case ``i`` of every fixed sample
        ``"<suite>@N"`` with ``N > i``).

        Raises
        ------
        ValueError
            No suite, or ``i`` outside 0 .. n_cases - 1 (procedural: 0 .. 2**63 - 1).
        """
        if self.procedural is not None:
            if (isinstance(i, bool) or not isinstance(i, (int, np.integer))
                    or not 0 <= i < DRAW_INDEX_END):
                raise ValueError(f"suite_case = {i!r} must be a draw index in "
                                 f"0..2**63-1 of {self.procedural.name!r}")
            case = self.procedural.realize(int(i))
            demand = sample_demand(case.scenario, case.plant, self.solver, self.options)
            return self._episode(case.scenario.name, demand, case.plant,
                                 np.uint64(case.noise_seed))
        n = len(self.suite_cases)
        if not n:
            raise ValueError("reset option 'suite_case' needs an env made with suite=...")
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
            raise ValueError(f"suite_case = {i!r} must be a case index in 0..{n - 1}")
        i = int(i)
        if i not in self._suite_episodes:
            case = self.suite_cases[i]
            demand = sample_demand(case.scenario, case.plant, self.solver, self.options)
            self._suite_episodes[i] = self._episode(case.scenario.name, demand, case.plant,
                                                    np.uint64(case.noise_seed))
        return self._suite_episodes[i]

    def from_case(self, case: EpisodeCase) -> Episode:
        """The episode ``case`` names (no generator involved).

        Raises
        ------
        ValueError
            ``case.plant_seed`` is set but the env has no randomisation.
        """
        scen = scenarios.resolve(case.scenario)
        if case.plant_seed is None:
            params = self.base
        elif self.randomization is None:
            raise ValueError(f"case {case} has a plant_seed, but the env has no "
                             "randomization to draw the plant from")
        else:
            params = self.randomization.sample(
                self.base, np.random.default_rng(int(case.plant_seed)))
        demand = sample_demand(scen, self.base, self.solver, self.options)
        noise_seed = platform_seeds(int(case.sensor_seed), 1)[0]  # as simulate(seed=...)
        return self._episode(scen.name, demand, params, noise_seed)

    def _episode(self, name: str, demand: SampledDemand, params: PlantParams,
                 noise_seed: np.uint64) -> Episode:
        packed = pack_for(params, self.solver)
        solver = solver_for(packed, self.solver, warn=not self._warned)
        self._warned |= solver is not self.solver
        return Episode(params=params, packed=packed,
                       demand=demand.legs, pose_demand=demand.pose,
                       scenario=name, noise_seed=noise_seed, solver=solver)
