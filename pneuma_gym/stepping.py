"""The closed loop one control tick at a time, from Python: the plant and the controllers
of the compiled loop, for loops that run outside it (a rig's control program, a policy
called between ticks).

:class:`PlantStepper` is one simulated platform: :meth:`~PlantStepper.read_positions`
gives its position sensors at the current tick, :meth:`~PlantStepper.advance` holds valve
commands for one control tick, scoring it as the compiled loop does. Each call runs the
kernels of :mod:`pneuma_gym.rollout_kernel` (the sensor model, the cost sums, the plant's
tick), in the same order, so a Python loop that reads, decides and advances tick by tick
reproduces the compiled closed loop bit for bit. :class:`BaseController` is the compiled
PID or cooperative controller, one tick per call, with its own memory; it needs no
simulator (a rig can run it).

What runs where: the physics, the sensor model, the cost sums and the controller's update
are the compiled (numba) kernels the envs run; the loop around them -- when to read,
decide, command -- is the caller's Python.

>>> import numpy as np
>>> from pneuma_gym.params import preset
>>> from pneuma_gym.plant.pack import pack
>>> from pneuma_gym.plant.integrator import Solver
>>> plant = PlantStepper(pack(preset("paper-rig")), noise_seed=1, solver=Solver())
>>> controller = BaseController("cooperative")
>>> demand = np.full(3, 0.01)
>>> for _ in range(100):
...     u = controller.step(demand, plant.read_positions())
...     status = plant.advance(u, demand)
>>> plant.tick, status, bool(plant.positions[0] > 0)
(100, 0, True)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from pneuma_gym import kernel_cache  # noqa: F401  (drops stale numba caches first)
from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.controllers.config import Options, pack_controllers
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import layout_for
from pneuma_gym.cost import N_ACC, CostBreakdown, CostWeights, accumulate, cost_from_sums
from pneuma_gym.kernel_cache import kernel_array
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import Solver, advance_tick, make_workspace, solver_for
from pneuma_gym.plant.pack import PackedPlant
from pneuma_gym.plant.sensors import measure
from pneuma_gym.plant.state import initial_state
from pneuma_gym.rollout_kernel import _at_stop

_X = np.array([c * plant_layout.N_CYL_STATE + plant_layout.S_X for c in range(3)])
_V = _X - plant_layout.S_X + plant_layout.S_V
_P_CAP = _X - plant_layout.S_X + plant_layout.S_P_CAP
_P_ROD = _X - plant_layout.S_X + plant_layout.S_P_ROD


@njit(cache=True, error_model="numpy")
def _read(y, tick, seed, glob, meas_x, meas_p) -> None:
    """The sensors at ``tick`` into ``meas_x`` (positions only, as the compiled loop)."""
    measure(y, tick, seed, glob, meas_x, meas_p, False)


@njit(cache=True, error_model="numpy")
def _tick(y, mode, u, u_prev, demand, cost_sums, impact, x, cyl, glob, mass, coupled,
          physics_dt, substeps, method, max_rate_dt, dt, stages, small, work,
          spool_cache) -> int:
    """One tick of the compiled loop after the controller: saturate ``u``, score the tick
    (demand, true positions, commands), advance the plant, remember ``u``."""
    for c in range(3):
        u[c] = min(1.0, max(-1.0, u[c]))
        x[c] = y[c * plant_layout.N_CYL_STATE + plant_layout.S_X]
    accumulate(cost_sums, demand, x, u, u_prev, _at_stop(mode), dt)
    status = advance_tick(y, mode, u, cyl, glob, mass, coupled, physics_dt, substeps, method,
                          max_rate_dt, stages, small, work, impact, spool_cache)
    for c in range(3):
        u_prev[c] = u[c]
    return status


class PlantStepper:
    """One simulated platform, one control tick per :meth:`advance`.

    Parameters
    ----------
    packed : PackedPlant
        The plant (:func:`~pneuma_gym.plant.pack.pack`; an env's episode has it as
        ``episode.packed``).
    noise_seed : int
        uint64 seed of the sensor noise (an env's ``episode.noise_seed``).
    solver : Solver
        Control period and integrator settings. A plant too stiff for its physics step
        gets a finer one, as every run does (:func:`~pneuma_gym.plant.integrator.solver_for`;
        an env's ``episode.solver`` already is); ``self.solver`` is the one taken.

    The platform starts as the envs' episodes do: at rest, pressurised, at mid-stroke.

    Attributes
    ----------
    tick : int
        Control ticks done.
    cost_sums : ndarray, shape (N_ACC,)
        The running cost sums of the ticks done (:mod:`pneuma_gym.cost`).
    status : int
        0 (``layout.STATUS_OK``), or the status of the tick at which the state left its
        bounds (the platform then refuses to advance).
    """

    def __init__(self, packed: PackedPlant, noise_seed: int, solver: Solver) -> None:
        self.packed = PackedPlant(*packed)
        self.noise_seed = np.uint64(noise_seed)
        self.solver = solver_for(self.packed, solver)
        self._stepping = tuple(self.solver.stepping)
        self._dt = float(self.solver.control_period)
        self.y, self.mode = initial_state(self.packed)
        self.cost_sums = np.zeros(N_ACC)
        self.impact = np.zeros(3)
        self.tick = 0
        self.status = plant_layout.STATUS_OK
        self._u = np.zeros(3)
        self._u_prev = np.zeros(3)
        self._x = np.zeros(3)
        self._meas_x = np.zeros(3)
        self._meas_p = np.zeros(3)
        self._workspace = make_workspace()

    @property
    def control_period(self) -> float:
        """s."""
        return self._dt

    @property
    def positions(self) -> np.ndarray:
        """(3,) true piston positions, m (a copy)."""
        return self.y[_X].copy()

    @property
    def velocities(self) -> np.ndarray:
        """(3,) true piston velocities, m/s."""
        return self.y[_V].copy()

    @property
    def cap_pressures(self) -> np.ndarray:
        """(3,) cap-chamber pressures, Pa (absolute)."""
        return self.y[_P_CAP].copy()

    @property
    def rod_pressures(self) -> np.ndarray:
        """(3,) rod-chamber pressures, Pa (absolute)."""
        return self.y[_P_ROD].copy()

    @property
    def atmospheric_pressure(self) -> float:
        """Pa (absolute)."""
        return float(self.packed.glob[plant_layout.G_P_ATM])

    @property
    def supply_pressure(self) -> float:
        """The supply (regulator set) pressure, Pa (absolute)."""
        return float(self.packed.glob[plant_layout.G_P_SUPPLY])

    @property
    def failed(self) -> bool:
        """True once the state has left its bounds."""
        return self.status != plant_layout.STATUS_OK

    def read_positions(self) -> np.ndarray:
        """(3,) position-sensor readings at the current tick, m: the true positions with
        the plant's sensor noise and resolution, sampled at the sensor's rate and held
        in between (what the built-in controllers read)."""
        _read(self.y, self.tick, self.noise_seed, self.packed.glob, self._meas_x, self._meas_p)
        return self._meas_x.copy()

    def advance(self, u: Sequence[float] | np.ndarray, demand: Sequence[float] | np.ndarray
                ) -> int:
        """Hold valve commands for one control tick.

        Parameters
        ----------
        u : array_like, shape (3,)
            Valve commands, saturated to [-1, 1].
        demand : array_like, shape (3,)
            Leg demands of this tick, m (for the cost sums only).

        Returns
        -------
        int
            0, or the failure status (``layout.STATUS_*``) of this tick.

        Raises
        ------
        RuntimeError
            The platform failed at an earlier tick.
        """
        if self.failed:
            raise RuntimeError("the platform has failed; make a new PlantStepper")
        self._u[:] = u
        r = kernel_array(demand)  # a read-only demand row would compile _tick again
        cyl, glob, mass, coupled = self.packed
        stages, small, work, spool_cache = self._workspace
        physics_dt, substeps, method, max_rate_dt = self._stepping
        self.status = _tick(self.y, self.mode, self._u, self._u_prev, r, self.cost_sums,
                            self.impact, self._x, cyl, glob, mass, bool(coupled), physics_dt,
                            substeps, method, max_rate_dt, self._dt, stages, small, work,
                            spool_cache)
        self.tick += 1
        return int(self.status)

    def cost(self, n_ticks: int, weights: CostWeights | None = None) -> CostBreakdown:
        """J of the ticks done, for a run of nominal length ``n_ticks`` ticks, as the
        compiled loop scores it (:func:`~pneuma_gym.cost.cost_from_sums`)."""
        return cost_from_sums(self.cost_sums, n_ticks * self._dt, n_ticks, self.failed,
                              weights or CostWeights())


class BaseController:
    """The compiled PID or cooperative controller (shared gain layout), one control tick
    per :meth:`step`, keeping its own memory (integrators, filters).

    Parameters
    ----------
    controller : {"cooperative", "pid"}
    gains : sequence of float or None
        Physical gains in the order of ``layout_for(controller).names`` (e.g. the
        ``gains`` of a ``best_gains.json``); None for the hand-tuned ones.
    options : PIDOptions, CooperativeOptions or None
        None for the controller's defaults.
    control_period : float
        s.

    Raises
    ------
    ParameterError
        Gains of the wrong length, negative or not finite; options of the other
        controller.
    """

    def __init__(self, controller: str, gains: Sequence[float] | np.ndarray | None = None,
                 options: Options | None = None, control_period: float = 1e-3) -> None:
        layout = layout_for(controller, "shared")
        values = hand_tuned(controller).values if gains is None else gains
        self.controller = controller
        self.gains = np.asarray(values, dtype=float)
        self.cfg = pack_controllers(layout, self.gains[None], options, control_period)[0]
        self.state = np.zeros(controller_kernel.N_CS)
        self._u = np.zeros(3)

    def reset(self) -> None:
        """Forget the controller's memory (a new run)."""
        self.state[:] = 0.0

    def step(self, demand: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """Commands (3,) in [-1, 1] for leg demands (3,) m and measured positions (3,) m."""
        self._u[:] = 0.0
        controller_kernel.controller_step(self.cfg, self.state,
                                          np.ascontiguousarray(demand, dtype=float),
                                          np.ascontiguousarray(measured, dtype=float),
                                          self._u)
        return self._u.copy()


__all__ = ["BaseController", "PlantStepper"]
