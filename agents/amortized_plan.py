"""What ``python -m agents.amortized`` runs: the plans ``quick`` and ``full`` of the
amortised-tuner benchmark.

Each plan names an agent plan of :mod:`agents.benchmark_plan` (``proc`` or
``proc-quick``): its fixed-gain studies give the fixed gains every method corrects, and
its ``tuning`` trainings (GainTuning-v0 on ``train-proc-v0``) are the RL tuners. Beyond it,
the plan sets the supervised tuner's labels (one CMA-ES search per context of a fixed
sample of ``train-proc-v0``), the per-family gains (one CMA-ES search per family over its
contexts of that sample), the candidates of the supervised fit (selected on the
validation suite), and the sizes of the learning curve over the number of contexts.
"""

from __future__ import annotations

from dataclasses import dataclass

from pneuma_gym.errors import unknown_choice


@dataclass(frozen=True)
class AmortizedPlan:
    """One plan of the amortised-tuner benchmark.

    Attributes
    ----------
    name : str
    agents : str
        The agent plan (:func:`agents.benchmark_plan.get_plan`) of the fixed gains and of
        the RL tuners; its validation and test suites are this plan's.
    label_suite : str
        The labelled contexts: a fixed sample ``"train-proc-v0@N"``.
    label_budget, label_popsize : int
        CMA-ES points (one rollout each) and population of each context's search.
    family_contexts : int
        Contexts per family (its first ones in ``label_suite``) of the per-family search.
    family_budget, family_popsize : int
        CMA-ES points (each: one rollout per context of the family) and population.
    degrees : tuple of int
        Polynomial degrees of the supervised candidates.
    ridges : tuple of float
        Ridge penalties of the supervised candidates.
    context_counts : tuple of int
        Numbers of labelled contexts of the learning curve (each the first n of the
        sample, the candidate re-selected on validation for each n).
    """

    name: str
    agents: str
    label_suite: str
    label_budget: int
    label_popsize: int
    family_contexts: int
    family_budget: int
    family_popsize: int
    degrees: tuple[int, ...]
    ridges: tuple[float, ...]
    context_counts: tuple[int, ...]

    @property
    def n_labels(self) -> int:
        """Number of labelled contexts (the N of ``label_suite``)."""
        return int(self.label_suite.rsplit("@", 1)[1])


PLANS: dict[str, AmortizedPlan] = {
    "full": AmortizedPlan(
        "full", "proc", "train-proc-v0@256", 128, 8, 24, 96, 8, (1, 2),
        (0.01, 0.03, 0.1, 0.3, 1.0, 3.0), (16, 32, 64, 128, 256)),
    "quick": AmortizedPlan(
        "quick", "proc-quick", "train-proc-v0@12", 12, 4, 1, 8, 4, (1,), (0.1, 1.0),
        (6, 12)),
}


def get_plan(name: str) -> AmortizedPlan:
    """The plan called ``name`` (``quick`` or ``full``).

    Raises
    ------
    ValueError
        An unknown name, listing the valid ones.
    """
    if name not in PLANS:
        raise ValueError(unknown_choice("amortised benchmark suite", name, PLANS))
    return PLANS[name]
