"""One dataclass is the source of the command-line flags and of the TOML config keys.

Every field becomes ``--field-name`` on the command line and ``field_name`` in a TOML file
(``--config run.toml``); flags given on the command line override the file. Every run
writes its resolved config beside its outputs (``config.toml``), which is itself a valid
``--config`` file.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from pneuma_gym.controllers.gains import CONTROLLERS, LAYOUTS
from pneuma_gym.errors import unknown_choice
from pneuma_gym.plant import Solver
from pneuma_gym.toml_files import read_toml

OPTIMIZERS = ("cmaes", "de", "nelder-mead", "tpe", "random", "nsga2")

#: one line per optimiser (``pneuma-tune list optimizers``)
OPTIMIZER_DESCRIPTIONS: dict[str, str] = {
    "cmaes": "CMA-ES (the cma package); --restarts for IPOP restarts; the default",
    "de": "differential evolution (scipy), vectorised over the batch",
    "nelder-mead": "bounded Nelder-Mead simplex (scipy); local polish, may stop early",
    "tpe": "tree-structured Parzen estimator (optuna); several processes can share a study",
    "random": "uniform random search (optuna); a baseline, shareable like tpe",
    "nsga2": "NSGA-II (optuna), two objectives: tracking vs synchronisation (pareto.csv)",
}

#: fields that say how long, by whom and where a run is executed, not what it tunes: an
#: ``--out`` folder resumed with other values of these is the same run
#: (:mod:`tuning.run_folder`). ``budget`` may grow (the study continues) or shrink (the
#: outputs are rewritten from the trials there); ``worker`` is the number of one of the
#: processes sharing a study; ``out`` may differ for a folder that was moved. Every other
#: field is a *setting*: it changes the objective or the search, so a folder holding
#: another value is refused unless ``--force``.
RUN_KEYS: tuple[str, ...] = ("budget", "worker", "workers", "dask_scheduler", "dask_timeout",
                             "out", "progress", "figures")

#: the measured speed-up of ``--fast`` (benchmarks/bench_fast.py; README "Gain search"
#: holds the figures; tests/test_tune_ux.py checks that both say the same), quoted
#: in ``--help``
FAST_SPEEDUP = "19 % less time per evaluation"

#: the largest value of each count flag. ``seed``: CMA-ES seeds itself with seed * 100 +
#: restart + 1, which numpy's legacy seeding needs below 2**32 (a round number well
#: inside). The others: beyond them a run would take years or fill the memory (a batch
#: is evaluated at once; n_plants randomised plants per candidate; every CMA-ES restart
#: doubles the population) rather than finish.
MAXIMA: dict[str, int] = {"seed": 10_000_000, "budget": 10_000_000, "batch": 10_000,
                          "n_plants": 1000, "restarts": 10}


class ConfigError(ValueError):
    """A bad flag or config value (the CLI prints it and exits with status 2)."""


class ClusterError(RuntimeError):
    """A batch the Dask cluster could not evaluate: no scheduler with a worker for
    ``--dask-timeout`` s in total, or candidates that killed every worker evaluating them
    (the CLI prints it and exits with status 1; the study can be resumed)."""


def check_fields(cfg: Any) -> None:
    """Check every field of a config dataclass against its metadata: its type, its
    ``choices`` and ``min``, finite numbers, counts within :data:`MAXIMA`, no NUL in a text.

    Raises
    ------
    ConfigError
        Naming the flag, the value and what it must be.
    """
    import math

    for f in fields(cfg):
        v = getattr(cfg, f.name)
        flag = f"--{_flag(f.name)}"
        if not _has_type(v, str(f.type)):
            raise ConfigError(f"{flag} = {v!r} has the wrong type (expected {f.type})")
        choices = f.metadata.get("choices")
        if choices and v not in choices:
            raise ConfigError(unknown_choice(flag, str(v), choices))
        lo = f.metadata.get("min")
        if lo is not None and not isinstance(v, bool) and v < lo:
            raise ConfigError(f"{flag} = {v} must be >= {lo}")
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        flag = f"--{_flag(f.name)}"
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{flag} = {v} must be a finite number")
        if f.name in MAXIMA and not 0 <= v <= MAXIMA[f.name]:
            raise ConfigError(f"{flag} = {v} must be in [0, {MAXIMA[f.name]}]"
                              if v < 0 else f"{flag} = {v} must be <= {MAXIMA[f.name]}")
        for text in (v if isinstance(v, list) else [v]):
            if isinstance(text, str) and "\x00" in text:
                raise ConfigError(f"{flag} {text!r} holds a NUL character")


def _opt(default: Any, help_text: str, choices: tuple[str, ...] | None = None,
         minimum: float | None = None, repeat: bool = False) -> Any:
    meta = {"help": help_text, "choices": choices, "min": minimum, "repeat": repeat}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class TuneConfig:
    """Settings of one tuning run (see ``pneuma-tune run --help``)."""

    controller: str = _opt("cooperative", "controller to tune", CONTROLLERS)
    layout: str = _opt("shared", "gain layout", LAYOUTS)
    scenarios: list[str] = _opt(["paper-heave"], "scenario names or files (costs averaged)")  # noqa: RUF009
    plant: str = _opt("paper-rig", "plant preset or TOML file")
    suite: str = _opt("", "tune on the cases of a benchmark suite (e.g. train-v0; see "
                          "docs/benchmark-protocol.md) instead of --scenarios, --plant and "
                          "--n-plants (default: none)")
    n_plants: int = _opt(0, "robust tuning over this many randomised plants (0: nominal)",
                         minimum=0)
    optimizer: str = _opt("cmaes", "search method", OPTIMIZERS)
    budget: int = _opt(300, "number of evaluations (gain vectors) in the study", minimum=1)
    batch: int = _opt(16, "candidates evaluated together (population size)", minimum=1)
    restarts: int = _opt(0, "cmaes: IPOP restarts with doubled population", minimum=0)
    seed: int = _opt(0, "seed of the optimiser, plants and sensor noise")
    worker: int = _opt(0, "worker number when several processes share one study (tpe, "
                          "nsga2: distinct numbers explore differently)", minimum=0)
    workers: int = _opt(0, "threads for evaluation (0: all cores)", minimum=0)
    warm_start: str = _opt("hand-tuned", "initial gains: 'hand-tuned', 'none' or a JSON path")
    w_tracking: float = _opt(1.0, "cost weight of the tracking error (per mm)", minimum=0)
    w_sync: float = _opt(1.0, "cost weight of the pairwise difference error (per mm)",
                         minimum=0)
    w_effort: float = _opt(0.0, "cost weight of the mean squared command", minimum=0)
    w_chatter: float = _opt(0.1, "cost weight of the command chatter", minimum=0)
    w_end_stop: float = _opt(10.0, "cost weight of the time on end stops", minimum=0)
    fast: bool = _opt(False, "1 ms steps without splitting at fast local mechanics "
                      f"({FAST_SPEEDUP}; up to ~9 um off instead of 0.3 um)")
    storage: str = _opt("", "optuna storage URL; default: a journal file in the run folder")
    study_name: str = _opt("", "study name (default: derived from the settings)")
    dask_scheduler: str = _opt("", "evaluate batches on this Dask scheduler "
                                   "([tcp://]host:port) (default: none, evaluate locally)")
    dask_timeout: float = _opt(300.0, "s a batch waits in total for the Dask scheduler and "
                                      "a worker to (re)appear before the run stops "
                                      "(resumable)", minimum=1)
    out: str = _opt("runs/tune", "run folder; one of other settings is refused unless "
                                 "--force")
    progress: bool = _opt(True, "show a progress bar")
    figures: bool = _opt(True, "draw the run's figures (convergence, best rollout, tuned "
                               "vs hand-tuned: a few seconds); --no-figures writes the "
                               "gains, history and summary only")

    def __post_init__(self) -> None:
        if isinstance(self.scenarios, str):
            self.scenarios = [self.scenarios]
        check_fields(self)

        if not self.scenarios:
            raise ConfigError("--scenarios needs at least one scenario")
        if self.dask_scheduler:
            check_dask_address(self.dask_scheduler)
        if self.suite:
            self._check_suite()

    def _check_suite(self) -> None:
        """A known suite, and no other source of cases beside it."""
        from pneuma_gym.errors import ParameterError
        from pneuma_gym.protocol import get_suite

        try:
            get_suite(self.suite)
        except ParameterError as exc:
            raise ConfigError(f"--suite: {exc}") from None
        given = [f"--{_flag(name)}" for name, default in
                 (("scenarios", ["paper-heave"]), ("plant", "paper-rig"), ("n_plants", 0))
                 if getattr(self, name) != default]
        if given:
            raise ConfigError(f"--suite {self.suite} brings its own scenarios and plants; "
                              f"drop {', '.join(given)}")

    @property
    def name(self) -> str:
        """A study name from the settings that define the objective."""
        if self.study_name:
            return self.study_name
        cases = (self.suite if self.suite else
                 f"{'+'.join(Path(s).stem for s in self.scenarios)}-{Path(self.plant).stem}"
                 f"-k{self.n_plants}")
        return f"{self.controller}-{self.layout}-{cases}-{self.optimizer}-s{self.seed}"

    @property
    def solver(self) -> Solver:
        """The plant solver of the run: :meth:`Solver.fast` with ``fast``, else the
        default :class:`Solver`."""
        return Solver.fast() if self.fast else Solver()

    def to_toml(self) -> str:
        """This configuration as TOML (every field; a valid ``--config`` file).

        Returns
        -------
        str
            The TOML text.
        """
        import tomli_w

        return tomli_w.dumps(dataclasses.asdict(self))


def short_cases_label(cfg: TuneConfig) -> str:
    """What the tuning objective averages over, in a few words (the progress bar)."""
    if cfg.suite:
        return f"mean over suite {cfg.suite}"
    what = f"{len(cfg.scenarios)} scenarios, " if len(cfg.scenarios) > 1 else ""
    return what + (f"mean over {cfg.n_plants} randomised plants" if cfg.n_plants
                   else "nominal plant")


def cases_label(cfg: TuneConfig) -> str:
    """What the tuning objective averages over, in words."""
    if cfg.suite:
        return f"the cases of suite {cfg.suite}"
    return (f"{len(cfg.scenarios)} scenario(s)"
            + (f" x {cfg.n_plants} randomised plants" if cfg.n_plants else ", nominal plant"))


_DASK_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss|ucx)://)?(?:[^\s:/\[\]]+|\[[0-9A-Fa-f:.]+\])"
                           r":(\d{1,5})")


def check_dask_address(address: str, flag: str = "--dask-scheduler") -> None:
    """Raise :class:`ConfigError` unless ``address`` is ``[scheme://]host:port``.

    Parameters
    ----------
    address : str
        A Dask scheduler address, e.g. ``127.0.0.1:8786`` or ``tcp://sched.lan:8786``
        (schemes tcp, tls, ws, wss, ucx; port 1-65535).
    flag : str
        The flag named in the error message.

    Raises
    ------
    ConfigError
        Naming the bad address and the expected form.
    """
    m = _DASK_ADDRESS.fullmatch(address)
    if m is None or not 1 <= int(m.group(1)) <= 65535:
        raise ConfigError(f"{flag} {address!r}: expected [scheme://]host:port with a port "
                          "in 1-65535 (scheme tcp, tls, ws, wss or ucx), e.g. 127.0.0.1:8786")


def _flag(name: str) -> str:
    return name.replace("_", "-")


def _help(name: str, text: str, default: Any) -> str:
    """The help text of a field's flag: its description, its default unless the
    description says it (or the default is empty), and its maximum."""
    if "default" not in text and default not in ("", []):
        text = f"{text} (default: {default})"
    if name in MAXIMA:
        text = (f"{text[:-1]}; at most {MAXIMA[name]})" if text.endswith(")")
                else f"{text} (at most {MAXIMA[name]})")
    return text


def add_arguments(parser: argparse.ArgumentParser, exclude: tuple[str, ...] = (),
                  defaults: dict[str, Any] | None = None,
                  helps: dict[str, str] | None = None, cls: type | None = None) -> None:
    """One flag per field of a config dataclass, :class:`TuneConfig` by default (default
    None: 'not given').

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The (sub)parser that gets ``--config`` and one ``--<field>`` flag per field.
    exclude : tuple of str
        Fields without a flag (``compare`` sets ``controller`` and ``study_name`` itself).
    defaults : dict, optional
        Field -> the command's own default, shown in the help (pass the same to
        :func:`resolve_config`).
    helps : dict, optional
        Field -> the command's own description of the flag.
    cls : type, optional
        The config dataclass (default :class:`TuneConfig`). A list field whose metadata
        has ``repeat`` takes its flag repeated as well as with several values.
    """
    cls = cls or TuneConfig
    defaults = defaults or {}
    helps = helps or {}
    parser.add_argument("--config", type=Path, help="TOML file with any of the keys below")
    for f in fields(cls):
        if f.name in exclude:
            continue
        default = defaults.get(f.name, f.default if f.default is not dataclasses.MISSING
                               else f.default_factory())
        help_text = _help(f.name, helps.get(f.name, f.metadata["help"]), default)
        kw: dict[str, Any] = {"default": None, "help": help_text.replace("%", "%%"),
                              "dest": f.name}
        if f.type in ("bool", bool):
            kw["action"] = argparse.BooleanOptionalAction
        elif f.type in ("list[str]",):
            kw["nargs"] = "+"
            if f.metadata.get("repeat"):
                kw["action"] = "extend"
        elif f.type in ("int", int):
            kw["type"] = int
        elif f.type in ("float", float):
            kw["type"] = float
        if f.metadata.get("choices"):
            kw["metavar"] = "{" + ",".join(f.metadata["choices"]) + "}"
        parser.add_argument(f"--{_flag(f.name)}", **kw)


def resolve_config(args: argparse.Namespace, defaults: dict[str, Any] | None = None,
                   refused_keys: dict[str, str] | None = None,
                   cls: type | None = None) -> Any:
    """Defaults <- TOML file <- command-line flags.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags of :func:`add_arguments` (None: not given).
    defaults : dict, optional
        Field -> the command's own default (e.g. ``compare``'s ``out``).
    refused_keys : dict, optional
        Field -> why a ``--config`` file may not set it for this command.
    cls : type, optional
        The config dataclass (default :class:`TuneConfig`).

    Returns
    -------
    TuneConfig (or ``cls``)
        The validated configuration.

    Raises
    ------
    ConfigError
        For an unreadable or invalid TOML file, an unknown or refused key or a bad value.
    """
    cls = cls or TuneConfig
    values: dict[str, Any] = dict(defaults or {})
    if getattr(args, "config", None):
        loaded = load_toml(args.config, cls)
        for key, why in (refused_keys or {}).items():
            if key in loaded:
                raise ConfigError(f"{args.config}: key {key!r}: {why}")
        values.update(loaded)
    for f in fields(cls):
        v = getattr(args, f.name, None)
        if v is not None:
            values[f.name] = v
    try:
        return cls(**values)
    except TypeError as exc:  # a wrong type from TOML
        raise ConfigError(f"bad config value: {exc}") from None


def load_toml(path: Path, cls: type | None = None) -> dict[str, Any]:
    """Read a ``--config`` TOML file and check its keys and value types.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    cls : type, optional
        The config dataclass whose fields are the valid keys (default :class:`TuneConfig`).

    Returns
    -------
    dict[str, Any]
        Field name -> value, only the keys the file sets.

    Raises
    ------
    ConfigError
        If the file cannot be read or parsed, has an unknown key (with a suggestion) or a
        value of the wrong type.
    """
    cls = cls or TuneConfig
    data = read_toml(path, "config file", ConfigError)
    valid = [f.name for f in fields(cls)]
    types = {f.name: f.type for f in fields(cls)}
    for key, value in data.items():
        if key not in valid:
            raise ConfigError(unknown_choice(f"key in {path}", key, valid))
        if not _has_type(value, str(types[key])):
            raise ConfigError(f"{path}: {key} = {value!r} has the wrong type "
                              f"(expected {types[key]})")
    return data


def _has_type(value: Any, type_name: str) -> bool:
    """Whether ``value`` fits a TuneConfig field type (bools are not numbers here)."""
    if type_name == "bool":
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    if type_name == "int":
        return isinstance(value, int)
    if type_name == "float":
        return isinstance(value, (int, float))
    if type_name == "str":
        return isinstance(value, str)
    return isinstance(value, list) and all(isinstance(v, str) for v in value)
