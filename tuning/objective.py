"""The tuning objective: batches of normalised gain vectors -> costs, locally or on Dask.

Every candidate is evaluated by :func:`pneuma_gym.evaluate` on the same scenarios, plants
and noise, so a candidate's cost does not depend on which batch, worker or machine
evaluated it: local and Dask runs give identical results for the same seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pneuma_gym.controllers.config import Options
from pneuma_gym.controllers.gains import GainLayout, layout_for
from pneuma_gym.cost import CostWeights
from pneuma_gym.evaluation import PARTS, evaluate
from pneuma_gym.plant import Solver
from pneuma_gym.randomization import DomainRandomization


@dataclass(frozen=True)
class BatchResult:
    """Costs of B candidates: ``cost`` (B,), ``parts`` name -> (B,), ``failed`` (B,)."""

    cost: np.ndarray
    parts: dict[str, np.ndarray]
    failed: np.ndarray


@dataclass
class Objective:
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
    #: a benchmark suite (pneuma_gym.protocol) whose cases replace scenarios, plant and
    #: n_plants: J is the mean over its cases
    suite: str = ""
    _client: Any = field(default=None, init=False, repr=False)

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

    def __call__(self, z: np.ndarray) -> BatchResult:
        z = np.atleast_2d(np.asarray(z, dtype=float))
        if self.dask_scheduler:
            return self._dask(z)
        return _evaluate_chunk(self.controller, z, self._kwargs(), self.threads)

    def _dask(self, z: np.ndarray) -> BatchResult:
        from distributed import Client

        if self._client is None:
            self._client = Client(self.dask_scheduler)
        n_workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        chunks = np.array_split(z, min(len(z), 2 * n_workers))
        futures = self._client.map(_evaluate_chunk, [self.controller] * len(chunks), chunks,
                                   [self._kwargs()] * len(chunks), pure=False)
        parts = self._client.gather(futures)
        return BatchResult(
            cost=np.concatenate([p.cost for p in parts]),
            parts={k: np.concatenate([p.parts[k] for p in parts]) for k in PARTS},
            failed=np.concatenate([p.failed for p in parts]),
        )

    def close(self) -> None:
        """Close the Dask client, if one was opened (no-op otherwise)."""
        if self._client is not None:
            self._client.close()
            self._client = None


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
