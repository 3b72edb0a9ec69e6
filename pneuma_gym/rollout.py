"""Closed-loop rollouts: ``pneuma_gym.simulate`` and the :class:`Rollout` record.

>>> import tempfile
>>> import pneuma_gym
>>> ro = pneuma_gym.simulate("cooperative", scenario="paper-heave", plant="paper-rig")
>>> round(ro.cost.total, 3), round(ro.metrics()["h"]["rms"] * 1e3, 2)  # J, RMS h error mm
(2.238, 7.94)
>>> [path.name for path in ro.plot(tempfile.mkdtemp())]  # Figs. 6-9 style figures
['tracking.png', 'pose.png', 'pair_average.png', 'pair_difference.png', 'valves.png']

Conventions (sampling, metrics, cost): ``docs/model.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pneuma_gym import kinematics, metrics, scenarios
from pneuma_gym.controllers.config import Options, pack_controller
from pneuma_gym.controllers.cooperative_errors import cooperative_errors
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.controllers.protocol import Controller
from pneuma_gym.cost import CostBreakdown, CostWeights, accumulate, cost_from_sums
from pneuma_gym.errors import ParameterError
from pneuma_gym.kernel_cache import kernel_array
from pneuma_gym.params import PlantParams, plant_label
from pneuma_gym.plant import layout as plant_layout
from pneuma_gym.plant.integrator import Solver, advance_tick, make_workspace
from pneuma_gym.plant.pack import PackedPlant
from pneuma_gym.plant.sensors import measure, platform_seeds, record
from pneuma_gym.plant.state import InitialState, initial_state
from pneuma_gym.plant.status import (
    NO_FAILURE,
    decode_failure,
    encode_failure,
    failure_time,
    raise_failure,
)
from pneuma_gym.rollout_kernel import N_REC_CL, R_DEMAND, closed_loop, new_loop_state
from pneuma_gym.run_inputs import prepare_run

GainsLike = GainSet | dict[str, float] | Sequence[float] | str | Path | None


def resolve_gains(controller: str, gains: GainsLike, layout: str = "shared") -> GainSet:
    """A :class:`GainSet` from a GainSet, a dict of named gains, a sequence in layout
    order, a JSON path, or None (the documented hand-tuned gains)."""
    if isinstance(gains, GainSet):
        if gains.controller != controller:
            raise ParameterError(
                f"gains are for the {gains.controller!r} controller, not {controller!r}")
        return gains
    if gains is None:
        return hand_tuned(controller).with_layout(layout)
    if isinstance(gains, (str, Path)):
        return resolve_gains(controller, GainSet.load(gains), layout)
    if isinstance(gains, dict):
        return GainSet.from_dict(controller, layout, gains)
    return GainSet(controller, layout, tuple(float(g) for g in gains))


@dataclass(frozen=True)
class Rollout:
    """Record of one closed-loop run (arrays (n, 3) unless noted; n = recorded samples).

    Sample k is taken at the start of control tick k * record_every: the state before the
    command of that tick acts, the demand and the command of that tick.
    """

    t: np.ndarray                 #: (n,) s
    demand: np.ndarray            #: leg demands from mid-stroke, m
    pose_demand: np.ndarray       #: (alpha rad, beta rad, h m)
    x: np.ndarray                 #: leg positions, m
    v: np.ndarray                 #: m/s
    x_meas: np.ndarray            #: position sensor readings, m
    command: np.ndarray           #: applied valve commands, -1..1
    spool: np.ndarray             #: spool positions, -1..1
    p_cap: np.ndarray             #: cap-chamber pressures, Pa abs
    p_rod: np.ndarray             #: rod-chamber pressures, Pa abs
    p_line: np.ndarray            #: (n,) supply pressure, Pa abs
    cost: CostBreakdown
    controller: str
    gains: GainSet | None
    scenario: str
    plant: PlantParams
    seed: int
    impact_speed: np.ndarray      #: (3,) largest end-stop impact speed, m/s
    plant_name: str = "custom"    #: preset or file name of the plant, "custom" otherwise
    #: ``failed_at_s`` (s, or None), ``solver`` (the :class:`Solver` the run took: the one
    #: asked for, or its refinement for a stiff plant) and ``step_refinement`` (the whole
    #: factor its physics step was divided by, 1 if none)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def pose(self) -> np.ndarray:
        """(n, 3) platform pose (alpha rad, beta rad, h m) by forward kinematics."""
        a, b, h = kinematics.forward(self.x, self.plant.geometry.radius)
        return np.stack([a, b, h], axis=1)

    @property
    def error(self) -> np.ndarray:
        """Tracking errors demand - position, m."""
        return self.demand - self.x

    @property
    def pose_error(self) -> np.ndarray:
        """(n, 3) pose errors (rad, rad, m)."""
        return self.pose_demand - self.pose

    def pair_errors(self) -> dict[str, np.ndarray]:
        """Per pair A, B, C: ``average`` (e_i + e_j)/2 and ``difference`` e_i - e_j, (n, 3)."""
        return metrics.pair_errors(self.demand, self.x)

    def cooperative_errors(self, form: str = "difference") -> tuple[np.ndarray, np.ndarray]:
        """Eq. 18-22 eps_A, eps_D, each (n, 3)."""
        return cooperative_errors(self.demand, self.x, form=form)

    def metrics(self) -> dict[str, dict[str, float]]:
        """Metrics per signal: x1..x3, h, alpha, beta, avg_A..C, diff_A..C (docs/model.md)."""
        out: dict[str, dict[str, float]] = {}
        for c in range(3):
            out[f"x{c + 1}"] = metrics.signal_metrics(self.t, self.demand[:, c], self.x[:, c])
        pose = self.pose
        for i, name in enumerate(("alpha", "beta", "h")):
            out[name] = metrics.signal_metrics(self.t, self.pose_demand[:, i], pose[:, i],
                                               steps=name == "h")
        pe = self.pair_errors()
        zero = np.zeros(len(self.t))
        for p, name in enumerate("ABC"):
            out[f"avg_{name}"] = metrics.signal_metrics(self.t, zero, -pe["average"][:, p],
                                                        steps=False)
            out[f"diff_{name}"] = metrics.signal_metrics(self.t, zero, -pe["difference"][:, p],
                                                         steps=False)
        return out

    def save_npz(self, path: str | Path) -> None:
        """All arrays and the cost parts in one compressed .npz."""
        np.savez_compressed(
            path, t=self.t, demand=self.demand, pose_demand=self.pose_demand, x=self.x,
            v=self.v, x_meas=self.x_meas, command=self.command, spool=self.spool,
            p_cap=self.p_cap, p_rod=self.p_rod, p_line=self.p_line, pose=self.pose,
            cost=np.array([self.cost.total, self.cost.tracking_mm, self.cost.sync_mm]),
            controller=self.controller, scenario=self.scenario,
            gains=np.array(self.gains.values if self.gains else []),
        )

    def save_csv(self, path: str | Path, measured: bool = False) -> None:
        """One row per sample: t, demands, positions, pose, commands, pressures (SI units).

        The columns are ``t_s``, ``demand1_m, x1_m`` .. ``demand3_m, x3_m``,
        ``alpha_rad_demand, alpha_rad``, ``beta_rad_demand, beta_rad``, ``h_m_demand, h_m``,
        then ``u1, p_cap1_pa, p_rod1_pa`` .. ``u3, p_cap3_pa, p_rod3_pa`` (``%.9g``); the file
        is a rig log as it stands (:func:`pneuma_gym.fitting.read_log`, ``docs/fit-logs.md``).

        Parameters
        ----------
        path : str | Path
            The CSV file (replaced if it exists).
        measured : bool
            False (default): the ``x`` columns hold the true positions. True: they hold
            the position-sensor readings :attr:`x_meas` (noise, resolution and sampling
            rate of the plant's sensors: what a rig logs), and the pose columns are the
            forward kinematics of those readings. Either way the pressures are the
            simulated chamber pressures (true states, no pressure-sensor noise), ``u`` the
            applied valve commands and the demands the demands.
        """
        x = self.x_meas if measured else self.x
        cols = {"t_s": self.t}
        pose = self.pose
        if measured:
            a, b, h = kinematics.forward(x, self.plant.geometry.radius)
            pose = np.stack([a, b, h], axis=1)
        for c in range(3):
            cols[f"demand{c + 1}_m"] = self.demand[:, c]
            cols[f"x{c + 1}_m"] = x[:, c]
        for i, n in enumerate(("alpha_rad", "beta_rad", "h_m")):
            cols[f"{n}_demand"] = self.pose_demand[:, i]
            cols[n] = pose[:, i]
        for c in range(3):
            cols[f"u{c + 1}"] = self.command[:, c]
            cols[f"p_cap{c + 1}_pa"] = self.p_cap[:, c]
            cols[f"p_rod{c + 1}_pa"] = self.p_rod[:, c]
        data = np.column_stack(list(cols.values()))
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")

    def plot(self, folder: str | Path, compare: Rollout | None = None) -> list[Path]:
        """Write the paper-style figures (Figs. 6-9) to ``folder``; returns the paths."""
        from pneuma_gym.plots import paper_figures

        return paper_figures(self, folder, compare=compare)


def _python_loop(ctrl: Controller, demand: np.ndarray, packed: PackedPlant, y: np.ndarray,
                 mode: np.ndarray, seed: np.uint64, solver: Solver, cost_sums: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """The slow path for plug-in controllers: the same plant, sensors and cost sums.

    Runs ``ctrl`` over ``demand`` (N, 3) m from state ``y`` (N_STATE,) and ``mode`` (3,)
    (both updated in place), adding to ``cost_sums`` (N_ACC,). Returns the records
    (n, N_REC_CL) of the ticks run, the impact speeds (3,) m/s and -1 or the failure code.
    """
    n = demand.shape[0]
    records = np.zeros((n, N_REC_CL))
    stages, small, work, spool_cache = make_workspace()
    impact = np.zeros(3)
    meas_x, meas_p = np.zeros(3), np.zeros(3)
    u_prev = np.zeros(3)
    dt = solver.control_period
    stepping = solver.stepping
    positions = [c * plant_layout.N_CYL_STATE + plant_layout.S_X for c in range(3)]
    ctrl.reset(dt)
    for k in range(n):
        measure(y, k, seed, packed.glob, meas_x, meas_p)
        u = np.asarray(ctrl(k * dt, demand[k].copy(), meas_x.copy(), meas_p.copy()),
                       dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise ParameterError(
                f"plug-in controller returned {u!r} at t = {k * dt:.3f} s; it must return "
                "3 finite valve commands")
        u = np.clip(u, -1.0, 1.0)
        x = y[positions]
        at_stop = bool(np.any((mode == plant_layout.MODE_UPPER_STOP)
                              | (mode == plant_layout.MODE_LOWER_STOP)))
        accumulate(cost_sums, demand[k], x, u, u_prev, at_stop, dt)
        record(records[k], y, u, meas_x, meas_p)
        records[k, R_DEMAND:] = demand[k]
        status = advance_tick(y, mode, u, packed.cyl, packed.glob, packed.mass,
                              packed.coupled, stepping.physics_dt, stepping.substeps,
                              stepping.method, stepping.max_rate_dt, stages, small, work,
                              impact, spool_cache)
        u_prev = u
        if status != plant_layout.STATUS_OK:
            return records[: k + 1], impact, encode_failure(k, status)
    return records, impact, NO_FAILURE


def simulate(
    controller: str | GainSet | Controller = "cooperative",
    gains: GainsLike = None,
    *,
    scenario: str | Path | scenarios.Scenario = "paper-heave",
    plant: str | Path | PlantParams = "paper-rig",
    seed: int = 0,
    layout: str = "shared",
    options: Options | None = None,
    solver: Solver | None = None,
    initial: InitialState | None = None,
    weights: CostWeights | None = None,
    record_every: int = 1,
    raise_on_failure: bool = False,
) -> Rollout:
    """Run a controller on a scenario and plant; return the :class:`Rollout`.

    Parameters
    ----------
    controller
        ``"pid"`` | ``"cooperative"``, a :class:`GainSet` (which names its controller), or
        a plug-in object following :class:`~pneuma_gym.controllers.protocol.Controller`.
    gains
        Physical gains (GainSet, dict, sequence in layout order or JSON path); None takes
        the documented hand-tuned gains (:mod:`pneuma_gym.controllers.defaults`).
    scenario, plant
        Names, files or objects (:func:`pneuma_gym.scenarios.list_scenarios`,
        :data:`pneuma_gym.params.PRESETS`).
    seed
        Sensor-noise seed.
    layout, options
        Gain layout (``shared`` | ``per-loop``) and controller options.
    weights
        Cost weights of J (default :class:`~pneuma_gym.cost.CostWeights`).
    raise_on_failure
        A rollout whose state leaves its bounds stops there and is flagged in ``cost``;
        with True it raises :class:`~pneuma_gym.errors.SimulationError` instead.
    """
    asked = solver
    weights = weights or CostWeights()
    run = prepare_run(plant, scenario, solver, options)
    solver = run.solver  # the asked one, or its refinement for a stiff plant
    demand = run.demand.legs
    n = demand.shape[0]
    if not isinstance(record_every, int) or record_every < 1:
        raise ParameterError(f"record_every = {record_every!r} must be a whole number >= 1")
    y, mode = initial_state(run.packed, initial)
    state = new_loop_state(y, mode)
    (noise_seed,) = platform_seeds(seed, 1)
    gain_set: GainSet | None = None
    if isinstance(controller, GainSet) and gains is not None:
        raise ParameterError("give the gains either as the GainSet controller argument or "
                             "as gains=, not both")
    if isinstance(controller, (str, GainSet)):
        name = controller.controller if isinstance(controller, GainSet) else controller
        layout_for(name, layout)  # validates the names
        gain_set = controller if isinstance(controller, GainSet) else resolve_gains(
            name, gains, layout)
        config = pack_controller(gain_set, options, solver.control_period)
        records = np.zeros(((n + record_every - 1) // record_every, N_REC_CL))
        demand = kernel_array(demand)  # one compiled signature for every caller
        fail_code = closed_loop(demand, np.zeros_like(demand), config, run.packed,
                                solver.stepping, state, noise_seed, record_every, records)
        impact = state.impact
        if fail_code >= 0:
            failed_tick, _ = decode_failure(fail_code)
            records = records[: failed_tick // record_every + 1]
    elif isinstance(controller, Controller):
        name = type(controller).__name__
        records, impact, fail_code = _python_loop(controller, demand, run.packed, y, mode,
                                                  noise_seed, solver, state.cost_sums)
        records = records[::record_every]
    else:
        raise ParameterError(
            f"controller must be 'pid', 'cooperative', a GainSet or a plug-in object with "
            f"reset() and __call__(); got {controller!r}")
    failed = fail_code >= 0
    step_refinement = round((asked or Solver()).physics_dt / solver.physics_dt)
    if failed and raise_on_failure:
        raise_failure(fail_code, 0, y, solver.control_period)
    t = np.arange(records.shape[0]) * record_every * solver.control_period
    idx = np.arange(records.shape[0]) * record_every

    def channel(start: int) -> np.ndarray:
        return records[:, start:start + 3]

    return Rollout(
        t=t, demand=channel(R_DEMAND), pose_demand=run.demand.pose[idx],
        x=channel(plant_layout.R_X), v=channel(plant_layout.R_V),
        x_meas=channel(plant_layout.R_X_MEAS), command=channel(plant_layout.R_COMMAND),
        spool=channel(plant_layout.R_SPOOL), p_cap=channel(plant_layout.R_P_CAP),
        p_rod=channel(plant_layout.R_P_ROD), p_line=records[:, plant_layout.R_P_LINE],
        cost=cost_from_sums(state.cost_sums, run.demand.duration_s, n, failed, weights),
        controller=name, gains=gain_set, scenario=run.scenario.name, plant=run.params,
        seed=seed, impact_speed=impact, plant_name=plant_label(plant),
        info={"failed_at_s": failure_time(fail_code, solver.control_period)
              if failed else None,
              "solver": solver, "step_refinement": step_refinement},
    )
