"""Train a stable-baselines3 agent on a PneumaGym environment, on rl-zoo3's conventions.

    python -m agents.train --env PneumaGym/GainScheduling-v0 --algo ppo
    python -m agents.train --env PneumaGym/GainScheduling-v0 --algo sac --seed 1 \\
        --timesteps 50000 --env-kwargs base_gains:runs/tuned/best_gains.json
    python -m agents.train --out runs/agents/GainScheduling-v0-ppo-0 --resume

Hyperparameters come from ``agents/hyperparams/<algo>.yml`` (rl-zoo3's format, one entry
per env id; ``--conf-file`` for another file, ``--hyperparams key:value`` to override a
key, ``--env-kwargs key:value`` to override an env argument). Training runs on the native
batched vector env (:func:`agents.sb3_vec.make_sb3_vec_env`) under ``VecMonitor`` and,
when the entry's ``normalize`` says so, ``VecNormalize``. Every ``--eval-freq`` env steps
the deterministic policy plays every case of ``--eval-suite`` (default ``val-v0``) once;
the validation J of each case (minus its episode return over the env's
``reward_scale``) goes to ``evaluations.csv``, and the best model is kept. Every
``--checkpoint-freq`` env steps a checkpoint (model, VecNormalize statistics, replay
buffer of SAC / TD3) lets ``--resume`` continue a killed run to the same total.

The run folder (``--out``, default ``runs/agents/<env>-<algo>-<seed>``) holds:

========================== =========================================================
``config.json``            the resolved :class:`TrainSpec` and hyperparameters
``model.zip``              the final model, ``vecnormalize.pkl`` its statistics
``best_model.zip``         the model of the lowest validation J,
                           ``best_vecnormalize.pkl`` its statistics, ``best.json``
                           its J and step
``evaluations.csv``        ``timesteps, wall_s, val_j_mean, j_<case>...`` per evaluation
``checkpoints/``           ``rl_model_<steps>_steps.zip`` (+ ``_vecnormalize_``,
                           ``_replay_buffer_`` pickles, a ``.json`` marker written last)
``result.json``            the :class:`TrainResult` of a finished run
``tensorboard/``           with ``--tensorboard``
========================== =========================================================

User errors (unknown id, bad value, nothing to resume, ...) exit with status 2 and a
one-line message.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from agents.baseline import (
    baseline_j,
    baseline_label,
    baseline_name,
    eval_env_kwargs,
    relative_change,
)
from agents.hyperparams import (
    ALGOS,
    HyperparamError,
    Resolved,
    check_model_kwargs,
    load_hyperparams,
    merge_env_kwargs,
    parse_overrides,
    resolve,
)
from pneuma_gym.toml_files import check_output_dir, read_text

#: the program name of the command line (in its usage and its error lines)
PROG = "python -m agents.train"
#: algorithms with a replay buffer (saved in every checkpoint)
OFF_POLICY = ("sac", "td3")
#: keys of the spec that may differ between a run and its resumption
RESUME_FREE = ("progress",)
#: complete checkpoints kept in ``checkpoints/`` (older ones are deleted)
KEEP_CHECKPOINTS = 2
CONFIG, RESULT, EVALUATIONS, BEST = "config.json", "result.json", "evaluations.csv", "best.json"
#: the largest seed: SB3 seeds numpy's legacy generator with it, which needs < 2**32
MAX_SEED = 2**32 - 1
#: the most training sub-envs (each is a row of the native vector env, evaluated at once)
MAX_N_ENVS = 1024
#: the most env steps of a training, and the largest evaluation and checkpoint period
#: (10**12 steps: about six years at 5000 steps/s)
MAX_TIMESTEPS = 10**12


class TrainError(ValueError):
    """A user error of training (one-line message): bad spec, nothing to resume, ..."""


@dataclass(frozen=True)
class TrainSpec:
    """What to train, where, and how to watch it.

    Parameters
    ----------
    env_id : str
        A PneumaGym id (:data:`pneuma_gym.envs.ENV_IDS`).
    algo : {"ppo", "sac", "td3"}
    seed : int
        Seeds the model (torch, numpy, action space) and the training envs (sub-env i:
        ``seed + i``); the same seed gives the same final parameters.
    timesteps : int or None
        Total env steps over all sub-envs; None for the entry's ``n_timesteps``.
    n_envs : int or None
        Training sub-envs; None for the entry's ``n_envs``.
    env_kwargs : mapping
        Env arguments merged over the entry's ``env_kwargs``.
    hyperparams : mapping
        Keys replacing the entry's (rl-zoo3's ``--hyperparams``).
    conf_file : Path or None
        A YAML file in rl-zoo3's format; None for ``agents/hyperparams/<algo>.yml``.
    eval_suite : str or None
        The suite of the evaluations (every case once per evaluation); None: none.
    eval_freq : int
        Env steps (total over the sub-envs) between evaluations: one at every multiple
        of it, and one at the end.
    checkpoint_freq : int
        Env steps between checkpoints (at every multiple of it).
    out : Path or None
        The run folder; None for ``runs/agents/<env name>-<algo>-<seed>``.
    tensorboard : bool
        Write tensorboard logs to ``out/tensorboard`` (needs the ``tb`` extra).
    progress : bool
        Show SB3's progress bar (tqdm + rich).

    Raises
    ------
    TrainError
        An unknown env id or algorithm, or a count < 1.
    """

    env_id: str
    algo: str
    seed: int = 0
    timesteps: int | None = None
    n_envs: int | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    conf_file: Path | None = None
    eval_suite: str | None = "val-v0"
    eval_freq: int = 10_000
    checkpoint_freq: int = 20_000
    out: Path | None = None
    tensorboard: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        from pneuma_gym.envs.registration import ENV_IDS
        from pneuma_gym.errors import unknown_choice

        if self.env_id not in ENV_IDS:
            raise TrainError(unknown_choice("env id", str(self.env_id), ENV_IDS))
        if self.algo not in ALGOS:
            raise TrainError(unknown_choice("algorithm", str(self.algo), ALGOS))
        for name in ("timesteps", "n_envs", "eval_freq", "checkpoint_freq"):
            value = getattr(self, name)
            if value is None and name in ("timesteps", "n_envs"):
                continue
            _check_count(name, value, 1, MAX_N_ENVS if name == "n_envs" else MAX_TIMESTEPS)
        _check_count("seed", self.seed, 0, MAX_SEED)
        for name in ("conf_file", "out"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str | Path):
                raise TrainError(f"{name} must be a path, got {value!r}")
            if value is not None and "\x00" in str(value):
                raise TrainError(f"{name} {str(value)!r} holds a NUL character")
        if self.eval_suite is not None:
            from pneuma_gym.errors import ParameterError
            from pneuma_gym.protocol import get_suite

            try:
                get_suite(self.eval_suite)
            except ParameterError as exc:
                raise TrainError(str(exc)) from None
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))
        object.__setattr__(self, "hyperparams", dict(self.hyperparams))
        if self.conf_file is not None:
            object.__setattr__(self, "conf_file", Path(self.conf_file))
        if self.out is None:
            name = f"{self.env_id.split('/')[-1]}-{self.algo}-{self.seed}"
            object.__setattr__(self, "out", Path("runs/agents") / name)
        else:
            object.__setattr__(self, "out", Path(self.out))

    @property
    def run_dir(self) -> Path:
        """The run folder (``out``)."""
        assert self.out is not None
        return self.out

    def to_json(self) -> dict[str, Any]:
        """The spec as JSON values (paths as strings; other objects by ``repr``)."""
        return json.loads(json.dumps(asdict(self), default=_json_default))

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TrainSpec:
        """The spec :meth:`to_json` wrote (unknown keys rejected)."""
        names = {f.name for f in fields(cls)}
        extra = sorted(set(data) - names)
        if extra:
            raise TrainError(f"unknown spec keys {extra}")
        missing = [k for k in ("env_id", "algo") if k not in data]
        if missing:
            raise TrainError(f"the spec lacks {', '.join(missing)}")
        kw = dict(data)
        for key in ("conf_file", "out"):
            if isinstance(kw.get(key), str):
                kw[key] = Path(kw[key])
        try:
            return cls(**kw)
        except TypeError as exc:  # a required key missing
            raise TrainError(f"spec: {exc}") from None


def _check_count(name: str, value: Any, lo: int, hi: int) -> None:
    """``value`` must be a whole number in [lo, hi]; else :class:`TrainError` naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise TrainError(f"{name} must be a whole number in [{lo}, {hi}], got {value!r}")


@dataclass(frozen=True)
class TrainResult:
    """What a training produced.

    Attributes
    ----------
    run_dir : Path
    wall_s : float
        Wall time of the training, s, over all its sessions (a resumed run adds its
        time to the checkpoint's), evaluations included.
    timesteps : int
        Env steps trained (the model's counter; PPO ends on a whole rollout, so it can
        exceed the spec's total).
    best_val_j : float or None
        The lowest validation J (mean over the eval suite's cases); None without
        evaluations.
    steps_per_s : float
        Env steps per wall second of the last session (evaluations included).
    start_timesteps : int
        The model's step counter when the last session began: 0, or the step of the
        checkpoint a resumed run continued from.
    base_val_j : float or None
        The validation J of the fixed controller the env works around (its base gains:
        :func:`agents.baseline.baseline_j`, named by
        :func:`agents.baseline.baseline_name`), the figure ``best_val_j`` is compared
        with; None without evaluations.
    """

    run_dir: Path
    wall_s: float
    timesteps: int
    best_val_j: float | None
    steps_per_s: float
    start_timesteps: int = 0
    base_val_j: float | None = None

    def summary(self, baseline: str = "base gains") -> str:
        """``best val J 2.5484 (base gains 2.6012, -2.0 %)``, or ``no evaluations``."""
        if self.best_val_j is None:
            return "no evaluations"
        if self.base_val_j is None:
            return f"best val J {self.best_val_j:.4f}"
        return (f"best val J {self.best_val_j:.4f} ({baseline} {self.base_val_j:.4f}, "
                f"{relative_change(self.best_val_j, self.base_val_j)})")

    def to_json(self) -> dict[str, Any]:
        """The result as JSON values."""
        return {**asdict(self), "run_dir": str(self.run_dir)}


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    return repr(value)


# --------------------------------------------------------------------------- resolving


def resolve_spec(spec: TrainSpec) -> tuple[dict[str, Any], Resolved]:
    """The hyperparameter entry of a spec with its overrides applied, raw and parsed.

    Returns
    -------
    raw : dict
        The entry as in the file, with ``spec.hyperparams``, ``spec.env_kwargs``,
        ``spec.timesteps`` and ``spec.n_envs`` applied (what ``config.json`` records).
    resolved : Resolved

    Raises
    ------
    TrainError
        Any :class:`~agents.hyperparams.HyperparamError`.
    """
    try:
        raw = load_hyperparams(spec.algo, spec.env_id, spec.conf_file, spec.hyperparams)
        raw = merge_env_kwargs(raw, spec.env_kwargs)
        if spec.timesteps is not None:
            raw["n_timesteps"] = spec.timesteps
        if spec.n_envs is not None:
            raw["n_envs"] = spec.n_envs
        r = resolve(raw, spec.algo)
        check_model_kwargs(spec.algo, r.model_kwargs)
    except HyperparamError as exc:
        raise TrainError(str(exc)) from None
    _check_count("n_timesteps", r.n_timesteps, 1, MAX_TIMESTEPS)
    _check_count("n_envs", r.n_envs, 1, MAX_N_ENVS)
    return raw, r


def check_env_kwargs(spec: TrainSpec, r: Resolved) -> None:
    """Build the training env with one sub-env (the same native vector env, arguments
    and seed) and close it: an argument the env rejects fails here, before the training
    envs, the model or any file of the run are made.

    Raises
    ------
    TrainError
        An env argument the env rejects (unknown, wrong type, out of range, a missing or
        malformed ``base_gains`` file, ...), naming it.
    """
    from agents.sb3_vec import make_sb3_vec_env

    with _env_errors():
        make_sb3_vec_env(spec.env_id, n_envs=1, seed=spec.seed, **r.env_kwargs).close()


def _check_optional_packages(spec: TrainSpec) -> None:
    if spec.tensorboard:
        try:
            from torch.utils.tensorboard import SummaryWriter  # noqa: F401
        except ImportError:
            raise TrainError("--tensorboard needs the tensorboard package: "
                             "pip install -e '.[tb]'") from None
    if spec.progress:
        try:
            import rich  # noqa: F401
            import tqdm  # noqa: F401
        except ImportError:
            raise TrainError("the progress bar needs tqdm and rich (pip install -e "
                             "'.[rl]'); or pass --no-progress") from None


# --------------------------------------------------------------------------- envs


def make_train_env(spec: TrainSpec, r: Resolved, vecnormalize: Path | None = None) -> Any:
    """The training env: native vector env, ``VecMonitor``, ``VecNormalize`` if asked.

    Parameters
    ----------
    spec : TrainSpec
    r : Resolved
    vecnormalize : Path or None
        Statistics to load (a resumed run) instead of fresh ones.

    Raises
    ------
    TrainError
        An env argument the env rejects.
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.sb3_vec import make_sb3_vec_env

    with _env_errors():
        venv = make_sb3_vec_env(spec.env_id, n_envs=r.n_envs, seed=spec.seed, **r.env_kwargs)
    venv = VecMonitor(venv)
    if vecnormalize is not None:
        venv = VecNormalize.load(str(vecnormalize), venv)
    elif r.normalize:
        venv = VecNormalize(venv, **r.normalize_kwargs)
    return venv


def make_eval_env(spec: TrainSpec, r: Resolved) -> Any:
    """The evaluation env: one sub-env per case of ``spec.eval_suite`` (each pinned to its
    case), ``VecMonitor`` and, with normalisation, a non-training ``VecNormalize``
    without reward normalisation (EvalCallback copies the training statistics)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.sb3_vec import make_suite_vec_env

    assert spec.eval_suite is not None
    with _env_errors():
        venv = make_suite_vec_env(spec.env_id, spec.eval_suite,
                                  **eval_env_kwargs(r.env_kwargs))
    venv = VecMonitor(venv)
    if r.normalize:
        venv = VecNormalize(venv, **{**r.normalize_kwargs, "training": False,
                                     "norm_reward": False})
    return venv


@contextmanager
def _env_errors() -> Iterator[None]:
    """Turns the env constructors' argument errors into :class:`TrainError`."""
    from pneuma_gym.errors import ParameterError, ScenarioError

    try:
        yield
    except (ParameterError, ScenarioError, ValueError, TypeError, OSError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrainError(f"env argument: {first}") from None


# --------------------------------------------------------------------------- callbacks


def _callbacks() -> tuple[type, type, type, type]:
    """The callback classes (defined on first use: they subclass SB3's)."""
    global _CALLBACKS
    if _CALLBACKS is None:
        _CALLBACKS = _define_callbacks()
    return _CALLBACKS


_CALLBACKS: tuple[type, type, type, type] | None = None


def _define_callbacks() -> tuple[type, type, type, type]:
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CheckpointCallback,
        EvalCallback,
        ProgressBarCallback,
    )

    class SuiteEvalCallback(EvalCallback):
        """EvalCallback on a suite env: every case once, at every multiple of ``every``
        env steps; each evaluation appends a row to ``evaluations.csv``.

        The per-case J is minus the case's episode return over ``reward_scale``
        (return = -reward_scale * J), in case order (sub-env i plays case i).
        """

        def __init__(self, eval_env: Any, case_ids: Sequence[str], every: int,
                     run_dir: Path, reward_scale: float, clock: _Clock,
                     best: dict[str, Any] | None, done_evals: int,
                     on_new_best: BaseCallback, base_j: float | None = None) -> None:
            super().__init__(eval_env, callback_on_new_best=on_new_best,
                             n_eval_episodes=len(case_ids), eval_freq=1, log_path=None,
                             best_model_save_path=str(run_dir), deterministic=True,
                             verbose=0, warn=True)
            self.case_ids = tuple(case_ids)
            self.every = every
            self.run_dir = run_dir
            self.reward_scale = reward_scale
            self.clock = clock
            self.done_evals = done_evals
            self.best = best
            if best is not None:
                self.best_mean_reward = -best["val_j"] * reward_scale
            self.returns: list[float | None] = []
            self.last_eval_timesteps = -1
            self.base_j = base_j

        def case_j(self) -> list[float]:
            """J per case of the evaluation that just ran (in case order)."""
            return [-float(r) / self.reward_scale for r in self.returns]  # type: ignore[arg-type]

        def _log_success_callback(self, locals_: dict[str, Any],
                                  globals_: dict[str, Any]) -> None:
            super()._log_success_callback(locals_, globals_)
            if locals_["done"]:
                i = locals_["i"]
                self.returns[i] = float(locals_["current_rewards"][i])

        def _on_step(self) -> bool:
            due = self.num_timesteps // self.every
            if due <= self.done_evals:
                return True
            self.done_evals = due
            return self.evaluate()

        def evaluate(self) -> bool:
            """Evaluate now (whatever the step), log the row, keep the best model."""
            self.returns = [None] * len(self.case_ids)
            previous_best = self.best_mean_reward
            go_on = super()._on_step()  # eval_freq 1: always evaluates
            self.last_eval_timesteps = self.num_timesteps
            if any(r is None for r in self.returns):
                raise RuntimeError("an evaluation case did not finish its episode")
            j = self.case_j()
            j_mean = sum(j) / len(j)
            self.logger.record("eval/val_j_mean", j_mean)
            append_evaluation(self.run_dir, self.num_timesteps, self.clock.wall_s(), j)
            improved = self.best_mean_reward > previous_best
            vs = ("" if self.base_j is None else
                  f" (base gains {self.base_j:.4f}, {relative_change(j_mean, self.base_j)})")
            mark = ", the best so far" if improved else ""
            print(f"eval at {self.num_timesteps:,} steps: val J {j_mean:.4f}{vs}{mark}",
                  flush=True)
            return go_on

    class SaveBestCallback(BaseCallback):
        """On a new best model (rl-zoo3's SaveVecNormalizeCallback pattern): its
        VecNormalize statistics beside it and ``best.json`` (J, step, wall time)."""

        def __init__(self, run_dir: Path) -> None:
            super().__init__()
            self.run_dir = run_dir

        def _on_step(self) -> bool:
            parent = self.parent
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(str(self.run_dir / "best_vecnormalize.pkl"))
            j = parent.case_j()
            val_j = sum(j) / len(j)
            parent.best = {"val_j": val_j, "timesteps": int(self.num_timesteps),
                           "wall_s": parent.clock.wall_s()}
            _write_json(self.run_dir / BEST, parent.best)
            return True

    class GridCheckpointCallback(CheckpointCallback):
        """CheckpointCallback at every multiple of ``every`` env steps (also after a
        resume), with the replay buffer and VecNormalize; a ``.json`` marker written
        last makes a checkpoint complete; only the newest ``KEEP_CHECKPOINTS`` stay."""

        def __init__(self, every: int, path: Path, clock: _Clock, done: int) -> None:
            super().__init__(save_freq=1, save_path=str(path), name_prefix="rl_model",
                             save_replay_buffer=True, save_vecnormalize=True)
            self.every = every
            self.clock = clock
            self.done = done

        def _on_step(self) -> bool:
            due = self.num_timesteps // self.every
            if due <= self.done:
                return True
            self.done = due
            super()._on_step()
            marker = Path(self._checkpoint_path(extension="json"))
            _write_json(marker, {"timesteps": int(self.num_timesteps),
                                 "wall_s": self.clock.wall_s()})
            for old in complete_checkpoints(Path(self.save_path))[KEEP_CHECKPOINTS:]:
                for f in Path(self.save_path).glob(f"rl_model_*{old}_steps.*"):
                    f.unlink(missing_ok=True)
            return True

    class StepsProgressBar(ProgressBarCallback):
        """SB3's progress bar with the steps this session will really run as its total
        (:func:`planned_timesteps`), not the requested ones."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = total

        def _on_training_start(self) -> None:
            from stable_baselines3.common import callbacks

            self.pbar = callbacks.tqdm(total=self.total)

    return SuiteEvalCallback, SaveBestCallback, GridCheckpointCallback, StepsProgressBar


class _Clock:
    """Wall seconds of a training over its sessions: an offset plus this session's."""

    def __init__(self, offset: float = 0.0) -> None:
        self.offset = offset
        self.start = time.perf_counter()

    def wall_s(self) -> float:
        return self.offset + time.perf_counter() - self.start


def _write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (a temporary file renamed over the target)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
    os.replace(tmp, path)


# --------------------------------------------------------------------------- run files


def complete_checkpoints(folder: Path) -> list[int]:
    """Step counts of the complete checkpoints in ``folder`` (marker written), newest
    first."""
    steps = []
    for marker in folder.glob("rl_model_*_steps.json"):
        middle = marker.name[len("rl_model_"):-len("_steps.json")]
        if middle.isdigit() and (folder / f"rl_model_{middle}_steps.zip").is_file():
            steps.append(int(middle))
    return sorted(steps, reverse=True)


def evaluation_header(case_ids: Sequence[str]) -> list[str]:
    """The columns of ``evaluations.csv``."""
    return ["timesteps", "wall_s", "val_j_mean", *(f"j_{c}" for c in case_ids)]


def append_evaluation(run_dir: Path, timesteps: int, wall_s: float,
                      per_case_j: Sequence[float]) -> None:
    """Append one evaluation to ``evaluations.csv`` (the header is already there)."""
    row = [int(timesteps), f"{wall_s:.3f}", repr(sum(per_case_j) / len(per_case_j)),
           *(repr(float(j)) for j in per_case_j)]
    with (run_dir / EVALUATIONS).open("a", newline="") as f:
        csv.writer(f).writerow(row)


def read_evaluations(run_dir: str | Path) -> list[dict[str, float]]:
    """The rows of a run's ``evaluations.csv`` as dicts of floats (empty without one)."""
    path = Path(run_dir) / EVALUATIONS
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _start_evaluations(run_dir: Path, case_ids: Sequence[str], upto: int | None) -> int:
    """A fresh ``evaluations.csv`` (``upto`` None), or the existing one cut after step
    ``upto`` (a resume drops the evaluations of the steps it trains again); returns the
    step of its last evaluation kept (-1: none)."""
    path = run_dir / EVALUATIONS
    header = evaluation_header(case_ids)
    rows: list[list[str]] = []
    if upto is not None and path.is_file():
        with path.open(newline="") as f:
            reader = csv.reader(f)
            old_header = next(reader, None)
            if old_header is not None and old_header != header:
                raise TrainError(f"{path} has other columns than this run's evaluations")
            rows = [row for row in reader if row and int(row[0]) <= upto]
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)
    return int(rows[-1][0]) if rows else -1


def config_record(spec: TrainSpec, raw: Mapping[str, Any]) -> dict[str, Any]:
    """What ``config.json`` holds: the spec and the resolved hyperparameter entry."""
    import stable_baselines3

    return json.loads(json.dumps({
        "spec": spec.to_json(), "hyperparams": dict(raw),
        "conf_file": str(spec.conf_file) if spec.conf_file else f"agents/hyperparams/"
                                                                f"{spec.algo}.yml",
        "versions": {"stable_baselines3": stable_baselines3.__version__},
    }, default=_json_default))


def suite_records(spec: TrainSpec, r: Resolved) -> dict[str, dict[str, Any]]:
    """What ``config.json`` records of the suite files the run uses (the env's ``suite``
    and ``spec.eval_suite``): name -> :func:`pneuma_gym.protocol.suite_provenance`
    (fingerprint and the SHA-256 of each file). Registered suites are frozen by their
    names and are not recorded.

    Raises
    ------
    TrainError
        A suite file that cannot be read (one line naming the file, case and field).
    """
    from pneuma_gym import protocol
    from pneuma_gym.errors import ParameterError

    names = [r.env_kwargs.get("suite"), spec.eval_suite]
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        if protocol.is_suite_file(name) and name not in out:
            try:
                out[name] = protocol.suite_provenance(name)
            except ParameterError as exc:
                raise TrainError(str(exc)) from None
    return out


def _check_suites_unchanged(run: Path, saved: Mapping[str, Any]) -> None:
    """Refuse to resume a run whose suite files have changed since it started."""
    from pneuma_gym import protocol
    from pneuma_gym.errors import ParameterError

    for name, record in (saved.get("suites") or {}).items():
        try:
            protocol.check_unchanged(name, record, f"the run in {run} started")
        except ParameterError as exc:
            raise TrainError(f"cannot resume {run}: {exc}") from None


def load_config(run_dir: str | Path) -> dict[str, Any]:
    """A run's ``config.json``.

    Raises
    ------
    TrainError
        No such file.
    """
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise TrainError(f"{run_dir} has no {CONFIG} (not a run folder of agents.train)")
    text = read_text(path, "run config", TrainError)
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        raise TrainError(f"{path} is not valid JSON (not written by agents.train?)") from None
    if not isinstance(data, dict) or not isinstance(data.get("spec"), dict) or not \
            isinstance(data.get("hyperparams"), dict):
        raise TrainError(f"{path} lacks the 'spec' and 'hyperparams' of agents.train")
    return data


def _config_differences(saved: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    diffs = []
    for part in ("spec", "hyperparams"):
        a, b = saved.get(part, {}), now.get(part, {})
        for key in sorted(set(a) | set(b)):
            if part == "spec" and key in RESUME_FREE:
                continue
            if a.get(key) != b.get(key):
                diffs.append(f"{key}: {a.get(key)!r} -> {b.get(key)!r}")
    return diffs


# --------------------------------------------------------------------------- training


def _algo_class(algo: str) -> type:
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def _action_noise(r: Resolved, n_actions: int) -> Any:
    if r.noise is None:
        return None
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    kind, std = r.noise
    cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(n_actions), sigma=std * np.ones(n_actions))


def finished_result(run_dir: Path) -> TrainResult | None:
    """The :class:`TrainResult` of a finished run (its ``result.json``); None if unfinished."""
    path = Path(run_dir) / RESULT
    if not path.is_file():
        return None
    data = json.loads(read_text(path, "run result", TrainError))
    return TrainResult(**{**data, "run_dir": Path(data["run_dir"])})


def _finished_where(spec: TrainSpec, result: TrainResult) -> str:
    """Where a finished run's results are and how to train longer (one sentence each)."""
    run = result.run_dir
    files = [f for f in (RESULT, "best_model.zip", "model.zip", EVALUATIONS)
             if (run / f).is_file()]
    return (f"It trained {result.timesteps:,} steps, "
            f"{result.summary(baseline_label(spec.env_id))}; its results are in {run} "
            f"({', '.join(files)}; python -m agents.evaluate {run} tests it). --resume only "
            "continues an unfinished run to its total: to train longer, start a new run "
            "with a larger --timesteps and another --out.")


def planned_timesteps(model: Any, total: int) -> tuple[int, int | None]:
    """The step counter at which ``model.learn`` to ``total`` steps really ends.

    SB3 collects whole rollouts before it checks the total: PPO ``n_steps`` steps of
    every sub-env (``n_steps * n_envs`` env steps), SAC and TD3 ``train_freq`` steps of
    every sub-env, so a training ends at the first whole rollout at or past ``total``.

    Parameters
    ----------
    model : stable_baselines3 algorithm
        Set up, its step counter at the start of the session (``num_timesteps``).
    total : int
        The requested total env steps (over all sub-envs, counted from 0).

    Returns
    -------
    end : int
        The step counter after training (``num_timesteps`` if nothing is left); the
        requested ``total`` when the rollout length is not a number of steps
        (``train_freq`` in episodes).
    per : int or None
        Env steps per rollout; None if it is not a fixed number.
    """
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.common.type_aliases import TrainFrequencyUnit

    start = int(model.num_timesteps)
    if isinstance(model, OnPolicyAlgorithm):
        per: int | None = int(model.n_steps) * int(model.n_envs)
    elif model.train_freq.unit == TrainFrequencyUnit.STEP:
        per = int(model.train_freq.frequency) * int(model.n_envs)
    else:
        per = None
    if total <= start:
        return start, per
    if per is None:
        return total, None
    return start + -(-(total - start) // per) * per, per


def _resume_seed(seed: int, timesteps: int) -> int:
    """The seed of a session resumed at ``timesteps`` (deterministic, not the first's)."""
    import numpy as np

    return int(np.random.SeedSequence([seed, timesteps]).generate_state(1)[0] >> 1)


def train(spec: TrainSpec, resume: bool = False) -> TrainResult:
    """Train an agent as ``spec`` says; with ``resume``, continue its last checkpoint.

    Parameters
    ----------
    spec : TrainSpec
    resume : bool
        Continue the run in ``spec.out`` from its newest complete checkpoint (model,
        VecNormalize statistics, replay buffer, timestep counter) to the same total.
        The saved ``config.json`` must match ``spec`` and the resolved hyperparameters
        (``progress`` may differ). Evaluations after the checkpoint's step are dropped
        from ``evaluations.csv`` (they are trained again); the best model so far stays.
        A finished run is not trained again: its result is returned.

    Returns
    -------
    TrainResult

    Raises
    ------
    TrainError
        Bad hyperparameters or env arguments; a run folder that already holds a run
        (without ``resume``); nothing to resume or a saved config that differs (with).
    """
    run = check_output_dir(spec.run_dir, "--out", TrainError)
    raw, r = resolve_spec(spec)
    config = config_record(spec, raw)
    suites = suite_records(spec, r)
    if suites:
        config["suites"] = suites
    checkpoint: dict[str, Any] | None = None
    if resume:
        saved = load_config(run) if (run / CONFIG).is_file() else None
        if saved is None:
            raise TrainError(f"nothing to resume: {run} has no {CONFIG}")
        diffs = _config_differences(saved, config)
        finished = finished_result(run)
        if finished is not None and diffs:
            raise TrainError(f"cannot resume {run}: it is finished, and the saved config differs ("
                             + "; ".join(diffs) + "). " + _finished_where(spec, finished))
        if diffs:
            raise TrainError(f"cannot resume {run}: the saved config differs ("
                             + "; ".join(diffs) + ")")
        _check_suites_unchanged(run, saved)
        if finished is not None:
            print(f"{run} is finished: nothing left to train. "
                  + _finished_where(spec, finished), flush=True)
            return finished
        steps = complete_checkpoints(run / "checkpoints")
        if not steps:
            raise TrainError(f"nothing to resume: {run} has no complete checkpoint yet "
                             f"(one every {spec.checkpoint_freq} steps)")
        checkpoint = json.loads(
            (run / "checkpoints" / f"rl_model_{steps[0]}_steps.json").read_text())
    elif (run / CONFIG).is_file():
        finished = finished_result(run)
        if finished is not None:
            raise TrainError(f"{run} holds a finished run. " + _finished_where(spec, finished))
        raise TrainError(f"{run} already holds an unfinished run; pass --resume to continue "
                         "it, or choose another --out")
    _check_optional_packages(spec)
    check_env_kwargs(spec, r)
    import agents

    if agents.OMP_POLICY_LATE:
        import warnings

        warnings.warn("torch or numba's OpenMP pool was loaded before agents: their idle "
                      "threads spin and can slow training many times over; import agents "
                      "first or set OMP_WAIT_POLICY=PASSIVE", RuntimeWarning, stacklevel=2)

    import numpy as np
    import torch

    # one thread: PPO on GainScheduling-v0 with 16 envs ran at 4500 env steps/s with one,
    # 3600 with two (another job on the machine); no measurable difference on an idle one
    torch.set_num_threads(1)
    ckpt_dir = run / "checkpoints"
    ckpt_vn = None
    if checkpoint is not None:
        ckpt_vn = ckpt_dir / f"rl_model_vecnormalize_{checkpoint['timesteps']}_steps.pkl"
        if not r.normalize:
            ckpt_vn = None
        elif not ckpt_vn.is_file():
            raise TrainError(f"checkpoint {checkpoint['timesteps']} lacks its VecNormalize "
                             "statistics")
    venv = make_train_env(spec, r, ckpt_vn)
    eval_env = make_eval_env(spec, r) if spec.eval_suite else None
    cls = _algo_class(spec.algo)
    tb = str(run / "tensorboard") if spec.tensorboard else None
    if checkpoint is None:
        kw = dict(r.model_kwargs)
        noise = _action_noise(r, int(np.prod(venv.action_space.shape)))
        if noise is not None:
            kw["action_noise"] = noise
        try:
            model = cls(r.policy, venv, seed=spec.seed, device="cpu", verbose=0,
                        tensorboard_log=tb, **kw)
        except (TypeError, ValueError, AssertionError, KeyError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise TrainError(f"{spec.algo}: {first}") from None
    else:
        n = checkpoint["timesteps"]
        model = cls.load(str(ckpt_dir / f"rl_model_{n}_steps.zip"), env=venv, device="cpu",
                         tensorboard_log=tb)
        model.set_random_seed(_resume_seed(spec.seed, n))
        buffer = ckpt_dir / f"rl_model_replay_buffer_{n}_steps.pkl"
        if spec.algo in OFF_POLICY:
            if not buffer.is_file():
                raise TrainError(f"checkpoint {n} lacks its replay buffer")
            model.load_replay_buffer(str(buffer))
    run.mkdir(parents=True, exist_ok=True)
    if checkpoint is None:  # only now: a spec the env or the model rejects leaves no run
        _write_json(run / CONFIG, config)
    clock = _Clock(0.0 if checkpoint is None else float(checkpoint["wall_s"]))
    every_eval = spec.eval_freq
    SuiteEval, SaveBest, GridCheckpoint, ProgressBar = _callbacks()
    evals = None
    base_j: float | None = None
    start_steps = int(model.num_timesteps)
    if eval_env is not None:
        from pneuma_gym.protocol import get_suite

        case_ids = get_suite(spec.eval_suite).case_ids
        last_eval = _start_evaluations(run, case_ids,
                                       None if checkpoint is None else start_steps)
        best = None
        if checkpoint is not None and (run / BEST).is_file():
            best = json.loads((run / BEST).read_text())
        with _env_errors():
            base_j = float(np.mean(baseline_j(spec.env_id, r.env_kwargs, spec.eval_suite)))
        print(f"{spec.eval_suite}, {baseline_name(spec.env_id, r.env_kwargs)}: val J "
              f"{base_j:.4f} (mean over its {len(case_ids)} cases), the reference of every "
              "evaluation below", flush=True)
        evals = SuiteEval(eval_env, case_ids, every_eval, run,
                          float(r.env_kwargs.get("reward_scale", 1.0)), clock, best,
                          start_steps // every_eval, SaveBest(run), base_j)
        # a run killed after its final evaluation and checkpoint (before result.json)
        # resumes with nothing to train: its final evaluation is not made twice
        evals.last_eval_timesteps = last_eval
    ckpt = GridCheckpoint(spec.checkpoint_freq, ckpt_dir, clock,
                          start_steps // spec.checkpoint_freq)
    end, per = planned_timesteps(model, r.n_timesteps)
    if end != max(r.n_timesteps, start_steps):
        print(f"training to {end:,} steps: SB3 ends on whole rollouts of {per:,} steps "
              f"({model.n_envs} sub-envs x {per // model.n_envs}), so the requested "
              f"{r.n_timesteps:,} rounds up by {end - r.n_timesteps:,}", flush=True)
    elif per is None and r.n_timesteps > start_steps:
        print(f"{spec.algo} collects whole episodes (train_freq in episodes), so it may "
              f"train past the requested {r.n_timesteps:,} steps", flush=True)
    bar = ProgressBar(end - start_steps) if spec.progress else None
    callbacks = [c for c in (evals, ckpt, bar) if c is not None]
    remaining = r.n_timesteps - start_steps
    session = time.perf_counter()
    # also with nothing left (a run killed while saving its end): learn(0) sets up the
    # callbacks and the logger for the final evaluation
    model.learn(total_timesteps=max(remaining, 0), callback=callbacks,
                reset_num_timesteps=checkpoint is None, progress_bar=False,
                tb_log_name=spec.algo)
    if evals is not None and evals.last_eval_timesteps != model.num_timesteps:
        evals.num_timesteps = model.num_timesteps
        evals.n_calls += 1
        evals.evaluate()
    session_s = time.perf_counter() - session
    model.save(str(run / "model.zip"))
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(run / "vecnormalize.pkl"))
    result = TrainResult(
        run_dir=run, wall_s=clock.wall_s(), timesteps=int(model.num_timesteps),
        best_val_j=None if evals is None or evals.best is None else evals.best["val_j"],
        steps_per_s=(model.num_timesteps - start_steps) / max(session_s, 1e-9),
        start_timesteps=start_steps, base_val_j=base_j)
    _write_json(run / RESULT, result.to_json())
    venv.close()
    if eval_env is not None:
        eval_env.close()
    return result


# --------------------------------------------------------------------------- CLI


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m agents.train`` (every default None: "not given")."""
    from pneuma_gym.envs.registration import ENV_IDS

    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", choices=ENV_IDS, default=None,
                   help="env id (default PneumaGym/GainScheduling-v0)")
    p.add_argument("--algo", choices=ALGOS, default=None, help="algorithm (default ppo)")
    p.add_argument("--seed", type=int, default=None, help="seed (default 0)")
    p.add_argument("--timesteps", type=int, default=None,
                   help="total env steps (default: n_timesteps of the entry)")
    p.add_argument("--n-envs", type=int, default=None,
                   help="training sub-envs (default: n_envs of the entry)")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help="env arguments over the entry's env_kwargs, e.g. suite:train-v0 "
                        "base_gains:runs/tuned/best_gains.json")
    p.add_argument("--hyperparams", nargs="+", default=None, metavar="KEY:VALUE",
                   help="hyperparameters over the entry's, e.g. n_steps:128 "
                        "learning_rate:lin_1e-3")
    p.add_argument("--conf-file", type=Path, default=None,
                   help="YAML in rl-zoo3's format (default agents/hyperparams/<algo>.yml)")
    p.add_argument("--eval-suite", default=None,
                   help="suite of the evaluations (default val-v0; 'none': no evaluation)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="env steps between evaluations (default 10000)")
    p.add_argument("--checkpoint-freq", type=int, default=None,
                   help="env steps between checkpoints (default 20000)")
    p.add_argument("--out", type=Path, default=None,
                   help="run folder (default runs/agents/<env>-<algo>-<seed>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint (the flags "
                        "not given are taken from its config.json)")
    p.add_argument("--tensorboard", action="store_true", default=None,
                   help="tensorboard logs in <out>/tensorboard (needs the tb extra)")
    p.add_argument("--no-progress", dest="progress", action="store_false", default=None,
                   help="no progress bar")
    return p


#: CLI destination -> TrainSpec field
_CLI_FIELDS = {"env": "env_id", "algo": "algo", "seed": "seed", "timesteps": "timesteps",
               "n_envs": "n_envs", "env_kwargs": "env_kwargs", "hyperparams": "hyperparams",
               "conf_file": "conf_file", "eval_suite": "eval_suite",
               "eval_freq": "eval_freq", "checkpoint_freq": "checkpoint_freq",
               "out": "out", "tensorboard": "tensorboard", "progress": "progress"}


def spec_from_args(args: argparse.Namespace) -> TrainSpec:
    """The spec of parsed arguments; with ``--resume`` the flags not given come from the
    run's ``config.json`` (so ``--out DIR --resume`` alone continues a run).

    Raises
    ------
    TrainError
        A bad ``key:value`` or value; ``--resume`` with neither ``--out`` nor the flags
        that name the default run folder.
    """
    given: dict[str, Any] = {}
    for dest, name in _CLI_FIELDS.items():
        value = getattr(args, dest)
        if value is None:
            continue
        if dest in ("env_kwargs", "hyperparams"):
            try:
                value = parse_overrides(value)
            except HyperparamError as exc:
                raise TrainError(f"--{dest.replace('_', '-')}: {exc}") from None
        if dest == "eval_suite" and value.lower() == "none":
            value = None
        given[name] = value
    base: dict[str, Any] = {"env_id": "PneumaGym/GainScheduling-v0", "algo": "ppo"}
    if args.resume:
        out = given.get("out")
        if out is None:
            out = TrainSpec(**{**base, **{k: v for k, v in given.items()
                                          if k in ("env_id", "algo", "seed")}}).run_dir
        if (Path(out) / CONFIG).is_file():
            base = dict(load_config(out)["spec"])
            base.pop("progress", None)
    return TrainSpec.from_json({**base, **given})


def main(argv: list[str] | None = None) -> int:
    """Train (or resume) an agent from the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        0, or 2 for a user error (one line on stderr).
    """
    args = build_parser().parse_args(argv)
    try:
        spec = spec_from_args(args)
        result = train(spec, resume=args.resume)
    except TrainError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(f"trained {spec.algo} on {spec.env_id}: {result.timesteps:,} steps in "
          f"{result.wall_s:.1f} s ({result.steps_per_s:.0f} steps/s in its last session); "
          f"{result.summary(baseline_label(spec.env_id))}; run folder {result.run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["TrainError", "TrainResult", "TrainSpec", "main", "read_evaluations",
           "resolve_spec", "train"]
