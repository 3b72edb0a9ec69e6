"""The trainings of ``python -m agents.benchmark --dask-scheduler ADDR``, one Dask task each.

Every unfinished (task, algorithm, seed) of the plan is submitted at once as one task
(:func:`agents.benchmark.run_job`); the scheduler hands them to its workers as they free
up, and the results are collected as they finish. Faults are met as
``pneuma-tune --dask-scheduler`` meets them (:class:`tuning.objective.DaskBatches`):

* a worker lost mid-training (killed, its machine gone) is the scheduler's business: it
  runs the task again on another worker, and that training resumes from the run folder's
  newest complete checkpoint (the run folders are on a file system the workers share);
  a task that killed every worker it ran on (:class:`distributed.KilledWorker`, after
  Dask's ``allowed-failures``) is submitted once more, then :class:`ClusterError`;
* a lost scheduler (or connection) cancels the tasks: the client reconnects to the same
  address once a scheduler with a worker answers there and resubmits the trainings not
  yet back (they resume from their checkpoints);
* the run waits at most ``timeout_s`` s in total (summed over the outages, the first
  connection included) for a scheduler with at least one worker; past that,
  :class:`ClusterError`, and what finished is kept in the run folders;
* an error the training itself raises (a bad run folder, say) is raised as a local run
  raises it, not retried.

A training killed mid-way and resumed is deterministic, but not the same training as an
uninterrupted one: the resumed session reseeds (:func:`agents.train.train`), so the
results equal a local run's for the same seeds when no worker was lost.
"""

from __future__ import annotations

import contextlib
import logging
import time
import uuid
from collections.abc import Callable
from concurrent.futures import CancelledError
from typing import Any, Protocol

from tuning.config import ClusterError
from tuning.objective import DASK_TIMEOUT_S, close_client

_log = logging.getLogger(__name__)

_POLL_S = 1.0  # s between checks that the scheduler still has a worker
_CONNECT_S = 3.0  # s of one connection attempt
_PAUSE_S = 0.1  # s between losing a scheduler and trying to reconnect

#: the prefix of every task key (``agents-train-<task>-<algo>-s<seed>-<random>``)
KEY_PREFIX = "agents-train-"



class TrainJob(Protocol):
    """What a job must have here (:class:`agents.benchmark.TrainJob` has it): a name
    unique among the jobs of a run; the rest is the task's business."""

    @property
    def name(self) -> str:
        """``<task>-<algo>-s<seed>``."""
        ...


Done = Callable[[Any, dict[str, Any]], None]


class _TaskFailedError(Exception):
    """The training itself raised on a worker (``future`` holds the exception)."""

    def __init__(self, future: Any) -> None:
        super().__init__(future)
        self.future = future


class _DoneError(Exception):
    """``done`` raised in this process (``error``): not a lost scheduler, even if it is
    an OSError."""

    def __init__(self, error: Exception) -> None:
        super().__init__(error)
        self.error = error


class DaskTrainings:
    """Trainings as tasks on the Dask scheduler at ``address``; a context manager that
    closes its client on exit.

    Parameters
    ----------
    address : str
        ``[scheme://]host:port`` of the scheduler.
    timeout_s : float
        s the run waits in total for a scheduler with at least one worker (the
        ``--dask-timeout`` of ``python -m agents.benchmark``).
    """

    def __init__(self, address: str, timeout_s: float = DASK_TIMEOUT_S) -> None:
        self.address, self.timeout_s = address, timeout_s
        self._client: Any = None

    def __enter__(self) -> DaskTrainings:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the client, if one was opened."""
        if self._client is not None:
            client, self._client = self._client, None
            close_client(client)

    def run(self, jobs: list[TrainJob], task: Callable[[TrainJob], dict[str, Any]],
            done: Done) -> None:
        """Run ``task(job)`` for every job on the cluster; ``done(job, result)`` in this
        process as each comes back (in the order they finish).

        Raises
        ------
        ClusterError
            No scheduler with a worker for ``timeout_s`` s in total; a training that
            killed every worker it ran on, twice over.
        Exception
            What a training raised itself (as a local run raises it).
        """
        waited = 0.0
        left = {job.name: job for job in jobs}
        killed: set[str] = set()
        while left:
            try:
                t0 = time.monotonic()
                try:
                    client = self._connected(self.timeout_s - waited)
                finally:
                    waited += time.monotonic() - t0
                waited = self._gather(client, task, left, killed, waited, done)
            except _TaskFailedError as failed:
                failed.future.result()  # re-raises the training's own exception
            except _DoneError as failed:
                raise failed.error from None
            except (OSError, CancelledError) as exc:  # the scheduler or the connection
                _log.warning("lost the Dask scheduler at %s (%s); %d trainings not back; "
                             "reconnecting (waited %.1f of %g s, --dask-timeout)",
                             self.address, type(exc).__name__, len(left), waited,
                             self.timeout_s)
                t0 = time.monotonic()
                self.close()
                time.sleep(_PAUSE_S)
                waited += time.monotonic() - t0

    def _connected(self, budget_s: float) -> Any:
        """The client, connected (again) within ``budget_s`` s to a scheduler with at
        least one worker; :class:`ClusterError` if none answers in time."""
        from distributed import Client

        if self._client is not None and self._client.status != "running":
            self.close()
        deadline = time.monotonic() + budget_s
        while self._client is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ClusterError(f"no Dask scheduler answered at {self.address!r} for "
                                   f"{self.timeout_s:g} s (--dask-timeout)")
            with contextlib.suppress(OSError, TimeoutError):  # not (yet) there: again
                self._client = Client(self.address, timeout=min(left, _CONNECT_S),
                                      set_as_default=False)
        try:
            self._client.wait_for_workers(1, timeout=max(0.1, deadline - time.monotonic()))
        except TimeoutError:
            raise ClusterError(f"the Dask scheduler at {self.address!r} had no worker for "
                               f"{self.timeout_s:g} s (--dask-timeout)") from None
        return self._client

    def _gather(self, client: Any, task: Callable[[TrainJob], dict[str, Any]],
                left: dict[str, TrainJob], killed: set[str], waited: float,
                done: Done) -> float:
        """Submit the jobs in ``left`` and hand each result to ``done`` (removing it from
        ``left``) as it finishes; returns ``waited`` plus the time without a worker."""
        from distributed import KilledWorker, wait

        def submit(job: TrainJob) -> Any:
            key = f"{KEY_PREFIX}{job.name}-{uuid.uuid4().hex[:8]}"
            return client.submit(task, job, key=key, pure=False)

        pending = {submit(job): name for name, job in left.items()}
        last = time.monotonic()
        while pending:
            try:
                with client.as_current():  # wait() needs it: the client is not default
                    finished, _ = wait(list(pending), timeout=_POLL_S,
                                       return_when="FIRST_COMPLETED")
            except TimeoutError:
                now = time.monotonic()
                if not client.nthreads():  # a scheduler without workers: wait for one
                    waited += now - last
                    if waited > self.timeout_s:
                        raise ClusterError(
                            f"the Dask scheduler at {self.address!r} had no worker for "
                            f"{self.timeout_s:g} s (--dask-timeout)") from None
                last = now
                continue
            last = time.monotonic()
            for future in finished:
                name = pending.pop(future)
                if future.status == "error":
                    exc = future.exception()
                    if not isinstance(exc, KilledWorker):
                        raise _TaskFailedError(future)
                    if name in killed:
                        raise ClusterError(f"the training {name} killed every Dask worker "
                                           f"it ran on, twice over ({exc})")
                    killed.add(name)
                    pending[submit(left[name])] = name
                    continue
                if future.status == "cancelled":
                    raise CancelledError(name)
                result = future.result()
                try:
                    done(left.pop(name), result)
                except Exception as exc:  # an OSError here is not the scheduler's
                    raise _DoneError(exc) from exc
        return waited
