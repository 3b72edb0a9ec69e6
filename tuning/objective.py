"""The tuning objective: batches of normalised gain vectors -> costs, locally or on Dask.

Every candidate is evaluated by :func:`pneuma_gym.evaluate` on the same scenarios, plants
and noise, so a candidate's cost does not depend on which batch, worker or machine
evaluated it: local and Dask runs give identical results for the same seed.
"""

from __future__ import annotations

import contextlib
import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import CancelledError
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pneuma_gym.controllers.config import Options
from pneuma_gym.controllers.gains import GainLayout, layout_for
from pneuma_gym.cost import CostWeights
from pneuma_gym.evaluation import evaluate
from pneuma_gym.plant import Solver
from pneuma_gym.randomization import DomainRandomization
from tuning.config import ClusterError
from tuning.study_space import GainStudySpace

_log = logging.getLogger(__name__)

#: default of ``--dask-timeout``: how long (s) a batch waits in total for a Dask scheduler
#: with at least one worker (at the first connection and after losing one)
DASK_TIMEOUT_S = 300.0
_POLL_S = 1.0  # s between checks that the scheduler still has a worker, mid-batch
_CONNECT_S = 3.0  # s of one connection attempt (see Objective._connected)
_PAUSE_S = 0.1  # s between losing a scheduler and trying to reconnect
_CLOSE_S = 5.0  # s allowed for closing a client whose scheduler may be gone


class _TaskFailedError(Exception):
    """The evaluation itself raised on a worker (``future`` holds the exception)."""

    def __init__(self, future: Any) -> None:
        super().__init__(future)
        self.future = future


@dataclass(frozen=True)
class BatchResult:
    """Costs of B candidates: ``cost`` (B,), ``parts`` name -> (B,), ``failed`` (B,)."""

    cost: np.ndarray
    parts: dict[str, np.ndarray]
    failed: np.ndarray


class DaskBatches(ABC):
    """Batches of candidates z (B, size) -> :class:`BatchResult`, evaluated in this process
    or on a Dask cluster that may lose workers and schedulers (:meth:`_dask`).

    A subclass (a dataclass) gives :attr:`size`, the local evaluation :meth:`_local`, the
    picklable :meth:`_remote_call` that evaluates one chunk on a worker -- both pure
    functions of z, so that a resubmitted chunk gives what it gave the first time -- and
    the fields ``dask_scheduler``, ``dask_timeout`` and ``_client`` (None).
    """

    dask_scheduler: str | None
    dask_timeout: float
    _client: Any

    @property
    @abstractmethod
    def size(self) -> int:
        """Length of one candidate vector z."""

    @abstractmethod
    def _local(self, z: np.ndarray) -> BatchResult:
        """Costs of ``z`` (B, size) evaluated in this process."""

    @abstractmethod
    def _remote_call(self, chunk: np.ndarray) -> tuple[Callable[..., BatchResult], tuple]:
        """(function, arguments) that evaluate ``chunk`` (b, size) on a Dask worker."""

    def __call__(self, z: np.ndarray) -> BatchResult:
        z = np.atleast_2d(np.asarray(z, dtype=float))
        if self.dask_scheduler:
            return self._dask(z)
        return self._local(z)

    def _dask(self, z: np.ndarray) -> BatchResult:
        """Evaluate ``z`` (B, G) on the cluster, surviving lost workers and schedulers.

        The batch is cut into chunks (two per worker). A worker lost mid-chunk is Dask's
        own business: the scheduler reruns its tasks elsewhere. A lost scheduler (or
        connection) cancels every future: the client is dropped, a new one connects to the
        same address once a scheduler answers there with at least one worker, and the
        chunks not yet returned are resubmitted. An evaluation is a pure function of its z,
        so a resubmitted chunk gives the costs it would have given the first time, and
        nothing is stored in the study before the whole batch is back. The batch waits at
        most ``dask_timeout`` s in total for the cluster (summed over its outages, the
        first connection included); a chunk whose tasks killed their workers
        (:class:`distributed.KilledWorker`) is resubmitted once. Past either limit,
        :class:`ClusterError`. An error raised by the evaluation itself is re-raised as is
        (it would be raised again by a retry).
        """
        waited = 0.0  # s this batch has spent waiting for a scheduler and a worker
        results: dict[int, BatchResult] = {}
        killed: set[int] = set()  # chunks already resubmitted after a KilledWorker
        chunks: list[np.ndarray] | None = None
        task_error: Any = None
        while True:
            try:
                t0 = time.monotonic()
                try:
                    client = self._connected(self.dask_timeout - waited)
                finally:
                    waited += time.monotonic() - t0
                if chunks is None:
                    n_workers = max(1, len(client.nthreads()))
                    chunks = np.array_split(z, min(len(z), 2 * n_workers))
                waited = self._gather(client, chunks, results, killed, waited)
                break
            except _TaskFailedError as failed:
                task_error = failed.future
                break
            except (OSError, CancelledError) as exc:  # the scheduler or the connection
                _log.warning("lost the Dask scheduler at %s mid-batch (%s); %d of %s chunks "
                             "are back; reconnecting (waited %.1f of %g s, --dask-timeout)",
                             self.dask_scheduler, type(exc).__name__, len(results),
                             len(chunks) if chunks else "?", waited, self.dask_timeout)
                t0 = time.monotonic()
                self.close()
                time.sleep(_PAUSE_S)
                waited += time.monotonic() - t0
        if task_error is not None:
            task_error.result()  # re-raises the evaluation's own exception, as a local run
        parts = [results[i] for i in range(len(chunks))]
        return BatchResult(
            cost=np.concatenate([p.cost for p in parts]),
            parts={k: np.concatenate([p.parts[k] for p in parts]) for k in parts[0].parts},
            failed=np.concatenate([p.failed for p in parts]),
        )

    def _connected(self, budget_s: float) -> Any:
        """The client, connected (again) within ``budget_s`` s to a scheduler with at least
        one worker; :class:`ClusterError` if none answers in time.

        Each connection attempt lasts at most ``_CONNECT_S`` s (distributed backs off
        exponentially inside one attempt), so a scheduler that comes back is found within
        a few seconds however long it was away."""
        from distributed import Client

        if self._client is not None and self._client.status != "running":
            self.close()  # lost between batches: it gave up reconnecting, or is trying
        deadline = time.monotonic() + budget_s
        while self._client is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ClusterError(f"no Dask scheduler answered at {self.dask_scheduler!r} "
                                   f"for {self.dask_timeout:g} s (--dask-timeout)")
            with contextlib.suppress(OSError, TimeoutError):  # not (yet) there: again
                self._client = Client(self.dask_scheduler, timeout=min(left, _CONNECT_S),
                                      set_as_default=False)
        try:
            self._client.wait_for_workers(1, timeout=max(0.1, deadline - time.monotonic()))
        except TimeoutError:
            raise ClusterError(
                f"the Dask scheduler at {self.dask_scheduler!r} had no worker for "
                f"{self.dask_timeout:g} s (--dask-timeout)") from None
        return self._client

    def _gather(self, client: Any, chunks: list[np.ndarray], results: dict[int, BatchResult],
                killed: set[int], waited: float) -> float:
        """Submit the chunks not in ``results`` and collect them into it as they finish.

        Returns ``waited`` plus the time the scheduler had no worker; raises OSError or
        CancelledError when the scheduler is lost, :class:`_TaskFailedError` for an
        evaluation's own error, :class:`ClusterError` past the limits of :meth:`_dask`.
        """
        from distributed import KilledWorker, wait

        def submit(i: int) -> Any:
            fn, args = self._remote_call(chunks[i])
            return client.submit(fn, *args, pure=False)

        pending = {submit(i): i for i in range(len(chunks)) if i not in results}
        last = time.monotonic()
        while pending:
            try:
                with client.as_current():  # wait() needs it: the client is not default
                    done, _ = wait(list(pending), timeout=_POLL_S,
                                   return_when="FIRST_COMPLETED")
            except TimeoutError:
                now = time.monotonic()
                if not client.nthreads():  # a scheduler without workers: wait for one
                    waited += now - last
                    if waited > self.dask_timeout:
                        raise ClusterError(
                            f"the Dask scheduler at {self.dask_scheduler!r} had no worker "
                            f"for {self.dask_timeout:g} s (--dask-timeout)") from None
                last = now
                continue
            last = time.monotonic()
            for future in done:
                i = pending.pop(future)
                if future.status == "error":
                    exc = future.exception()
                    if not isinstance(exc, KilledWorker):
                        raise _TaskFailedError(future)
                    if i in killed:
                        raise ClusterError(
                            f"{len(chunks[i])} candidates of the batch killed every Dask "
                            f"worker that evaluated them, twice over ({exc})")
                    killed.add(i)
                    pending[submit(i)] = i
                    continue
                results[i] = future.result()
        return waited

    def close(self) -> None:
        """Close the Dask client, if one was opened (no-op otherwise)."""
        if self._client is not None:
            client, self._client = self._client, None
            close_client(client)


@dataclass
class Objective(DaskBatches):
    """Evaluate normalised gain vectors (B, G) of one controller/layout."""

    controller: str
    layout: str = "shared"
    scenarios: tuple[str, ...] = ("paper-heave",)
    plant: str = "paper-rig"
    n_plants: int = 0
    seed: int = 0
    weights: CostWeights = field(default_factory=CostWeights)
    solver: Solver = field(default_factory=Solver)
    options: Options | None = None
    randomization: DomainRandomization | None = None
    threads: int | None = None
    dask_scheduler: str | None = None
    #: s a batch waits in total for the Dask scheduler and a worker (see :meth:`_dask`)
    dask_timeout: float = DASK_TIMEOUT_S
    #: a benchmark suite (pneuma_gym.protocol) whose cases replace scenarios, plant and
    #: n_plants: J is the mean over its cases
    suite: str = ""
    _client: Any = field(default=None, init=False, repr=False)

    @property
    def size(self) -> int:
        """G, the number of normalised gains of a candidate."""
        return self.gain_layout.size

    @property
    def study_space(self) -> GainStudySpace:
        """How the study stores a candidate: the physical gains by name."""
        return GainStudySpace(self.gain_layout)

    @property
    def gain_layout(self) -> GainLayout:
        """The :class:`GainLayout` of ``controller`` and ``layout`` (size and bounds of z)."""
        return layout_for(self.controller, self.layout)

    def _kwargs(self) -> dict[str, Any]:
        common = {"layout": self.layout, "normalized": True, "weights": self.weights,
                  "solver": self.solver, "options": self.options}
        if self.suite:
            return {"suite": self.suite, **common}
        return {"scenario": list(self.scenarios), "plant": self.plant,
                "n_plants": self.n_plants, "seed": self.seed,
                "randomization": self.randomization, **common}

    def _local(self, z: np.ndarray) -> BatchResult:
        return _evaluate_chunk(self.controller, z, self._kwargs(), self.threads)

    def _remote_call(self, chunk: np.ndarray) -> tuple[Callable[..., BatchResult], tuple]:
        return _evaluate_chunk, (self.controller, chunk, self._kwargs())


def close_client(client: Any, timeout_s: float = _CLOSE_S, quiet: bool | None = None) -> None:
    """Close a :class:`distributed.Client` whose scheduler may be gone.

    Such a client may not close cleanly (errors are swallowed), and one cut off while it
    reconnects by itself logs the cancelled attempt with a traceback: the expected end of
    that attempt, not news, so ``distributed.client`` is silenced while it closes.

    Parameters
    ----------
    client : distributed.Client
        The client.
    timeout_s : float
        s allowed for closing.
    quiet : bool, optional
        Silence ``distributed.client`` while closing; default: unless the client is
        connected.
    """
    logger = logging.getLogger("distributed.client")
    level = logger.level
    if quiet if quiet is not None else client.status != "running":
        logger.setLevel(logging.CRITICAL)
    try:
        with contextlib.suppress(OSError, TimeoutError, CancelledError, RuntimeError):
            client.close(timeout=timeout_s)
    finally:
        logger.setLevel(level)


def _evaluate_chunk(controller: str, z: np.ndarray, kwargs: dict[str, Any],
                    threads: int | None = None) -> BatchResult:
    """Costs of the normalised gains ``z`` (B, G): J averaged over the plants (or the
    suite's cases) and scenarios, the parts likewise, failed if any rollout failed. Runs
    locally and on Dask workers alike."""
    if "suite" in kwargs:
        from pneuma_gym.protocol import evaluate_suite

        ev = evaluate_suite(controller, z, threads=threads, **kwargs)
    else:
        ev = evaluate(controller, z, threads=threads, **kwargs)
    return BatchResult(cost=ev.cost, parts={k: v.mean(axis=1) for k, v in ev.parts.items()},
                       failed=ev.failed.any(axis=1))
