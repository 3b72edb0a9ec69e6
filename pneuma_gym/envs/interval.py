"""The task and env base of the envs that decide every interval (gain scheduling, valve
control): the compiled closed loop runs ``decision_interval_s`` per step."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.config import Options
from pneuma_gym.cost import N_ACC
from pneuma_gym.envs.base import PneumaEnv
from pneuma_gym.envs.config import EnvConfig
from pneuma_gym.envs.features import INTERVAL_BASE_NAMES, positions, preview_names
from pneuma_gym.envs.interval_math import INFO_KEYS, finish_rows, observe_rows
from pneuma_gym.envs.rows import KernelRows, Rows, StepBatch
from pneuma_gym.envs.task import Task, check_actions


class IntervalRows(KernelRows):
    """:class:`~pneuma_gym.envs.rows.KernelRows` of the interval envs, plus per row: the
    error integrals ``err_integral`` (b, 3) m s, the action features of the observation
    ``features`` (b, F), the cost sums before the running interval ``sums_before``
    (b, N_ACC), the sum of the episode's rewards so far ``returned`` (b,), the last
    (clipped) action ``last_action`` (b, A) and the running interval's action-rate cost
    ``action_cost`` (b,), and the kernel's inputs for one interval: ``window`` (b, W, 3)
    leg demands, m, gathered from ``demand`` for the batched call, and ``feedforward``
    (b, W, 3) feed-forward commands, W = min(ticks, longest episode loaded)."""

    def __init__(self, b: int, ticks: int, n_features: int, n_actions: int) -> None:
        super().__init__(b)
        self.ticks = ticks
        self.err_integral = np.zeros((b, 3))
        self.features = np.zeros((b, n_features))
        self.sums_before = np.zeros((b, N_ACC))
        self.returned = np.zeros(b)
        self.last_action = np.zeros((b, n_actions))
        self.action_cost = np.zeros(b)
        # the kernel's inputs are as wide as an interval can be: the decision interval,
        # or the longest episode loaded if shorter (a long interval costs no memory)
        self.window = np.zeros((b, 0, 3))
        self.feedforward = np.zeros((b, 0, 3))
        self._offsets = np.arange(0)

    def _grow(self, n: int) -> None:
        super()._grow(n)
        width = min(self.ticks, n)
        if width > self.window.shape[1]:
            self.window = np.zeros((self.b, width, 3))
            self.feedforward = np.zeros((self.b, width, 3))
            self._offsets = np.arange(width)

    def interval_end(self, idx: Rows) -> np.ndarray:
        """(m,) tick at which the running interval of rows ``idx`` ends."""
        return np.minimum(self.tick[idx] + self.ticks, self.n_ticks[idx])

    def batch_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Gathers the demands of the next interval of every row into ``window``."""
        last = np.maximum(self.n_ticks - 1, 0)
        flat = (np.minimum(self.tick[:, None] + self._offsets, last[:, None])
                + (self.index * self.demand.shape[1])[:, None])
        np.take(self.demand.reshape(-1, 3), flat.ravel(), axis=0,
                out=self.window.reshape(-1, 3), mode="clip")  # indices are in range
        return self.window, self.feedforward

    def inputs(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row ``i`` of the next call; the demand is a view of the episode's table."""
        k0, n = self.tick[i], self.lengths[i]
        return self.demand[i, k0:k0 + n], self.feedforward[i, :n], self.cfg[i]


class IntervalTask(Task):
    """A task that runs the closed loop for ``decision_interval_s`` per step.

    Subclasses define the action space, :meth:`configure` (the controller configuration,
    feed-forward commands and action features for the next interval) and
    :meth:`reset_features` (the action features at the start of an episode).

    Parameters
    ----------
    config : EnvConfig
        With a decision interval.
    feature_names : tuple of str
        Names of the action features that end the observation.
    demand_options : PIDOptions, CooperativeOptions or None
        The options every sampled demand is checked against.
    """

    def __init__(self, config: EnvConfig, feature_names: tuple[str, ...],
                 demand_options: Options | None) -> None:
        super().__init__(config, demand_options)
        self.ticks = config.decision_ticks
        self.preview = config.preview_intervals
        self.reward_scale = config.reward_scale
        self.action_rate_penalty = config.action_rate_penalty
        self._n_features = len(feature_names)
        self.observation_names = (INTERVAL_BASE_NAMES + preview_names(self.preview)
                                  + feature_names)
        self.observation_space = spaces.Box(-10.0, 10.0, (len(self.observation_names),),
                                            dtype=np.float32)
        w = self.weights
        self._weights = (float(w.tracking), float(w.sync), float(w.effort),
                         float(w.chatter), float(w.end_stop), float(w.failure_penalty))

    # --- subclass hooks -------------------------------------------------------------
    @abstractmethod
    def configure(self, rows: IntervalRows, idx: Rows, actions: np.ndarray) -> None:
        """Write ``rows.cfg``, ``rows.feedforward`` and ``rows.features`` of rows ``idx`` for
        the next interval, from clipped actions (m, *action shape)."""

    @abstractmethod
    def reset_features(self) -> np.ndarray:
        """The action features (F,) at the start of an episode."""

    def reset_action(self) -> np.ndarray:
        """The action (A,) the episode starts from, for the action-rate cost: zeros, unless
        a subclass says otherwise."""
        return np.zeros(self.action_space.shape)

    # --- rows -----------------------------------------------------------------------
    def make_rows(self, b: int) -> IntervalRows:
        return IntervalRows(b, self.ticks, self._n_features, int(np.prod(self.action_space.shape)))

    def start(self, rows: IntervalRows, idx: np.ndarray) -> None:
        rows.err_integral[idx] = 0.0
        rows.features[idx] = self.reset_features()
        rows.returned[idx] = 0.0
        rows.last_action[idx] = self.reset_action()

    def observe(self, rows: IntervalRows, idx: Rows) -> np.ndarray:
        """Observations (m, O) of rows ``idx`` at their current tick."""
        sel = rows.index[idx]
        obs = np.empty((sel.shape[0], *self.observation_space.shape), dtype=np.float32)
        observe_rows(sel, rows.tick, rows.n_ticks, rows.y, rows.demand, rows.err_integral,
                     rows.global_params, rows.features, self.preview, self.ticks, obs)
        return obs

    def prepare(self, rows: IntervalRows, idx: Rows, actions: np.ndarray) -> None:
        if (rows.failed[idx] | (rows.tick[idx] >= rows.n_ticks[idx])).any():
            raise RuntimeError("the episode has ended; call reset()")
        clipped = check_actions(actions, self.action_space.shape)
        if self.action_rate_penalty > 0.0:
            flat = clipped.reshape(clipped.shape[0], -1)
            rows.action_cost[idx] = self.action_rate_penalty * np.mean(
                (flat - rows.last_action[idx]) ** 2, axis=1)
            rows.last_action[idx] = flat
        self.configure(rows, idx, clipped)
        rows.lengths[:] = 0
        rows.lengths[idx] = rows.interval_end(idx) - rows.tick[idx]
        rows.sums_before[idx] = rows.cost_sums[idx]

    def finish(self, rows: IntervalRows, idx: Rows) -> StepBatch:
        sel = rows.index[idx]
        m = sel.shape[0]
        reward, info = np.empty(m), np.empty((len(INFO_KEYS), m))
        terminated, truncated = np.empty(m, dtype=bool), np.empty(m, dtype=bool)
        finish_rows(sel, self.ticks, rows.tick, rows.n_ticks, rows.fail_code, rows.failed,
                    rows.cost_sums, rows.sums_before, rows.y, rows.demand, rows.err_integral,
                    self._weights, float(self.solver.control_period), self.reward_scale,
                    rows.action_cost, rows.returned, reward, terminated, truncated, info)
        cols = dict(zip(INFO_KEYS, info, strict=True))
        t = cols.pop("t")
        return StepBatch(self.observe(rows, idx), reward, terminated, truncated,
                         {**cols, "failed": terminated.copy(), "t": t})

    def view(self, rows: IntervalRows, i: int) -> tuple[np.ndarray, np.ndarray, str]:
        ep = rows.episodes[i]
        if ep is None:
            return np.zeros(3), np.zeros(3), self.title
        tick = int(rows.tick[i])
        demand = ep.demand[min(tick, ep.demand.shape[0] - 1)]
        t = tick * self.solver.control_period
        return positions(rows.y[i]), demand, f"{self.title}  t = {t:.2f} s"


class IntervalEnv(PneumaEnv):
    """A single env of an :class:`IntervalTask`."""

    task: IntervalTask

    @property
    def ticks(self) -> int:
        """Control ticks per decision."""
        return self.task.ticks
