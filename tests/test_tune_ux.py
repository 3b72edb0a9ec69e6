"""``pneuma-tune`` as its users expect (issue 15): inputs checked before anything is
written, run folders never silently replaced, Ctrl-C keeps what finished, every printed
figure says what it is, and the ``show``, ``export`` and ``list`` commands."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import tuning.objective
import tuning.run
from pneuma_gym.controllers.gains import GainSet, layout_for
from pneuma_gym.params import PRESET_DESCRIPTIONS, PRESETS
from pneuma_gym.protocol import PROCEDURAL_SUITES, SUITES
from pneuma_gym.rollout import simulate
from pneuma_gym.scenarios import SCENARIOS
from tuning.cli import main
from tuning.config import FAST_SPEEDUP, OPTIMIZERS, RUN_KEYS, ConfigError, TuneConfig
from tuning.figures import pareto_front, plot_convergence, robust_upper, write_pareto
from tuning.run_folder import (
    RUN_FILES,
    check_run_folder,
    read_status,
    settings,
    settings_diff,
    write_status,
)
from tuning.search import Record

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> str:
    """paper-heave shortened to 2 s: a few ms per evaluation."""
    path = tmp_path_factory.mktemp("scen") / "heave2.toml"
    path.write_text('type = "named"\nscenario = "paper-heave"\nduration_s = 2.0\n')
    return str(path)


def _argv(command: str, scenario: str, out: Path, *extra: str, figures: bool = False
          ) -> list[str]:
    """A short run (``--no-figures`` unless ``figures``: drawing takes seconds a run)."""
    return [command, "--scenarios", scenario, "--budget", "8", "--batch", "8", "--fast",
            "--no-progress", "--out", str(out), *extra,
            *(() if figures else ("--no-figures",))]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _history(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if line.startswith("pneuma-tune")]
    assert len(lines) == 1, err
    return lines[0]


class _SearchReachedError(Exception):
    pass


@pytest.fixture
def no_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """A run that gets past every check fails loudly instead of searching."""
    def reached(self: object) -> None:
        raise _SearchReachedError

    monkeypatch.setattr(tuning.run.Search, "run", reached)


# ------------------------------------------------------------ 1. inputs checked first


@pytest.mark.parametrize("command", ["run", "compare"])
@pytest.mark.parametrize("bad", ["scenario", "plant", "stroke", "plant-file"])
def test_a_bad_input_writes_nothing(tmp_path: Path, command: str, bad: str, no_search: None,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """No run folder, config.toml or journal; exit 2 with one line naming the input."""
    beyond = tmp_path / "beyond.toml"  # a demand 30 mm beyond the stroke
    beyond.write_text('type = "named"\nscenario = "paper-heave"\namplitude = 0.08\n')
    broken = tmp_path / "broken-plant.toml"
    broken.write_text("[cylinder]\nbore = -1.0\n")
    flags, named = {"scenario": (["--scenarios", "nonexistent"], "nonexistent"),
                    "plant": (["--plant", "nope.toml"], "nope.toml"),
                    "stroke": (["--scenarios", str(beyond)], "stroke"),
                    "plant-file": (["--plant", str(broken)], "bore")}[bad]
    out = tmp_path / "typo"
    argv = [command, *flags, "--budget", "8", "--fast", "--no-progress", "--out", str(out)]
    assert main(argv) == 2
    line = _error_line(capsys)
    assert named in line and line.startswith("pneuma-tune: error:")
    assert not out.exists()


def test_compare_checks_every_scenario_of_both_studies(tmp_path: Path, scenario: str,
                                                       no_search: None,
                                                       capsys: pytest.CaptureFixture) -> None:
    assert main(_argv("compare", scenario, tmp_path / "cmp", "--scenarios", scenario,
                      "no-such-scenario")) == 2
    assert "no-such-scenario" in _error_line(capsys)
    assert not (tmp_path / "cmp").exists()


def test_bench_checks_the_dask_address_and_its_study_folders_first(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import tuning.bench

    monkeypatch.setattr(tuning.bench, "tune_all", lambda *a, **k: pytest.fail("ran"))
    out = tmp_path / "bench"
    assert main(["bench", "--out", str(out), "--dask-scheduler", "nohost",
                 "--no-progress"]) == 2
    assert "--dask-scheduler 'nohost'" in _error_line(capsys)
    assert not out.exists()
    # a study folder of the plan holding another run: refused before any study runs
    from tuning.bench_plan import get_plan

    plan = get_plan("quick")
    key = tuning.bench.run_keys(plan)[0]
    cfg = tuning.bench._config(plan, key, out, "")
    folder = Path(cfg.out)
    folder.mkdir(parents=True)
    (folder / "config.toml").write_text(dataclasses.replace(cfg, w_sync=2.0).to_toml())
    before = _snapshot(out)
    assert main(["bench", "--out", str(out), "--no-progress"]) == 2
    assert "--w-sync 2.0 -> 1.0" in _error_line(capsys)
    assert _snapshot(out) == before


class _StudyStartedError(Exception):
    """Raised by a stand-in for tune: the benchmark got as far as its first study."""


def test_bench_force_moves_a_study_of_other_settings_aside_as_run_force_does(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Without --force the study folder of other settings is refused (above); with it the
    check passes, says so, and the study's own tune(force=True) moves its files into
    <study>/previous-1/ and starts over, as pneuma-tune run --force does."""
    import tuning.bench
    from tuning.bench_plan import get_plan
    from tuning.run_folder import check_run_folder, make_room

    plan = get_plan("quick")
    out = tmp_path / "bench"
    key = tuning.bench.run_keys(plan)[0]
    cfg = tuning.bench._config(plan, key, out, "")
    folder = Path(cfg.out)
    folder.mkdir(parents=True)
    other = dataclasses.replace(cfg, w_sync=2.0).to_toml()
    (folder / "config.toml").write_text(other)
    (folder / "history.csv").write_text("trial,cost\n")
    seen = []

    def first_study(c: TuneConfig, **kw: object) -> None:
        seen.append((c, kw))
        make_room(check_run_folder(c, bool(kw["force"])))  # what tune does first
        raise _StudyStartedError

    monkeypatch.setattr(tuning.bench, "tune", first_study)
    with pytest.raises(_StudyStartedError):
        main(["bench", "--out", str(out), "--no-progress", "--force"])
    assert "--force: 1 study folders of other settings will be moved" in \
        capsys.readouterr().err
    (c, kw), = seen
    assert c.out == cfg.out and kw["force"] is True
    assert (folder / "previous-1" / "config.toml").read_text() == other
    assert (folder / "previous-1" / "history.csv").is_file()
    assert not (folder / "config.toml").exists()


def test_bench_dask_timeout_reaches_every_study_and_is_checked(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import tuning.bench

    out = tmp_path / "bench"
    monkeypatch.setattr(tuning.bench, "tune_all", lambda *a, **k: pytest.fail("ran"))
    for bad, says in (("0.5", "--dask-timeout = 0.5 must be >= 1"),
                      ("inf", "--dask-timeout = inf must be a finite number")):
        assert main(["bench", "--out", str(out), "--no-progress", "--dask-timeout",
                     bad]) == 2
        assert says in _error_line(capsys)
        assert not out.exists()
    seen: list[TuneConfig] = []

    def study(c: TuneConfig, **kw: object) -> None:
        seen.append(c)
        raise _StudyStartedError

    monkeypatch.undo()
    monkeypatch.setattr(tuning.bench, "tune", study)
    with pytest.raises(_StudyStartedError):
        main(["bench", "--out", str(out), "--no-progress", "--dask-timeout", "7"])
    assert seen[0].dask_timeout == 7.0
    with pytest.raises(_StudyStartedError):
        main(["bench", "--out", str(out), "--no-progress"])
    assert seen[1].dask_timeout == 300.0  # run's default


def test_bench_stops_after_dask_timeout_without_a_scheduler(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """As run: nothing listens at the address; the first study waits --dask-timeout s,
    then the benchmark exits with status 1 and one line (resumable)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"127.0.0.1:{port}"
    out = tmp_path / "bench"
    assert main(["bench", "--out", str(out), "--no-progress", "--dask-scheduler", address,
                 "--dask-timeout", "1"]) == 1
    err = capsys.readouterr().err
    assert f"no Dask scheduler answered at '{address}' for 1 s (--dask-timeout)" in err
    assert "Traceback" not in err


# ---------------------------------------------------------- 2. run folders and --force


def test_settings_and_run_keys_partition_the_fields() -> None:
    names = [f.name for f in dataclasses.fields(TuneConfig)]
    assert set(RUN_KEYS) <= set(names)
    assert set(settings({})) == set(names) - set(RUN_KEYS)
    cfg = TuneConfig()
    changed = dataclasses.replace(cfg, budget=900, workers=1, worker=3, progress=False,
                                  dask_timeout=10.0, out="elsewhere")
    assert settings_diff(dataclasses.asdict(cfg), changed) == []
    assert settings_diff(dataclasses.asdict(cfg), dataclasses.replace(
        cfg, controller="pid", fast=True)) == [("controller", "cooperative", "pid"),
                                               ("fast", False, True)]
    # a config.toml of an older version without a key: that key had its default
    old = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "w_effort"}
    assert settings_diff(old, cfg) == []


@pytest.mark.slow  # four runs, ~5 s
def test_another_runs_folder_is_refused_naming_the_keys_and_force_moves_it_aside(
        tmp_path: Path, scenario: str, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(_argv("run", scenario, out)) == 0
    first = _snapshot(out)
    capsys.readouterr()
    # other settings: refused, nothing touched
    assert main(_argv("run", scenario, out, "--controller", "pid", "--w-sync", "2")) == 2
    line = _error_line(capsys)
    assert "--controller 'cooperative' -> 'pid'" in line and "--w-sync 1.0 -> 2.0" in line
    assert "--force" in line and str(out / "previous-1") in line
    assert _snapshot(out) == first
    # how long and where (budget, workers, progress, Dask timeout) are no settings: resume
    assert main(_argv("run", scenario, out, "--budget", "16", "--workers", "1",
                      "--progress", "--dask-timeout", "30")) == 0
    capsys.readouterr()
    hist = _history(out / "history.csv")
    assert len(hist) == 16
    # --force: the old run's files go to previous-1/ unchanged, a new study starts
    before = _snapshot(out)
    assert main(_argv("run", scenario, out, "--controller", "pid", "--force")) == 0
    assert f"moved the files of the earlier run in {out} to {out / 'previous-1'}/" in \
        capsys.readouterr().err
    moved = _snapshot(out / "previous-1")
    assert moved == before
    assert set(moved) >= {"config.toml", "study.journal", "history.csv", "best_gains.json"}
    assert len(_history(out / "history.csv")) == 8
    assert GainSet.load(out / "best_gains.json").controller == "pid"
    assert set(p.name for p in (out / "previous-1").iterdir()) <= set(RUN_FILES)


def test_a_folder_of_unknown_outputs_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "odd"
    out.mkdir()
    (out / "history.csv").write_text("x\n")
    with pytest.raises(ConfigError, match=r"holds history\.csv but no config\.toml"):
        check_run_folder(TuneConfig(out=str(out)))
    (out / "config.toml").write_text("not = = toml\n")
    with pytest.raises(ConfigError, match=r"config\.toml is not a pneuma-tune run config"):
        check_run_folder(TuneConfig(out=str(out)))
    assert check_run_folder(TuneConfig(out=str(out)), force=True).action == "replace"
    journal_only = tmp_path / "journal-only"  # a study made elsewhere: opened as is
    journal_only.mkdir()
    (journal_only / "study.journal").write_text("")
    assert check_run_folder(TuneConfig(out=str(journal_only))).action == "new"


def test_force_does_not_reuse_a_study_in_an_external_storage(
        tmp_path: Path, scenario: str, no_search: None,
        capsys: pytest.CaptureFixture[str]) -> None:
    import optuna

    url = f"sqlite:///{tmp_path / 'studies.db'}"
    cfg = TuneConfig(scenarios=[scenario], storage=url, out=str(tmp_path / "run"))
    optuna.create_study(study_name=cfg.name, storage=url)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.toml").write_text(
        dataclasses.replace(cfg, w_sync=3.0).to_toml())
    before = _snapshot(tmp_path / "run")
    assert main(_argv("run", scenario, tmp_path / "run", "--storage", url, "--force")) == 2
    assert "already holds a study" in _error_line(capsys)
    assert _snapshot(tmp_path / "run") == before


def test_compare_refuses_a_study_folder_of_other_settings_before_tuning(
        tmp_path: Path, scenario: str, no_search: None,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    coop = TuneConfig(scenarios=[scenario], budget=8, batch=8, fast=True, progress=False,
                      out=str(out / "cooperative"), optimizer="tpe")
    (out / "cooperative").mkdir(parents=True)
    (out / "cooperative" / "config.toml").write_text(coop.to_toml())
    before = _snapshot(out)
    assert main(_argv("compare", scenario, out)) == 2
    line = _error_line(capsys)
    assert "cooperative" in line and "--optimizer 'tpe' -> 'cmaes'" in line
    assert _snapshot(out) == before  # the PID study did not start
    with pytest.raises(_SearchReachedError):  # --force gets past the check
        main(_argv("compare", scenario, out, "--force"))


# ------------------------------------------------------------------- 3. Ctrl-C


def _interrupt_at_batch(monkeypatch: pytest.MonkeyPatch, batch: int):
    """Make the objective raise KeyboardInterrupt (Ctrl-C) at its ``batch``-th call;
    returns the original ``__call__``."""
    original = tuning.objective.Objective.__call__
    calls = []

    def interrupted(obj: tuning.objective.Objective, z: np.ndarray):
        calls.append(len(z))
        if len(calls) == batch:
            raise KeyboardInterrupt
        return original(obj, z)

    monkeypatch.setattr(tuning.objective.Objective, "__call__", interrupted)
    return original


@pytest.mark.slow  # two runs with figures, ~8 s
def test_ctrl_c_writes_what_finished_and_the_same_command_resumes(
        tmp_path: Path, scenario: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # the start point alone (CMA-ES evaluates it first), two batches of 8, then Ctrl-C
    original = _interrupt_at_batch(monkeypatch, 4)
    out = tmp_path / "run"
    argv = _argv("run", scenario, out, "--budget", "32", figures=True)
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert f"interrupted after 17 of 32 evaluations; wrote best_gains.json, history.csv, " \
           f"convergence.png, tuned_vs_hand_tuned.png, best_rollout/ from them in {out}" in err
    for name in ("best_gains.json", "history.csv", "convergence.png",
                 "tuned_vs_hand_tuned.png", "best_rollout/tracking.png"):
        assert (out / name).is_file(), name
    first = _history(out / "history.csv")
    assert len(first) == 17
    assert read_status(out)["state"] == "interrupted"
    assert main(["show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "state: interrupted (Ctrl-C), 17 of 32 evaluations done" in shown
    assert f"resume with: pneuma-tune run --config {out / 'config.toml'}" in shown
    monkeypatch.setattr(tuning.objective.Objective, "__call__", original)
    assert main(argv) == 0
    final = _history(out / "history.csv")
    assert len(final) == 32 and final[:17] == first
    assert read_status(out)["state"] == "finished"


def test_ctrl_c_leaves_no_running_trial_in_an_optuna_sampled_study(
        tmp_path: Path, scenario: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """tpe asks its batch's trials from the study before evaluating them: Ctrl-C marks
    them FAIL (before, they stayed RUNNING in the journal for good)."""
    import optuna

    from tuning.config import TuneConfig
    from tuning.search import open_study

    _interrupt_at_batch(monkeypatch, 2)
    out = tmp_path / "run"
    assert main(_argv("run", scenario, out, "--optimizer", "tpe", "--budget", "16")) == 130
    cfg = TuneConfig(scenarios=[scenario], optimizer="tpe", budget=16, batch=8, fast=True,
                     out=str(out))
    states = [t.state for t in open_study(cfg, out).trials]
    assert states.count(optuna.trial.TrialState.COMPLETE) == 8
    assert states.count(optuna.trial.TrialState.FAIL) == 8
    assert optuna.trial.TrialState.RUNNING not in states


# ------------------------------------------------------------- 4. say what it did


@pytest.mark.slow  # a run with a slowed warm-up, ~2 s
def test_compiling_is_announced_before_the_bar_and_kept_out_of_the_tuning_time(
        tmp_path: Path, scenario: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The warm-up is made slow (as the first compilation is): the message comes before
    the progress bar, the trials are stored after it, and its time is reported apart."""
    import pneuma_gym.evaluation

    real = pneuma_gym.evaluation.evaluate
    warm: list[float] = []

    def slow_first(*args: object, **kwargs: object):
        if not warm:
            time.sleep(0.6)
            warm.append(time.time())
        return real(*args, **kwargs)

    monkeypatch.setattr(pneuma_gym.evaluation, "evaluate", slow_first)
    monkeypatch.setattr(tuning.run, "COMPILE_NOTICE_S", 0.05)
    out = tmp_path / "run"
    argv = [a for a in _argv("run", scenario, out) if a != "--no-progress"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    notice = err.index("compiling the simulator (once; cached afterwards)")
    assert notice < err.index("cmaes cooperative")  # the progress bar's description
    assert "(not counted in the tuning time)" in err
    assert read_status(out)["session_compile_s"] >= 0.6  # reported apart from the search
    from tuning.search import open_study

    cfg = TuneConfig(**tomllib.loads((out / "config.toml").read_text()))
    stamps = [t.datetime_complete.timestamp() for t in open_study(cfg, out).trials]
    assert min(stamps) >= warm[0]  # no trial was stored during the warm-up


def test_warm_up_is_quiet_once_compiled_and_skipped_on_dask() -> None:
    said: list[str] = []
    cfg = TuneConfig(fast=True)
    tuning.run.warm_up(cfg, said.append)  # compiled by the tests before: no notice
    tuning.run.warm_up(cfg, said.append)
    assert said == []
    assert tuning.run.warm_up(dataclasses.replace(cfg, dask_scheduler="127.0.0.1:1"),
                              said.append) == 0.0


def test_help_texts(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("run", "compare"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        raw = capsys.readouterr().out
        text = " ".join(raw.split())
        # every flag's help says its default at most once
        for chunk in raw.split("\n  --"):
            assert chunk.count("(default:") <= 1, chunk
        if command == "run":
            assert "study name (default: derived from the settings) --dask" in text
        else:
            assert "--controller" not in text and "--study-name" not in text
            assert "(default: runs/compare)" in text and "runs/tune" not in text
        assert f"({FAST_SPEEDUP};" in text
    with pytest.raises(SystemExit):
        main(["--help"])
    top = capsys.readouterr().out
    assert "the committed full version" not in top
    for command in ("run", "compare", "bench", "show", "export", "list"):
        assert f"pneuma-tune {command} " in top, command


def test_the_fast_figure_is_measured_once_and_quoted() -> None:
    """The README gives the measured figure with the benchmark that measured it; --help
    quotes the same figure; no other speed-up of --fast is claimed."""
    readme = (ROOT / "README.md").read_text()
    figure = FAST_SPEEDUP.split()[0]  # "19"
    hits = [m.start() for m in re.finditer(rf"{figure} % less time per evaluation", readme)]
    assert len(hits) == 1
    assert "benchmarks/bench_fast.py" in readme[hits[0] - 600:hits[0] + 600]
    for stale in ("~10 % faster", "about 10 percent", "about 15 percent"):
        assert stale not in readme
    source = (ROOT / "tuning" / "config.py").read_text()
    assert "percent faster" not in source


def test_top_level_help_examples_are_the_readmes(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    top = capsys.readouterr().out.replace("\\\n", " ")
    readme = " ".join((ROOT / "README.md").read_text().split())
    for line in top.splitlines():
        line = line.strip()
        if line.startswith("pneuma-tune ") and " " in line:
            cmd = " ".join(line.split("#")[0].split())
            assert cmd in readme, cmd


def test_no_figures_writes_the_results_and_the_summary_and_a_resume_draws_them(
        tmp_path: Path, scenario: str, capsys: pytest.CaptureFixture[str]) -> None:
    """``--no-figures`` is no setting: the same folder resumed with ``--figures`` draws
    them from the same study, evaluating nothing more."""
    out = tmp_path / "run"
    assert main(_argv("run", scenario, out)) == 0
    text = capsys.readouterr().out
    assert "hand-tuned" in text and "the hand-tuned gains on it:" in text
    assert sorted(p.name for p in out.iterdir()) == [
        "best_gains.json", "config.toml", "history.csv", "run_status.json", "study.journal"]
    before = _history(out / "history.csv")
    assert main(_argv("run", scenario, out, figures=True)) == 0
    for name in ("convergence.png", "tuned_vs_hand_tuned.png", "best_rollout/tracking.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG", name
    assert _history(out / "history.csv") == before


# ------------------------------------------------------------- 5. show, export, list


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory, scenario: str) -> Path:
    out = tmp_path_factory.mktemp("show") / "run"
    assert main(_argv("run", scenario, out, "--budget", "16", "--no-progress")) == 0
    return out


def test_show_a_finished_run(finished_run: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["show", str(finished_run)]) == 0
    text = capsys.readouterr().out
    best = min(_history(finished_run / "history.csv"), key=lambda r: float(r["cost"]))
    assert "state: finished, 16 of 16 evaluations" in text
    assert "trials: 16 complete (0 with a failed rollout), 0 failed, 0 running" in text
    assert f"best: trial {best['trial']}, J = {float(best['cost']):.6g}" in text
    assert re.search(r"cost parts: tracking_mm [0-9.]+ mm, sync_mm [0-9.]+ mm", text)
    for name, unit in (("Kp_a", "1/m"), ("Ki_a", "1/(m s)")):
        assert re.search(rf"\n  {name} +[0-9.e+-]+  {re.escape(unit)}\n", text), name
    assert 'controller = "cooperative"' in text and "fast       = true" in text


def test_export_json_is_loadable_and_toml_holds_the_same(
        finished_run: Path, tmp_path: Path, scenario: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(finished_run)]) == 0
    printed = capsys.readouterr().out
    assert json.loads(printed) == json.loads((finished_run / "best_gains.json").read_text())
    path = tmp_path / "gains.json"
    assert main(["export", str(finished_run), "--out", str(path)]) == 0
    gains = GainSet.load(path)
    best = min(_history(finished_run / "history.csv"), key=lambda r: float(r["cost"]))
    ro = simulate(gains, scenario=scenario, plant="paper-rig", seed=0,
                  solver=TuneConfig(fast=True).solver)
    assert ro.cost.total == pytest.approx(float(best["cost"]), rel=1e-9)
    toml_path = tmp_path / "gains.toml"
    assert main(["export", str(finished_run), "--out", str(toml_path)]) == 0  # by suffix
    data = tomllib.loads(toml_path.read_text())
    assert data["gains"] == gains.as_dict() and data["controller"] == "cooperative"
    assert data["units"]["Kp_a"] == "1/m"
    capsys.readouterr()
    # an existing file is kept unless --force
    assert main(["export", str(finished_run), "--format", "toml", "--out", str(path)]) == 2
    assert "exists" in _error_line(capsys)
    assert GainSet.load(path) == gains
    assert main(["export", str(finished_run), "--format", "toml", "--out", str(path),
                 "--force"]) == 0
    assert tomllib.loads(path.read_text())["gains"] == gains.as_dict()


@pytest.mark.parametrize(("argv", "named"), [
    (["export", "{run}", "--format", "yaml"], "unknown --format 'yaml'"),
    (["export", "{tmp}"], "is not a run folder: it has no config.toml"),
    (["show", "{tmp}/missing"], "is not a folder"),
    (["show", "{cmp}"], "it is a compare folder: its runs are"),
    (["list", "scenario"], "did you mean 'scenarios'"),
])
def test_show_export_list_errors(finished_run: Path, tmp_path: Path, argv: list[str],
                                 named: str, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "cmp" / "pid").mkdir(parents=True)
    (tmp_path / "cmp" / "pid" / "config.toml").write_text(TuneConfig().to_toml())
    argv = [a.format(run=finished_run, tmp=tmp_path, cmp=tmp_path / "cmp") for a in argv]
    assert main(argv) == 2
    assert named in _error_line(capsys)


def test_show_an_unstarted_or_killed_run(tmp_path: Path, scenario: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text(TuneConfig(scenarios=[scenario], out=str(out)).to_toml())
    import subprocess

    gone = subprocess.Popen(["true"])
    gone.wait()
    write_status(out, "running", budget=300)
    status = json.loads((out / "run_status.json").read_text())
    status["pid"] = gone.pid
    (out / "run_status.json").write_text(json.dumps(status))
    assert main(["show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "stopped without finishing (its process is gone: killed?), 0 of 300" in text
    assert "best: none yet" in text
    assert main(["export", str(out)]) == 2
    assert "no finished evaluation" in _error_line(capsys)


@pytest.mark.parametrize(("what", "names"), [
    ("scenarios", list(SCENARIOS)), ("plants", list(PRESETS)),
    ("optimizers", list(OPTIMIZERS)), ("suites", [*SUITES, *PROCEDURAL_SUITES])])
def test_list(what: str, names: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list", what]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    listed = [line.split()[0] for line in lines if not line.startswith("(")]
    assert listed == names
    for line in lines[:len(names)]:
        assert len(line.split(maxsplit=1)) == 2  # a name and a description
    assert set(PRESET_DESCRIPTIONS) == set(PRESETS)


# -------------------------------------------------------------- 6. Pareto, figures


def _rec(number: int, tracking: float, sync: float, failed: bool = False) -> Record:
    return Record(number, np.full(4, 0.1 * (number % 7) - 0.3), tracking + sync,
                  {"tracking_mm": tracking, "sync_mm": sync, "effort": 0.0,
                   "chatter": 0.0, "end_stop_fraction": 0.0}, failed)


def test_pareto_front_lists_each_point_once_with_its_trials() -> None:
    hist = [_rec(0, 2.0, 1.0), _rec(1, 1.0, 2.0), _rec(2, 2.0, 1.0), _rec(3, 3.0, 3.0),
            _rec(4, 1.0, 2.0), _rec(5, 0.5, 0.5, failed=True), _rec(6, 1.5, 1.5)]
    groups = pareto_front(hist)
    assert [[r.number for r in g] for g in groups] == [[1, 4], [6], [0, 2]]


def test_pareto_csv_and_clipped_figure(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    hist = [_rec(i, 1.0 + rng.random(), 0.2 + rng.random()) for i in range(40)]
    hist += [_rec(40, 30.0, 0.01), _rec(41, 0.9, 25.0), _rec(42, 31.0, 26.0)]  # outliers
    hist += [_rec(43, hist[3].parts["tracking_mm"], hist[3].parts["sync_mm"])]  # duplicate
    layout = layout_for("cooperative", "shared")
    clipped = write_pareto(tmp_path, hist, layout)
    assert clipped == 3
    assert (tmp_path / "pareto.png").read_bytes()[:4] == b"\x89PNG"
    rows = _history(tmp_path / "pareto.csv")
    assert list(rows[0]) == ["trial", "tracking_mm", "sync_mm", "cost", *layout.names,
                             "same_point_trials"]
    points = [(r["tracking_mm"], r["sync_mm"]) for r in rows]
    assert len(points) == len(set(points))
    by_number = {r.number: r for r in hist}
    for row in rows:
        rec = by_number[int(row["trial"])]
        assert float(row["tracking_mm"]) == pytest.approx(rec.parts["tracking_mm"])
        np.testing.assert_allclose([float(row[n]) for n in layout.names],
                                   layout.from_normalized(rec.z), rtol=1e-8)


def test_robust_limits_and_clipped_convergence(tmp_path: Path) -> None:
    values = np.array([1.0, 1.1, 1.2, 1.3, 1.25, 40.0])
    assert 1.3 <= robust_upper(values) < 3.0
    assert robust_upper(values, floor=5.0) == 5.0
    hist = [_rec(i, 1.0 + 0.1 * i, 0.5) for i in range(10)] + [
        dataclasses.replace(_rec(10, 0.0, 0.0), cost=1500.0, failed=True)]
    assert plot_convergence(tmp_path / "c.png", hist, TuneConfig(), 2.0) == 1
    assert (tmp_path / "c.png").is_file()


def test_hand_tuned_reference_is_the_objective_of_the_hand_tuned_gains(
        tmp_path: Path, scenario: str) -> None:
    cfg = TuneConfig(scenarios=[scenario], optimizer="random", budget=1, batch=1,
                     fast=True, progress=False, n_plants=2, out=str(tmp_path / "r"))
    res = tuning.run.tune(cfg)  # trial 0 of a random search is the warm start
    assert res.hand_tuned_cost == pytest.approx(res.history[0].cost, rel=1e-12)
    assert (tmp_path / "r" / "tuned_vs_hand_tuned.png").is_file()



def test_output_into_a_closed_pipe_ends_quietly() -> None:
    """`pneuma-tune list scenarios | head -0`: the reader closed the pipe before anything
    was written; the command ends with status 0 and no BrokenPipeError traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "tuning.cli", "list", "scenarios"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the child has imported anything, so its print fails
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
