"""Settings of ``pneuma-tune fit``: one dataclass gives its flags and its TOML keys.

As for ``run`` (:mod:`tuning.config`): every field is ``--field-name`` on the command line
and ``field_name`` in a ``--config`` TOML file, flags override the file, and every fit
writes its resolved settings beside its outputs (``fit_config.toml``), a valid
``--config`` file that resumes the same study.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pneuma_gym.fitting.replay import CHANNELS, MODES
from tuning.config import ConfigError, _opt, check_dask_address, check_fields

FIT_OPTIMIZERS = ("cmaes", "de", "nelder-mead")

#: Fields that say how long, where or how visibly a fit runs, not what it fits: a folder
#: holding a fit of other settings is refused (unless --force), one that differs only in
#: these is resumed.
RUN_KEYS = ("budget", "workers", "dask_scheduler", "dask_timeout", "storage", "out",
            "force", "progress", "validate", "polish", "figures")


@dataclass
class FitConfig:
    """Settings of one fit (see ``pneuma-tune fit --help``)."""

    log: list[str] = _opt([], "measured log CSV file(s) to fit (docs/fit-logs.md); repeat "  # noqa: RUF009
                              "the flag or give several", repeat=True)
    validate: list[str] = _opt([], "log file(s) kept out of the fit, to validate it on",  # noqa: RUF009
                               repeat=True)
    plant: str = _opt("paper-rig", "the plant the fit starts from (preset or TOML); its "
                                   "other parameters stay as they are")
    params: list[str] = _opt([], "parameters to fit, dotted and comma-separated: "  # noqa: RUF009
                                 "friction.coulomb, branches[1].null_offset, "
                                 "branches[*].friction_scale (three), branches.payload "
                                 "(shared); default: branches[*].friction_scale, "
                                 "branches[*].null_offset, valve.effective_area, "
                                 "friction.viscous", repeat=True)
    bounds: list[str] = _opt([], "NAME=LO:HI bounds in the parameter's unit (default: a "  # noqa: RUF009
                                 "factor 3 either side of the start, +-0.05 of the range "
                                 "for a signed one)", repeat=True)
    mode: str = _opt("open-loop", "replay: the logged valve commands drive the plant "
                                  "(open-loop), or the controller re-runs the loop on the "
                                  "logged demand (closed-loop, needs --gains)", MODES)
    segment_s: float = _opt(0.1, "open loop: restart the replay from the measured "
                                 "positions every this many s (N-step prediction error; "
                                 "0: one free replay of each log)", minimum=0)
    gains: str = _opt("", "closed loop: gains JSON of the controller that ran on the rig")
    scenario: str = _opt("", "closed loop: the scenario that ran, for logs slower than the "
                             "control rate (a log at the control rate replays its own "
                             "demand columns; default: the demand columns, interpolated)")
    control_period: float = _opt(1e-3, "closed loop: the rig controller's period, s",
                                 minimum=1e-6)
    channels: list[str] = _opt(["x"], "residual channels: x, and optionally p_cap, p_rod "  # noqa: RUF009
                                      "(logged chamber pressures)")
    position_sigma: float = _opt(0.0, "position noise level that scales the residuals, m "
                                      "(0: the start plant's sensor noise and "
                                      "quantisation)", minimum=0)
    pressure_sigma: float = _opt(0.0, "pressure noise level that scales pressure residuals, "
                                      "Pa (0: the start plant's pressure sensor)",
                                 minimum=0)
    optimizer: str = _opt("cmaes", "global search", FIT_OPTIMIZERS)
    budget: int = _opt(1500, "replays (candidate plants) in the global search", minimum=1)
    batch: int = _opt(24, "candidates replayed together (the CMA-ES population)", minimum=1)
    restarts: int = _opt(0, "cmaes: IPOP restarts with doubled population", minimum=0)
    polish: bool = _opt(True, "polish the search's best with scipy least_squares")
    seed: int = _opt(0, "seed of the optimiser")
    workers: int = _opt(0, "threads for the replays (0: all cores)", minimum=0)
    storage: str = _opt("", "optuna storage URL; default: a journal file in --out")
    study_name: str = _opt("", "study name; default: derived from the settings")
    dask_scheduler: str = _opt("", "replay batches on this Dask scheduler "
                                   "([tcp://]host:port)")
    dask_timeout: float = _opt(300.0, "s a batch waits in total for the Dask scheduler and "
                                      "a worker before the fit stops (resumable)",
                               minimum=1)
    out: str = _opt("runs/fit", "output folder")
    force: bool = _opt(False, "start over in an --out that holds a fit of other settings "
                              "(its files are moved into <out>/previous-<n>/)")
    progress: bool = _opt(True, "show a progress bar")
    figures: bool = _opt(True, "draw figures/ (convergence, correlation, each log's "
                               "replay); --no-figures writes the plant, summary and "
                               "report only")

    def __post_init__(self) -> None:
        for name in ("log", "validate", "params", "bounds", "channels"):
            if isinstance(getattr(self, name), str):
                setattr(self, name, [getattr(self, name)])
        check_fields(self)
        if not self.log:
            raise ConfigError("--log: give at least one measured log CSV file")
        bad = [c for c in self.channels if c not in CHANNELS]
        if bad or "x" not in self.channels:
            raise ConfigError(f"--channels {' '.join(self.channels)}: use x, optionally with "
                              f"p_cap and p_rod (valid: {', '.join(CHANNELS)})")
        if self.mode == "closed-loop" and not self.gains:
            raise ConfigError("--mode closed-loop needs --gains: the gains JSON of the "
                              "controller that ran on the rig")
        if self.mode == "open-loop" and (self.gains or self.scenario):
            raise ConfigError("--gains and --scenario describe a closed-loop replay; drop "
                              "them or give --mode closed-loop")
        if self.dask_scheduler:
            check_dask_address(self.dask_scheduler)
        self.bound_pairs()  # parse them now: a typo fails before anything runs

    @property
    def worker(self) -> int:
        """Worker number of the study machinery (a fit runs in one driver process)."""
        return 0

    @property
    def name(self) -> str:
        """A study name from the settings that define the fit."""
        if self.study_name:
            return self.study_name
        logs = "+".join(Path(p).stem for p in self.log)
        return f"fit-{self.mode}-{logs}-{Path(self.plant).stem}-{self.optimizer}-s{self.seed}"

    def param_names(self) -> list[str] | None:
        """The comma-separated --params as one list (None: the default set)."""
        names = [n.strip() for item in self.params for n in item.split(",") if n.strip()]
        return names or None

    def bound_pairs(self) -> dict[str, tuple[float, float]]:
        """--bounds as name -> (low, high).

        Raises
        ------
        ConfigError
            An item that is not NAME=LO:HI with two numbers.
        """
        out: dict[str, tuple[float, float]] = {}
        for item in self.bounds:
            name, eq, rest = item.partition("=")
            lo, colon, hi = rest.partition(":")
            try:
                pair = (float(lo), float(hi))
            except ValueError:
                pair = None
            if not eq or not colon or not name.strip() or pair is None or \
                    not all(math.isfinite(v) for v in pair):
                raise ConfigError(f"--bounds {item!r}: expected NAME=LO:HI with two finite "
                                  "numbers, e.g. friction.coulomb=10:60")
            out[name.strip()] = pair
        return out

    def settings(self) -> dict[str, Any]:
        """The fields that define the fit (all but :data:`RUN_KEYS`)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if k not in RUN_KEYS}

    def to_toml(self) -> str:
        """This configuration as TOML (every field; a valid ``--config`` file)."""
        import tomli_w

        data = dataclasses.asdict(self)
        data["force"] = False  # a resumed fit must not start over
        return tomli_w.dumps(data)


def differing_settings(old: dict[str, Any], new: FitConfig) -> list[str]:
    """``key: old -> new`` for each setting (not a :data:`RUN_KEYS` field) in which a
    stored ``fit_config.toml`` differs from ``new``."""
    now = new.settings()
    names = [f.name for f in fields(FitConfig) if f.name not in RUN_KEYS]
    return [f"{k}: {old.get(k)!r} -> {now[k]!r}" for k in names if old.get(k) != now[k]]
