"""``pneuma-tune show``, ``export`` and ``list``: read a run folder, export its best gains,
list the names the flags take.

A run folder is read through its ``config.toml`` (the settings), ``run_status.json`` (what
the last process did) and its study (loaded with ``optuna.load_study`` and read by
:func:`tuning.search.records`, only if it exists: reading a run writes nothing to it, not
even the record that ``create_study(load_if_exists=True)`` appends to a journal). A
folder whose study holds fewer trials than its budget is reported as unfinished, with the
command that resumes it. A config.toml, a journal or a study that cannot be read is named
(exit 2 in the CLI), never taken for a run without trials.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna

from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.errors import unknown_choice
from tuning.config import OPTIMIZER_DESCRIPTIONS, ConfigError, TuneConfig, load_toml
from tuning.run_folder import read_status, settings
from tuning.search import Record, records, study_names
from tuning.search import _check_journal as check_journal  # read-only
from tuning.study_space import GainStudySpace

#: ``pneuma-tune export --format`` choices
FORMATS = ("json", "toml")
#: ``pneuma-tune list`` choices
LISTS = ("scenarios", "plants", "optimizers", "suites")
#: the cost parts of a record, with their units
PART_UNITS = {"tracking_mm": "mm", "sync_mm": "mm", "effort": "(mean squared command)",
              "chatter": "(mean |du| per tick)",
              "end_stop_fraction": "(fraction of the time)"}


@dataclass(frozen=True)
class RunView:
    """What a run folder holds.

    Attributes
    ----------
    run_dir : pathlib.Path
    config : TuneConfig
        Its settings (``config.toml``).
    status : dict or None
        ``run_status.json`` (see :func:`tuning.run_folder.read_status`).
    states : dict of str to int
        Trial state name (COMPLETE, FAIL, RUNNING, ...) -> count.
    history : list of Record
        The finished evaluations, in trial order.
    """

    run_dir: Path
    config: TuneConfig
    status: dict[str, Any] | None
    states: dict[str, int]
    history: list[Record]

    @property
    def best(self) -> Record | None:
        """The finished evaluation of lowest J (None before the first)."""
        return min(self.history, key=lambda r: r.cost) if self.history else None

    @property
    def best_gains(self) -> GainSet | None:
        """The best gains in physical units (None before the first evaluation)."""
        best = self.best
        if best is None:
            return None
        layout = layout_for(self.config.controller, self.config.layout)
        return GainSet(self.config.controller, self.config.layout,
                       tuple(float(v) for v in layout.from_normalized(best.z)))

    @property
    def finished(self) -> bool:
        """Whether the study is done: its budget reached, or its last process said it
        finished (an optimiser that converged early, e.g. Nelder-Mead)."""
        if len(self.history) >= self.config.budget:
            return True
        return bool(self.status and self.status.get("state") == "finished"
                    and self.status.get("evaluations") == len(self.history))


def _existing_study(cfg: TuneConfig, run_dir: Path) -> optuna.Study | None:
    """The run's study if it exists (None otherwise), loaded without writing anything:
    never created (``optuna.create_study`` would append a record to the journal even for
    a study that exists)."""
    storage: str | optuna.storages.BaseStorage
    if cfg.storage:
        names = study_names(cfg.storage, "the run's --storage")
        storage = cfg.storage
    else:
        journal = run_dir / "study.journal"
        if journal.exists() and not journal.is_file():
            raise ConfigError(f"{journal} is not a file (a run's study journal is)")
        if not journal.is_file() or journal.stat().st_size == 0:
            return None
        try:
            check_journal(journal)  # optuna skips the lines it cannot parse: no studies
        except ConfigError:
            raise ConfigError(f"{journal} is not an optuna journal (its first line is no "
                              "journal record)") from None
        from tuning.journal import journal_storage

        try:
            storage = journal_storage(journal)
            names = optuna.study.get_all_study_names(storage)
        except Exception as exc:  # a journal that is not one
            raise ConfigError(f"{journal} is not a readable optuna journal "
                              f"({type(exc).__name__})") from None
    if cfg.name not in names:
        return None
    try:
        return optuna.load_study(study_name=cfg.name, storage=storage)
    except Exception as exc:  # a storage that changed under us, a broken record
        raise ConfigError(f"the study {cfg.name!r} of {run_dir} cannot be read "
                          f"({type(exc).__name__})") from None


def load_run(run_dir: str | Path) -> RunView:
    """Read a run folder without changing it.

    Parameters
    ----------
    run_dir : str or pathlib.Path
        A folder written by ``pneuma-tune run`` (or one of the two of ``compare``).

    Returns
    -------
    RunView

    Raises
    ------
    ConfigError
        Not a folder, no ``config.toml`` (naming the study folders of a ``compare``
        folder), an invalid one, an unreadable study.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{str(run_dir)!r} is not a folder (expected a run folder, the "
                          "--out of pneuma-tune run)")
    config = run_dir / "config.toml"
    if not config.is_file():
        inner = [str(run_dir / c) for c in ("pid", "cooperative")
                 if (run_dir / c / "config.toml").is_file()]
        hint = (f"; it is a compare folder: its runs are {' and '.join(inner)}" if inner
                else "")
        raise ConfigError(f"{str(run_dir)!r} is not a run folder: it has no config.toml"
                          f"{hint}")
    values = load_toml(config)
    if not values:
        raise ConfigError(f"{config} is empty: not the config.toml of a run (pneuma-tune "
                          "run writes every setting into it)")
    try:
        cfg = TuneConfig(**values)
    except TypeError as exc:
        raise ConfigError(f"{config}: {exc}") from None
    study = _existing_study(cfg, run_dir)
    if study is None:
        states: dict[str, int] = {}
        hist: list[Record] = []
    else:
        states = dict(Counter(t.state.name for t in study.get_trials(deepcopy=False)))
        hist = records(study, layout_for(cfg.controller, cfg.layout).size,
                   GainStudySpace(layout_for(cfg.controller, cfg.layout)))
    return RunView(run_dir, cfg, read_status(run_dir), states, hist)


def _state_line(view: RunView) -> list[str]:
    cfg, n = view.config, len(view.history)
    resume = f"pneuma-tune run --config {view.run_dir / 'config.toml'}"
    state = (view.status or {}).get("state")
    if view.finished:
        if n >= cfg.budget:
            return [f"state: finished, {n} of {cfg.budget} evaluations"]
        return [f"state: finished, {n} of {cfg.budget} evaluations (the optimiser converged "
                "before the budget)"]
    why = {"interrupted": f"interrupted ({(view.status or {}).get('signal', 'Ctrl-C')})",
           "stopped": f"stopped by an error ({(view.status or {}).get('error', '?')})",
           "killed": "stopped without finishing (its process is gone: killed?)",
           "running": f"running (process {(view.status or {}).get('pid')} on "
                      f"{(view.status or {}).get('host')})",
           "finished": "unfinished (a later process has not completed it)"}.get(
        state or "", "unfinished (no status file)")
    lines = [f"state: {why}, {n} of {cfg.budget} evaluations done"]
    if state != "running":
        lines.append(f"  resume with: {resume}")
    return lines


def show_text(view: RunView) -> str:
    """The report of ``pneuma-tune show``: what was tuned how, its state, the trials, the
    best J with its parts, the best gains with their units, and the settings.

    Parameters
    ----------
    view : RunView
        From :func:`load_run`.

    Returns
    -------
    str
        The text (several lines).
    """
    from tuning.config import cases_label

    cfg = view.config
    lines = [f"run {view.run_dir}: {cfg.controller} controller ({cfg.layout} gains) tuned "
             f"by {cfg.optimizer}, seed {cfg.seed}",
             f"objective: J, the mean over {cases_label(cfg)}"
             + ("" if cfg.suite else f" ({', '.join(cfg.scenarios)} on {cfg.plant})"),
             *_state_line(view)]
    failed_rollouts = sum(r.failed for r in view.history)
    st = view.states
    lines.append(f"trials: {st.get('COMPLETE', 0)} complete ({failed_rollouts} with a failed "
                 f"rollout), {st.get('FAIL', 0)} failed, {st.get('RUNNING', 0)} running"
                 + "".join(f", {v} {k.lower()}" for k, v in sorted(st.items())
                           if k not in ("COMPLETE", "FAIL", "RUNNING")))
    best, gains = view.best, view.best_gains
    if best is None or gains is None:
        lines.append("best: none yet (no finished evaluation)")
    else:
        lines.append(f"best: trial {best.number}, J = {best.cost:.6g}"
                     + (" (a failed rollout)" if best.failed else ""))
        order = [*(k for k in PART_UNITS if k in best.parts),
                 *sorted(k for k in best.parts if k not in PART_UNITS)]
        lines.append("  cost parts: " + ", ".join(
            f"{k} {best.parts[k]:.4g} {PART_UNITS.get(k, '')}".rstrip() for k in order))
        lines.append("best gains (physical units; pneuma-tune export writes them):")
        width = max(len(s.name) for s in gains.gain_layout.specs)
        for spec, value in zip(gains.gain_layout.specs, gains.values, strict=True):
            lines.append(f"  {spec.name:<{width}}  {value:12.6g}  {spec.unit}")
    lines.append("settings (config.toml):")
    values = dataclasses.asdict(cfg)
    keys = [*settings(values), "budget"]
    width = max(map(len, keys))
    lines += [f"  {k:<{width}} = {json.dumps(values[k])}" for k in keys]
    return "\n".join(lines)


def export_text(view: RunView, fmt: str) -> str:
    """The best gains of a run as ``json`` (the format of ``best_gains.json``, read by
    :meth:`GainSet.load` and ``simulate(gains=...)``) or ``toml`` (the same keys).

    Parameters
    ----------
    view : RunView
        From :func:`load_run`.
    fmt : str
        One of :data:`FORMATS`.

    Returns
    -------
    str
        The text, ending in a newline.

    Raises
    ------
    ConfigError
        An unknown format, or a run without a finished evaluation.
    """
    if fmt not in FORMATS:
        raise ConfigError(unknown_choice("--format", fmt, FORMATS))
    gains = view.best_gains
    if gains is None:
        raise ConfigError(f"{view.run_dir} holds no finished evaluation yet: nothing to "
                          "export")
    if fmt == "json":
        return gains.to_json() + "\n"
    import tomli_w

    data = json.loads(gains.to_json())
    return tomli_w.dumps(data)


def write_export(text: str, out: Path, force: bool = False) -> Path:
    """Write ``text`` to ``out`` (parent folders created), refusing an existing file
    unless ``force``.

    Raises
    ------
    ConfigError
        ``out`` is a folder, exists (without ``force``) or cannot be written.
    """
    if "\x00" in str(out):
        raise ConfigError(f"--out {str(out)!r}: a path cannot hold a NUL character")
    if out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is a folder; give a file name")
    if out.exists() and not force:
        raise ConfigError(f"--out {str(out)!r} exists; choose another file or add --force "
                          "to overwrite it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.partial")
        tmp.write_text(text)  # then renamed: Ctrl-C or SIGTERM never leaves half a file
        os.replace(tmp, out)
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r}: {exc.strerror or exc}") from None
    return out


def list_text(what: str, files: Sequence[str] = ()) -> str:
    """Names and one-line descriptions for ``pneuma-tune list WHAT [SUITE_FILE ...]``.

    Parameters
    ----------
    what : str
        One of :data:`LISTS`.
    files : sequence of str
        With ``"suites"``: suite files, listed after the registered suites with their
        cases, split and fingerprint.

    Returns
    -------
    str
        One ``name  description`` line per entry.

    Raises
    ------
    ConfigError
        An unknown list, or files given with a list other than ``suites``.
    ParameterError
        A suite file that cannot be read (naming the file, case and field).
    """
    if what not in LISTS:
        raise ConfigError(unknown_choice("list", what, LISTS))
    if files and what != "suites":
        raise ConfigError(f"only 'list suites' takes files (suite files), got "
                          f"{', '.join(map(repr, files))} after {what!r}")
    if what == "scenarios":
        from pneuma_gym.scenarios import SCENARIOS

        items = {name: s.description for name, s in SCENARIOS.items()}
        note = ("(or a scenario file: pose or legs CSV, TOML, a rig log or a "
                "Rollout.save_csv file; formats in docs/trajectories.md)")
    elif what == "plants":
        from pneuma_gym.params import PRESET_DESCRIPTIONS, PRESETS

        items = {name: PRESET_DESCRIPTIONS.get(name, "") for name in PRESETS}
        note = ("(or a plant .toml file: its tables overlay paper-rig, or the preset its "
                "base = \"name\" names; docs/model.md, Plant files)")
    elif what == "optimizers":
        items = dict(OPTIMIZER_DESCRIPTIONS)
        note = ""
    else:
        from pneuma_gym.protocol import (
            MAX_SAMPLE_CASES,
            PROCEDURAL_SUITES,
            SUITES,
            fingerprint,
            get_suite,
        )

        items = {name: f"{len(s.cases)} cases: {s.description}" for name, s in SUITES.items()}
        items.update({name: f"procedural, a new case per draw: {g.description}; "
                            f"--suite {g.sample_name(64)} tunes on its first 64 draws "
                            f"(any N in 1..{MAX_SAMPLE_CASES})"
                      for name, g in PROCEDURAL_SUITES.items()})
        for name in files:
            suite = get_suite(name)
            items[name] = (f"{len(suite.cases)} {suite.split} cases from your files "
                           f"({', '.join(suite.case_ids)}); fingerprint "
                           f"{fingerprint(suite)[:16]}")
        note = ("(or a suite file of your own trajectories and plants, e.g. "
                "--suite my-suite.toml: pneuma-tune suite new writes one; "
                "docs/benchmark-protocol.md)")
    width = max(map(len, items))
    lines = [f"{name:<{width}}  {text}" for name, text in items.items()]
    return "\n".join(lines + ([note] if note else []))

