"""What ``python -m agents.benchmark`` runs: the agent tasks, algorithms, seeds, suites and
training budgets of its ``quick`` and ``full`` plans.

Every agent works on the cooperative controller (shared layout) around the same fixed
gains, the strongest fixed-gain baseline of the tuner benchmark: CMA-ES tuned on
``train-v0`` (one study per seed), the seed with the lowest ``val-v0`` J selected, as the
agents' checkpoints are selected on ``val-v0``. The three agent tasks are

* ``scheduling``: ``GainScheduling-v0``, the gains rescaled every 50 ms around the fixed
  gains, with a preview of the demand;
* ``tuning``: ``GainTuning-v0`` in scale mode, one correction of the fixed gains per
  episode from the episode's plant and scenario features (a contextual tuner);
* ``residual``: ``ValveControl-v0`` in residual mode, valve-command corrections every
  10 ms on top of the controller with the fixed gains.

The training budgets of the full plan are the environment steps after which the learning
curves of ``docs/agents.md`` have flattened, within 2 h for the whole run on
2 cores (``budget_s`` estimates each training's wall time).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from pneuma_gym.errors import unknown_choice


@dataclass(frozen=True)
class AgentTask:
    """One agent task: an env id and the env arguments beyond the hyperparameter file's.

    ``base_gains`` (the fixed gains' ``best_gains.json``) and ``suite`` are added at run
    time.
    """

    name: str
    env_id: str
    env_kwargs: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    description: str = ""


TASKS: dict[str, AgentTask] = {
    "scheduling": AgentTask(
        "scheduling", "PneumaGym/GainScheduling-v0",
        MappingProxyType({"controller": "cooperative", "gain_layout": "shared",
                          "action_mode": "scale"}),
        "gains rescaled every 50 ms around the fixed gains, demand preview"),
    "tuning": AgentTask(
        "tuning", "PneumaGym/GainTuning-v0",
        MappingProxyType({"controller": "cooperative", "gain_layout": "shared",
                          "action_mode": "scale"}),
        "one correction of the fixed gains per episode, from plant and scenario features"),
    "residual": AgentTask(
        "residual", "PneumaGym/ValveControl-v0",
        MappingProxyType({"mode": "residual", "base_controller": "cooperative"}),
        "valve-command residuals every 10 ms on the controller with the fixed gains"),
}
ALGOS = ("ppo", "sac", "td3")


@dataclass(frozen=True)
class FixedStudy:
    """One CMA-ES study of the fixed-gain baseline.

    Attributes
    ----------
    suite : str
        The suite it tunes on (a frozen suite, or a sample ``"train-proc-v0@N"``).
    budget, seed : int
    folder : str
        Its run folder under ``<benchmark folder>/fixed``.
    """

    suite: str
    budget: int
    seed: int
    folder: str

    @property
    def label(self) -> str:
        """``"cmaes-s<seed> on <suite>"``, how reports name it."""
        return f"cmaes-s{self.seed} on {self.suite}"


@dataclass(frozen=True)
class FixedPlan:
    """The CMA-ES studies of the fixed-gain baseline (as the tuner benchmark runs them):
    ``seeds`` on the plan's training suite with ``budget`` evaluations each, and, for a
    training suite CMA-ES cannot average over (a procedural one: no ``seeds``), ``extra``
    studies of (suite, budget, seeds) on fixed suites. The one with the lowest validation
    J is the baseline."""

    budget: int
    seeds: tuple[int, ...]
    extra: tuple[tuple[str, int, tuple[int, ...]], ...] = ()

    def studies(self, train_suite: str) -> list[FixedStudy]:
        """Every study, the training suite's first (in ``cmaes-s<seed>``), then the
        extra ones (in ``<suite>/cmaes-s<seed>``)."""
        own = [FixedStudy(train_suite, self.budget, s, f"cmaes-s{s}") for s in self.seeds]
        return own + [FixedStudy(suite, budget, s, f"{suite}/cmaes-s{s}")
                      for suite, budget, seeds in self.extra for s in seeds]


#: the agents' target: 10 % lower test J than the fixed gains (the residual and scheduling
#: agents; the amortised gain tuner of the procedural plans is judged against
#: :data:`TUNER_TARGET`)
DEFAULT_TARGET = 0.10
#: the amortised gain tuner's target on the procedural contexts: 8 % lower test J than the
#: fixed gains (about 60 % of what per-case gains chosen with hindsight win)
TUNER_TARGET = 0.08


@dataclass(frozen=True)
class AgentPlan:
    """One benchmark plan.

    Parameters
    ----------
    name : str
    train_suite, val_suite, test_suite : str
        Protocol suites: training episodes, checkpoint selection, reporting.
    tasks : tuple of str
        Keys of :data:`TASKS`.
    algos : tuple of str
    seeds : tuple of int
        Training seeds of every (task, algorithm).
    timesteps : Mapping[(task, algo), int]
        Environment steps (over all sub-envs) of each training.
    evaluations : int
        Validation evaluations per training (evenly spaced), the learning curve's points.
    fixed : FixedPlan
    hyperparams : Mapping[(task, algo), dict]
        Hyperparameter overrides on top of the YAML files.
    env_kwargs : Mapping[task, dict]
        Env arguments of a task beyond :data:`TASKS`' (e.g. the reward of the tuner).
    skip : frozenset of (task, algo)
        Pairs of the product ``tasks x algos`` the plan does not train.
    targets : Mapping[task, float]
        The improvement over the fixed gains an agent of the task is judged against, as a
        fraction of J (0.10: 10 % lower J); tasks not named: :data:`DEFAULT_TARGET`.
    """

    name: str
    train_suite: str
    val_suite: str
    test_suite: str
    tasks: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: tuple[int, ...]
    timesteps: MappingProxyType
    evaluations: int
    fixed: FixedPlan
    hyperparams: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    env_kwargs: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    skip: frozenset = frozenset()
    targets: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    def target(self, task: str) -> float:
        """The improvement over the fixed gains the agents of ``task`` are judged against."""
        return self.targets.get(task, DEFAULT_TARGET)

    def runs(self) -> list[tuple[str, str, int]]:
        """(task, algo, seed) of every training, in the order they run."""
        return [(t, a, s) for t in self.tasks for a in self.algos for s in self.seeds
                if (t, a) not in self.skip]

    def eval_freq(self, task: str, algo: str) -> int:
        """Environment steps between two validation evaluations."""
        return max(1, self.timesteps[(task, algo)] // self.evaluations)

    def overrides(self, task: str, algo: str) -> dict[str, Any]:
        """Hyperparameter overrides of (task, algo) on top of the YAML file."""
        return dict(self.hyperparams.get((task, algo), {}))


_FULL_STEPS = {
    ("scheduling", "ppo"): 200_000, ("scheduling", "sac"): 30_000,
    ("scheduling", "td3"): 30_000,
    ("tuning", "ppo"): 16_384, ("tuning", "sac"): 2_048, ("tuning", "td3"): 2_048,
    ("residual", "ppo"): 1_000_000, ("residual", "sac"): 30_000,
    ("residual", "td3"): 30_000,
}
#: a GainTuning-v0 step on train-proc-v0 is one whole episode of a fresh context (its
#: draw, about 20 ms, and its rollout, about 45 ms on one core): 16 384 PPO steps of
#: 5 seeds are an hour of one core, which is what the plan's 2-hour budget leaves them
_PROC_STEPS = {("tuning", "ppo"): 16_384, ("tuning", "sac"): 4_096,
               ("residual", "ppo"): 1_000_000}
_PROC_QUICK_STEPS = {("tuning", "ppo"): 64, ("tuning", "sac"): 64, ("residual", "ppo"): 2_048}
#: the contextual tuner of the procedural plans is rewarded by -log J: a relative
#: improvement counts alike on every case (with -J the cases of largest J, whose room is
#: smallest, would drive the gradient)
_LOG_REWARD = MappingProxyType({"tuning": {"reward": "log-cost"}})
_TUNER_TARGET = MappingProxyType({"tuning": TUNER_TARGET})
_QUICK_STEPS = {(t, a): (64 if t == "tuning" else 2_048) for t in TASKS for a in ALGOS}

PLANS: dict[str, AgentPlan] = {
    "full": AgentPlan(
        "full", "train-v0", "val-v0", "test-v0", tuple(TASKS), ALGOS, (0, 1, 2, 3, 4),
        MappingProxyType(_FULL_STEPS), 10, FixedPlan(1000, (0, 1, 2, 3, 4))),
    "quick": AgentPlan(
        "quick", "train-v0-quick", "val-v0-quick", "test-v0-quick", tuple(TASKS), ("ppo",),
        (0, 1), MappingProxyType(_QUICK_STEPS), 2, FixedPlan(32, (0, 1)),
        MappingProxyType({(t, "ppo"): {"n_steps": 64 if t != "tuning" else 4,
                                       "batch_size": 64 if t != "tuning" else 16}
                          for t in TASKS})),
    "proc": AgentPlan(
        "proc", "train-proc-v0", "val-v0", "test-v0", ("tuning", "residual"),
        ("ppo", "sac"), (0, 1, 2, 3, 4), MappingProxyType(_PROC_STEPS), 10,
        FixedPlan(1000, (), (("train-v0", 1000, (0, 1, 2, 3, 4)),
                             ("train-proc-v0@64", 300, (0, 1, 2)))),
        env_kwargs=_LOG_REWARD, skip=frozenset({("residual", "sac")}),
        targets=_TUNER_TARGET),
    "proc-quick": AgentPlan(
        "proc-quick", "train-proc-v0", "val-v0-quick", "test-v0-quick",
        ("tuning", "residual"), ("ppo", "sac"), (0, 1), MappingProxyType(_PROC_QUICK_STEPS),
        2, FixedPlan(16, (), (("train-v0-quick", 16, (0,)), ("train-proc-v0@4", 16, (0,)))),
        MappingProxyType({("tuning", "ppo"): {"n_steps": 4, "batch_size": 16},
                          ("tuning", "sac"): {"learning_starts": 16, "batch_size": 16},
                          ("residual", "ppo"): {"n_steps": 64, "batch_size": 64}}),
        env_kwargs=_LOG_REWARD, skip=frozenset({("residual", "sac")}),
        targets=_TUNER_TARGET),
}


def get_plan(name: str) -> AgentPlan:
    """The plan called ``name`` (``quick``, ``full``, ``proc`` or ``proc-quick``).

    Raises
    ------
    ValueError
        An unknown name, listing the valid ones.
    """
    if name not in PLANS:
        raise ValueError(unknown_choice("benchmark suite", name, PLANS))
    return PLANS[name]
