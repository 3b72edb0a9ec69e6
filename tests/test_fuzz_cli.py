"""Property-based fuzzing of every command line's flags (issue 13).

``pneuma-tune`` (``run``, ``compare``, ``bench``) and the agents' commands
(``python -m agents.train``, ``agents.evaluate``, ``agents.benchmark``, ``agents.oracle``,
``agents.experiments``) get random strings, negative, zero and huge numbers, NaN,
infinities, missing files, folders, files where folders belong, paths whose parent does
not exist and malformed files. A bad value must end the command with exit status 2, a
message on stderr naming the value, no traceback, and nothing written: every test
pre-creates the output folder with files and checks their bytes after a rejected run.

The commands are called in-process (``main(argv)``). The expensive part of each -- the
search of a tuning study, the benchmark's studies, the training envs of ``agents.train``,
the evaluations of the others -- is replaced by a sentinel that raises ``_HeavyError``: a
valid command must reach it (so every check happens before anything heavy starts), an
invalid one must not. A few subprocess smoke tests run the real entry points.

Example counts are small for CI and deterministic (``derandomize=True``);
``PNEUMA_FUZZ_EXAMPLES=N`` runs every property with N examples instead, e.g.
``PNEUMA_FUZZ_EXAMPLES=1000 python -m pytest -q tests/test_fuzz_cli.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
_EXAMPLES = int(os.environ.get("PNEUMA_FUZZ_EXAMPLES", "0"))


def fuzz(n: int) -> settings:
    """Hypothesis settings: ``n`` examples in CI (``PNEUMA_FUZZ_EXAMPLES`` overrides),
    deterministic, no deadline (the first call imports and compiles)."""
    return settings(max_examples=_EXAMPLES or n, deadline=None, derandomize=True,
                    database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


class _HeavyError(Exception):
    """The command got past every check: the heavy work would start now."""


def _heavy(*args: object, **kwargs: object) -> None:
    raise _HeavyError


@dataclass
class Outcome:
    """What a command did: its exit status (None if it reached the sentinel), its output,
    and whether it reached the heavy work."""

    code: int | str | None
    out: str
    err: str
    heavy: bool


def call(main: Callable[[list[str]], int], argv: list[str]) -> Outcome:
    """Run ``main(argv)`` in-process; any exception other than SystemExit and the
    sentinel propagates (a traceback fails the test)."""
    out, err = io.StringIO(), io.StringIO()
    code: int | str | None = None
    heavy = False
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
        except _HeavyError:
            heavy = True
    return Outcome(code, out.getvalue(), err.getvalue(), heavy)


_COUNTER = iter(range(10**9))


#: files of a pre-filled output folder of each command: its own outputs and a user's file
_PREFILLED = {"run": ("config.toml", "best_gains.json", "history.csv", "notes.txt"),
              "compare": ("compare.md", "notes.txt"), "bench": ("benchmark.md", "notes.txt")}


def fresh_out(tmp_path: Path, command: str = "run") -> Path:
    """A new output folder that already holds files of ``command``'s (to check nothing is
    overwritten; a folder of another command's outputs is refused before anything)."""
    folder = tmp_path / f"out{next(_COUNTER)}"
    folder.mkdir()
    for name in _PREFILLED[command]:
        (folder / name).write_bytes(f"keep {name}\n".encode())
    return folder


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def assert_rejected(res: Outcome, names: list[str], folder: Path,
                    before: dict[str, bytes]) -> None:
    """Exit status 2, a message on stderr naming one of ``names``, no traceback, nothing
    written to ``folder``."""
    assert not res.heavy, f"a bad value reached the heavy work: {names}"
    assert res.code == 2, (res.code, res.err)
    assert "Traceback" not in res.err and res.err.strip(), res.err
    last = res.err.strip().splitlines()[-1]
    assert "error" in last, res.err
    assert any(n.lower() in res.err.lower() for n in names if n), (names, res.err)
    assert snapshot(folder) == before, "a rejected command changed its output folder"


def _bad_files(tmp_path: Path) -> dict[str, Path]:
    """Paths of every kind a user gets wrong: missing, a folder, a file where a folder
    belongs, a missing parent, random bytes, an empty file."""
    base = tmp_path / "inputs"
    base.mkdir(exist_ok=True)
    (base / "afile").write_text("x")
    (base / "bytes.bin").write_bytes(bytes(range(256)))
    (base / "empty").write_bytes(b"")
    (base / "folder").mkdir(exist_ok=True)
    return {"missing": base / "missing", "folder": base / "folder",
            "under-a-file": base / "afile" / "x", "missing-parent": base / "no" / "x",
            "bytes": base / "bytes.bin", "empty": base / "empty"}


def _with_suffix(path: Path, suffix: str, tmp_path: Path) -> Path:
    """``path`` with ``suffix`` (a copy of its bytes for a file, the same kind else)."""
    if path.is_dir():
        target = tmp_path / "inputs" / f"{path.name}.d{suffix}"
        target.mkdir(exist_ok=True)
        return target
    target = path.with_name(path.name + suffix)
    if path.is_file():
        target.write_bytes(path.read_bytes())
    return target


# numbers and strings a flag value may be: the parse of argparse (int(), float()) decides
# whether it is a number at all, then the range
_VALUES = st.one_of(
    st.integers(-10**25, 10**25).map(str),
    st.integers(-3, 20).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "NaN", "inf", "-inf", "-0", "0", "1e3", "0x10", "1_000", " 7",
                     "", "--budget", "4294967295", "4294967296", "10000000", "10000001"]),
    st.text(max_size=6),
)


def _as_int(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None


def _as_float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _names(text: str, parsed: object) -> list[str]:
    """What a message about the value ``text`` names: argparse quotes the text, the
    range checks print the parsed number."""
    return [repr(text), text.strip(), "" if parsed is None else str(parsed)]


# =========================================================================== pneuma-tune


@pytest.fixture
def tune_main(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    """``pneuma-tune``'s main with the study's search and the benchmark's studies
    replaced by the sentinel."""
    import tuning.bench
    import tuning.search
    from tuning.cli import main

    monkeypatch.setattr(tuning.search.Search, "run", _heavy)
    monkeypatch.setattr(tuning.bench, "tune_all", _heavy)
    return main


#: count flags of run/compare -> valid range (None: no upper bound)
_TUNE_INTS = {"--budget": (1, 10**7), "--batch": (1, 10**4), "--restarts": (0, 10),
              "--seed": (0, 10**7), "--n-plants": (0, 1000), "--worker": (0, None),
              "--workers": (0, None)}
_TUNE_FLOATS = ("--w-tracking", "--w-sync", "--w-effort", "--w-chatter", "--w-end-stop")


def _tune_argv(command: str, out: Path, *flags: str) -> list[str]:
    """``--force``: the pre-filled ``--out`` of :func:`fresh_out` is no run of these
    settings (its config.toml is not a config), which is refused without it."""
    return [command, "--out", str(out), "--no-progress", "--budget", "2", "--force", *flags]


@fuzz(150)
@given(flag=st.sampled_from([*_TUNE_INTS, *_TUNE_FLOATS]), text=_VALUES)
def test_tune_run_numeric_flags(tmp_path: Path, tune_main, flag: str, text: str) -> None:
    out = fresh_out(tmp_path)
    before = snapshot(out)
    res = call(tune_main, _tune_argv("run", out, f"{flag}={text}"))
    if flag in _TUNE_INTS:
        parsed: object = _as_int(text)
        lo, hi = _TUNE_INTS[flag]
        valid = parsed is not None and lo <= parsed and (hi is None or parsed <= hi)
    else:
        parsed = _as_float(text)
        valid = parsed is not None and math.isfinite(parsed) and parsed >= 0
    event("valid" if valid else "rejected")
    if valid:
        assert res.heavy, (flag, text, res.err)
    else:
        assert_rejected(res, _names(text, parsed), out, before)


@fuzz(60)
@given(text=_VALUES)
def test_tune_compare_eval_plants(tmp_path: Path, tune_main, text: str) -> None:
    out = fresh_out(tmp_path, "compare")
    before = snapshot(out)
    res = call(tune_main, _tune_argv("compare", out, f"--eval-plants={text}"))
    parsed = _as_int(text)
    if parsed is not None and 1 <= parsed <= 1000:
        assert res.heavy, res.err
    else:
        assert_rejected(res, _names(text, parsed), out, before)


@fuzz(80)
@given(flag=st.sampled_from(["--controller", "--layout", "--optimizer", "--scenarios",
                             "--plant", "--suite", "--warm-start", "--study-name"]),
       text=st.one_of(st.text(max_size=12), st.sampled_from(
           ["pid", "per-loop", "tpe", "paper-heave", "ideal", "train-v0-quick", "none",
            "hand-tuned", "paper-rgi", "x.csv", "x.toml", "x.json", "a\x00b"])))
def test_tune_run_text_flags(tmp_path: Path, tune_main, flag: str, text: str) -> None:
    """A random word as a name: accepted only if it names something (then the run
    starts), else exit 2 naming it."""
    out = fresh_out(tmp_path)
    before = snapshot(out)
    res = call(tune_main, _tune_argv("run", out, f"{flag}={text}"))
    event("accepted" if res.heavy else "rejected")
    if res.heavy:
        valid = {"--controller": ("pid", "cooperative"), "--layout": ("shared", "per-loop"),
                 "--optimizer": ("cmaes", "de", "nelder-mead", "tpe", "random", "nsga2"),
                 "--plant": ("ideal", "paper-rig"), "--warm-start": ("hand-tuned", "none"),
                 }.get(flag)
        assert valid is None or text in valid, (flag, text)
        assert flag != "--suite" or text in ("", "train-v0", "train-v0-quick", "val-v0",
                                             "val-v0-quick", "test-v0", "test-v0-quick")
        assert "\x00" not in text
        return
    assert_rejected(res, [repr(text), text], out, before)


@pytest.mark.parametrize("kind", ["missing", "folder", "under-a-file", "missing-parent",
                                  "bytes", "empty"])
@pytest.mark.parametrize(("flag", "suffix"), [("--scenarios", ".csv"),
                                              ("--scenarios", ".toml"),
                                              ("--plant", ".toml"), ("--warm-start", ".json"),
                                              ("--config", ".toml")])
def test_tune_run_input_files(tmp_path: Path, tune_main, flag: str, suffix: str,
                              kind: str) -> None:
    path = _with_suffix(_bad_files(tmp_path)[kind], suffix, tmp_path)
    out = fresh_out(tmp_path)
    before = snapshot(out)
    res = call(tune_main, _tune_argv("run", out, flag, str(path)))
    if kind == "empty" and flag == "--config":
        assert res.heavy, res.err  # an empty config: no settings (an empty plant: refused)
        return
    assert_rejected(res, [str(path)], out, before)


@pytest.mark.parametrize("command", ["run", "compare", "bench"])
@pytest.mark.parametrize("kind", ["file", "under-a-file", "nul", "missing-parent"])
def test_tune_output_folders(tmp_path: Path, tune_main, command: str, kind: str) -> None:
    files = _bad_files(tmp_path)
    target = {"file": files["bytes"], "under-a-file": files["under-a-file"],
              "nul": tmp_path / "a\x00b", "missing-parent": tmp_path / "new" / "deeper"}[kind]
    inputs = tmp_path / "inputs"
    before = snapshot(inputs)
    argv = ([command, "--out", str(target)] if command == "bench"
            else _tune_argv(command, target))
    res = call(tune_main, [*argv, "--no-progress"] if command == "bench" else argv)
    if kind == "missing-parent":  # created when the outputs are written
        assert res.heavy, res.err
        return
    assert_rejected(res, [str(target), repr(str(target))], inputs, before)


@pytest.mark.parametrize(("argv", "named"), [
    (["--storage", "garbage://x"], "garbage://x"),
    (["--storage", "sqlite:////nonexistent-folder/x.db"], "nonexistent-folder"),
    (["--study-name", "a\x00b"], "a\\x00b"),
    (["--budget", "5", "--batch", "0"], "--batch"),
    (["--bogus", "1"], "--bogus"),
])
def test_tune_run_other_flags(tmp_path: Path, tune_main, argv: list[str], named: str) -> None:
    out = fresh_out(tmp_path)
    before = snapshot(out)
    assert_rejected(call(tune_main, _tune_argv("run", out, *argv)), [named], out, before)


_CONFIG_KEYS = ["controller", "layout", "scenarios", "plant", "suite", "n_plants", "optimizer",
                "budget", "batch", "restarts", "seed", "worker", "workers", "warm_start",
                "w_tracking", "w_sync", "fast", "storage", "study_name", "progress",
                "bogus", "budgett", "out"]
_CONFIG_VALUES = st.one_of(
    st.integers(-10**20, 10**20), st.integers(-2, 20), st.floats(allow_nan=True),
    st.booleans(), st.text(max_size=6), st.lists(st.text(max_size=4), max_size=2),
    st.sampled_from(["pid", "shared", "paper-heave", "ideal", "tpe", "none", "train-v0"]),
    st.lists(st.sampled_from(["paper-heave", "steps"]), min_size=1, max_size=2))


@fuzz(100)
@given(doc=st.dictionaries(st.sampled_from(_CONFIG_KEYS), _CONFIG_VALUES, max_size=5))
def test_tune_run_config_files(tmp_path: Path, tune_main, doc: dict) -> None:
    """A random --config TOML document (known and unknown keys, any TOML type, in and
    out of range): the run starts, or exit 2 naming the file or the key; never a
    traceback, nothing written."""
    import tomli_w

    out = fresh_out(tmp_path)
    doc.pop("out", None)
    config = tmp_path / f"config{next(_COUNTER)}.toml"
    config.write_text(tomli_w.dumps(doc))
    before = snapshot(out)
    res = call(tune_main, ["run", "--config", str(config), "--out", str(out),
                           "--no-progress", "--force"])
    event("accepted" if res.heavy else "rejected")
    if not res.heavy:
        assert_rejected(res, [str(config), *doc, *(f"--{k.replace('_', '-')}" for k in doc),
                              "scenario", "plant", "suite"], out, before)


def test_tune_run_corrupt_journal(tmp_path: Path, tune_main) -> None:
    """An --out whose study.journal is not an optuna journal: exit 2 naming it, the file
    kept as it was."""
    out = tmp_path / "journal-only"  # no config.toml: a journal alone may be a study
    out.mkdir()                       # made elsewhere, so it is opened (and refused)
    (out / "study.journal").write_bytes(b"not a journal\n")
    before = snapshot(out)
    argv = [a for a in _tune_argv("run", out) if a != "--force"]
    assert_rejected(call(tune_main, argv), ["study.journal"], out, before)


def test_tune_compare_checks_before_the_first_study(tmp_path: Path, tune_main) -> None:
    """A gains file as --warm-start holds one controller's gains: compare (which tunes
    both) refuses it before the PID study runs; so with an unusable --results."""
    gains = tmp_path / "pid.json"
    gains.write_text(json.dumps({"controller": "pid", "layout": "shared",
                                 "gains": {"Kp": 40, "Ki": 20, "Kd": 0.3}}))
    (tmp_path / "afile").write_text("x")
    for argv, named in ((["--warm-start", str(gains)], str(gains)),
                        (["--results", str(tmp_path / "afile")], "afile")):
        out = fresh_out(tmp_path, "compare")
        before = snapshot(out)
        assert_rejected(call(tune_main, _tune_argv("compare", out, *argv)), [named], out,
                        before)


@fuzz(40)
@given(text=st.one_of(st.text(max_size=8), st.sampled_from(["quick", "full", "Quick", ""])))
def test_tune_bench_suite(tmp_path: Path, tune_main, text: str) -> None:
    out = fresh_out(tmp_path, "bench")
    before = snapshot(out)
    res = call(tune_main, ["bench", f"--suite={text}", "--out", str(out), "--no-progress"])
    if text in ("quick", "full"):
        assert res.heavy, res.err
    else:
        assert_rejected(res, [repr(text)], out, before)


def test_tune_errors_go_to_stderr(tmp_path: Path, tune_main,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = fresh_out(tmp_path)
    assert tune_main(_tune_argv("run", out, "--seed", "-1")) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == "pneuma-tune: error: --seed = -1 must be in [0, 10000000]\n"


# =========================================================================== agents.train


@pytest.fixture
def train_main(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    """``agents.train``'s main with the training envs replaced by the sentinel: the
    spec, the hyperparameters, the env arguments (one env is built) and the run folder
    are checked before it."""
    import agents.train

    monkeypatch.setattr(agents.train, "make_train_env", _heavy)
    return agents.train.main


_TRAIN_INTS = {"--seed": (0, 2**32 - 1), "--timesteps": (1, 10**12), "--n-envs": (1, 1024),
               "--eval-freq": (1, 10**12), "--checkpoint-freq": (1, 10**12)}


def _train_argv(out: Path, *flags: str) -> list[str]:
    return ["--out", str(out), "--no-progress", *flags]


@fuzz(100)
@given(flag=st.sampled_from(list(_TRAIN_INTS)), text=_VALUES)
def test_train_numeric_flags(tmp_path: Path, train_main, flag: str, text: str) -> None:
    out = fresh_out(tmp_path)
    before = snapshot(out)
    res = call(train_main, _train_argv(out, f"{flag}={text}"))
    parsed = _as_int(text)
    lo, hi = _TRAIN_INTS[flag]
    event("valid" if parsed is not None and lo <= parsed <= hi else "rejected")
    if parsed is not None and lo <= parsed <= hi:
        assert res.heavy, (flag, text, res.err)
    else:
        assert_rejected(res, _names(text, parsed), out, before)


# hyperparameters: key -> (values that must be rejected, values that must be accepted)
_HYPERPARAMS = {
    "learning_rate": (["nan", "inf", "-1e-3", "0", "abc", "lin_nan", "lin_-1"],
                      ["1e-4", "lin_3e-4"]),
    "gamma": (["1.5", "-0.1", "nan", "abc", "[1]"], ["0.9", "1"]),
    "n_steps": (["-1", "0", "2.5", "nan", "x"], ["64"]),
    "batch_size": (["0", "-64", "inf"], ["32"]),
    "clip_range": (["0", "-0.2", "nan"], ["0.1", "lin_0.2"]),
    "max_grad_norm": (["0", "-1", "inf"], ["0.5"]),
    "vf_coef": (["-0.5", "nan"], ["0.5"]),
    "gae_lambda": (["1.01", "nan"], ["0.95"]),
    "ent_coef": (["nan", "inf"], ["0.01"]),
    "no_such_key": (["1"], []), "learning_rat": (["1e-3"], []), "seed": (["3"], []),
    "policy_kwargs": (["__import__('os')", "dict(a=os.system)", "[1, 2]"],
                      ["dict(net_arch=[32])"]),
}


@pytest.mark.parametrize(("key", "value", "valid"), [
    (k, v, ok) for k, (bad, good) in _HYPERPARAMS.items()
    for ok, values in ((False, bad), (True, good)) for v in values])
def test_train_hyperparams(tmp_path: Path, train_main, key: str, value: str,
                           valid: bool) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("keep")
    before = snapshot(out)
    res = call(train_main, _train_argv(out, "--hyperparams", f"{key}:{value}"))
    if valid:
        assert res.heavy, res.err
    else:
        assert_rejected(res, [key], out, before)


# decision_interval_s is left to tests/test_fuzz_envs.py (the envs' own arguments): a
# huge interval allocates its window of ticks (IntervalRows.window) when the env is built
@fuzz(60)
@given(key=st.sampled_from(["suite", "scenario", "plant", "base_gains", "max_scale",
                            "preview_intervals", "reward_scale", "action_mode",
                            "controller", "render_mode", "suit", "bogus"]),
       text=st.one_of(_VALUES, st.sampled_from(["train-v0", "paper-heave", "ideal", "2.0",
                                                "scale", "pid", "missing.json", "none"])))
def test_train_env_kwargs(tmp_path: Path, train_main, key: str, text: str) -> None:
    """Any env argument: rejected (exit 2, naming the argument or its value, nothing
    written) or accepted by the env; never a traceback."""
    out = tmp_path / f"run{next(_COUNTER)}"
    out.mkdir()
    (out / "keep.txt").write_text("keep")
    before = snapshot(out)
    res = call(train_main, _train_argv(out, "--env-kwargs", f"{key}:{text}"))
    event("accepted" if res.heavy else "rejected")
    if not res.heavy:
        assert_rejected(res, [key, text.strip(), "env argument"], out, before)
        assert "env argument" in res.err or "--env-kwargs" in res.err, res.err


@pytest.mark.parametrize("kind", ["missing", "folder", "bytes", "empty", "under-a-file"])
@pytest.mark.parametrize("what", ["conf-file", "base_gains", "out", "resume-config"])
def test_train_files(tmp_path: Path, train_main, kind: str, what: str) -> None:
    files = _bad_files(tmp_path)
    path = files[kind]
    inputs = tmp_path / "inputs"
    out = tmp_path / "run"
    if what == "out":
        if kind in ("missing", "folder"):
            assert call(train_main, ["--out", str(path), "--no-progress"]).heavy
            return  # a new run folder, an empty one: valid
        argv, watched = ["--out", str(path), "--no-progress"], inputs
    elif what == "conf-file":
        argv, watched = _train_argv(out, "--conf-file", str(path)), inputs
    elif what == "base_gains":
        argv, watched = _train_argv(out, "--env-kwargs", f"base_gains:{path}"), inputs
    else:  # --resume of a run folder whose config.json is this file
        if kind in ("missing", "under-a-file", "folder"):
            return
        out.mkdir()
        (out / "config.json").write_bytes(path.read_bytes())
        argv, watched = _train_argv(out, "--resume"), out
    before = snapshot(watched)
    res = call(train_main, argv)
    if what == "conf-file" and kind == "empty":
        assert_rejected(res, ["must map env ids"], watched, before)
        return
    assert_rejected(res, [str(path), str(out), "config.json"], watched, before)
    assert not (what != "resume-config" and out.exists())


# =========================================================================== agents.evaluate


def _run_folder(tmp_path: Path, config: object | bytes | None, model: bytes | None) -> Path:
    run = tmp_path / f"run{next(_COUNTER)}"
    run.mkdir()
    if config is not None:
        (run / "config.json").write_bytes(
            config if isinstance(config, bytes) else json.dumps(config).encode())
    if model is not None:
        (run / "best_model.zip").write_bytes(model)
    return run


_SPEC = {"env_id": "PneumaGym/GainScheduling-v0", "algo": "ppo", "seed": 0}


@pytest.mark.parametrize(("config", "model", "named"), [
    (None, None, "has no config.json"),
    (bytes(range(256)), None, "not UTF-8"),
    (b"{not json", None, "not valid JSON"),
    ([1, 2], None, "lacks the 'spec'"),
    ({"spec": {**_SPEC, "env_id": "x"}, "hyperparams": {}}, None, "env id"),
    ({"spec": {"algo": "ppo"}, "hyperparams": {}}, None, "lacks env_id"),
    ({"spec": {**_SPEC, "algo": "a2c"}, "hyperparams": {}}, None, "algorithm"),
    ({"spec": {**_SPEC, "seed": -3}, "hyperparams": {}}, None, "seed"),
    ({"spec": _SPEC, "hyperparams": {"env_kwargs": 3}}, None, "env_kwargs"),
    ({"spec": _SPEC, "hyperparams": {}}, None, "has no best_model.zip"),
    ({"spec": _SPEC, "hyperparams": {}}, b"not a zip", "cannot be loaded"),
])
def test_evaluate_run_folders(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, config,
                              model, named: str) -> None:
    import agents.evaluate

    monkeypatch.setattr(agents.evaluate, "play_suite", _heavy)
    run = _run_folder(tmp_path, config, model)
    before = snapshot(run)
    assert_rejected(call(agents.evaluate.main, [str(run)]), [named], run, before)


@fuzz(40)
@given(text=st.one_of(st.text(max_size=8), st.sampled_from(["test-v0", "val-v0", "x"])),
       which=st.sampled_from(["best", "final", "worst"]))
def test_evaluate_flags(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str,
                        which: str) -> None:
    import agents.evaluate

    monkeypatch.setattr(agents.evaluate, "load_agent", _heavy)
    run = _run_folder(tmp_path, {"spec": _SPEC, "hyperparams": {}}, None)
    before = snapshot(run)
    res = call(agents.evaluate.main, [str(run), f"--suite={text}", f"--which={which}"])
    from pneuma_gym.protocol import list_suites

    if text in list_suites() and which != "worst":
        assert res.heavy, res.err
    else:
        assert_rejected(res, [repr(text), repr(which)], run, before)


# =========================================================================== agents.benchmark


def _gains_dir(tmp_path: Path, controller: str = "cooperative", seeds=range(5),
               bad: bytes | None = None) -> Path:
    folder = tmp_path / f"fixed{next(_COUNTER)}"
    gains = ({"Kp_a": 40, "Ki_a": 20, "Kp_d": 40, "Ki_d": 10} if controller == "cooperative"
             else {"Kp": 40, "Ki": 20, "Kd": 0.3})
    for s in seeds:
        (folder / f"cmaes-s{s}").mkdir(parents=True)
        (folder / f"cmaes-s{s}" / "best_gains.json").write_bytes(bad or json.dumps(
            {"controller": controller, "layout": "shared", "gains": gains}).encode())
    return folder


@pytest.fixture
def bench_main(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    import agents.benchmark

    monkeypatch.setattr(agents.benchmark, "fixed_baseline", _heavy)
    return agents.benchmark.main


def test_benchmark_flags(tmp_path: Path, bench_main) -> None:
    files = _bad_files(tmp_path)
    csv_cols = tmp_path / "inputs" / "cols.csv"
    csv_cols.write_text("a,b\n1,2\n")
    cases = [
        (["--suite", "nope"], "'nope'"), (["--suite", ""], "''"),
        (["--out", str(files["bytes"])], "bytes.bin"),
        (["--out", str(files["under-a-file"])], "afile"),
        (["--results", str(files["bytes"])], "bytes.bin"),
        (["--fixed-from", str(files["missing"])], "missing"),
        (["--fixed-from", str(files["folder"])], "folder"),
        (["--fixed-from", str(_gains_dir(tmp_path, seeds=[0]))], "cmaes-s1"),
        (["--fixed-from", str(_gains_dir(tmp_path, "pid"))], "pid/shared"),
        (["--fixed-from", str(_gains_dir(tmp_path, bad=b"\xff"))], "not UTF-8"),
        (["--tuner-csv", str(files["bytes"])], "bytes.bin"),
        (["--tuner-csv", str(files["folder"])], "folder"),
        (["--tuner-csv", str(csv_cols)], "lacks the columns"),
    ]
    for argv, named in cases:
        out = fresh_out(tmp_path)
        before = snapshot(out)
        full = ["--out", str(out), *argv] if "--out" not in argv else argv
        assert_rejected(call(bench_main, [*full, "--no-progress"]), [named], out, before)
    out = fresh_out(tmp_path)
    for argv in ([], ["--fixed-from", str(_gains_dir(tmp_path))],
                 ["--tuner-csv", str(files["missing"])], ["--suite", "full"]):
        assert call(bench_main, ["--out", str(out), "--no-progress", *argv]).heavy


# =========================================================================== agents.oracle


@pytest.fixture
def oracle_main(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    import agents.oracle

    monkeypatch.setattr(agents.oracle, "choose_fixed", _heavy)
    return agents.oracle.main


_ITEMS = st.one_of(st.integers(-2, 40).map(str), st.sampled_from(["a", "", " 3", "1.5",
                                                                   "1e3", "0"]))


@st.composite
def _number_lists(draw: st.DrawFn, n: int, lo: int) -> str:
    """A comma-separated list: mostly ``n`` valid whole numbers >= ``lo``, sometimes
    anything."""
    if draw(st.integers(0, 3)):
        values = draw(st.lists(st.integers(lo, 40), min_size=n, max_size=n, unique=True))
        return ",".join(map(str, values))
    return ",".join(draw(st.lists(_ITEMS, max_size=4)))


@st.composite
def _oracle_lists(draw: st.DrawFn) -> tuple[str, str, str]:
    n = draw(st.integers(1, 3))
    return (draw(_number_lists(n, 1)), draw(_number_lists(n, 1)), draw(_number_lists(n, 2)))


@fuzz(150)
@given(lists=_oracle_lists(),
       ints=st.dictionaries(st.sampled_from(["--seed", "--fixed-budget", "--residual-budget"]),
                            _VALUES, max_size=2),
       cases=st.sampled_from(["roll", "0,1", "nope", "roll,17", "", "heave-steps,roll"]))
def test_oracle_flags(tmp_path: Path, oracle_main, lists: tuple[str, str, str],
                      ints: dict[str, str], cases: str) -> None:
    """Random lists of numbers, counts and cases: the oracle starts only if every value
    obeys its rule (whole numbers, segments and budgets >= 1, populations >= 2, equal
    lengths, no repeated segment, seed in [0, 2**32 - 2], known cases), else exit 2."""
    segments, budgets, pops = lists
    out = fresh_out(tmp_path)
    before = snapshot(out)
    argv = ["--segments", segments, "--schedule-budget", budgets, "--schedule-popsize", pops,
            "--cases", cases, "--fixed-dir", str(_gains_dir(tmp_path)), "--out", str(out),
            "--results", str(out / "results"),
            *(f"{k}={v}" for k, v in ints.items())]
    res = call(oracle_main, argv)
    event("started" if res.heavy else "rejected")
    if not res.heavy:
        assert_rejected(res, ["--segments", "--schedule", "--cases", "case", *ints, "--seed",
                              "--fixed-budget", "--residual-budget", "argument"], out, before)
        return

    def numbers(text: str) -> list[int]:
        items = [i for i in text.split(",") if i.strip()]
        return [int(i) for i in items]  # raises if the oracle accepted a non-number

    seg, bud, pop = numbers(segments), numbers(budgets), numbers(pops)
    assert seg and len(seg) == len(bud) == len(pop) and len(set(seg)) == len(seg)
    assert min(seg) >= 1 and min(bud) >= 1 and min(pop) >= 2
    for k, v in ints.items():
        value = int(v)
        assert value >= (0 if k == "--seed" else 1) and (k != "--seed" or value < 2**32 - 1)
    assert cases in ("roll", "0,1", "heave-steps,roll")


@pytest.mark.parametrize(("argv", "named"), [
    (["--suite", "nope"], "nope"), (["--quick-suite", "x"], "'x'"),
    (["--val-suite", ""], "''"), (["--residual-cases", "nope"], "nope"),
    (["--schedule-case", "pitch"], "--schedule-case"),
    (["--fixed-dir", "MISSING"], "MISSING"), (["--fixed-dir", "PID"], "pid/shared"),
    (["--fixed-dir", "BYTES"], "not UTF-8"), (["--out", "FILE"], "FILE"),
    (["--results", "UNDER"], "afile"), (["--seed", "-1"], "--seed"),
    (["--seed", "4294967295"], "--seed"), (["--fixed-budget", "abc"], "'abc'"),
])
def test_oracle_other_flags(tmp_path: Path, oracle_main, argv: list[str], named: str) -> None:
    files = _bad_files(tmp_path)
    subst = {"MISSING": str(files["missing"]), "PID": str(_gains_dir(tmp_path, "pid")),
             "BYTES": str(_gains_dir(tmp_path, bad=bytes(range(256)))),
             "FILE": str(files["bytes"]), "UNDER": str(files["under-a-file"])}
    argv = [subst.get(a, a) for a in argv]
    named = subst.get(named, named)
    out = fresh_out(tmp_path)
    before = snapshot(out)
    base = ["--fixed-dir", str(_gains_dir(tmp_path)), "--out", str(out), "--results",
            str(out / "results"), "--cases", "roll"]
    assert_rejected(call(oracle_main, [*base, *argv]), [named], out, before)
    assert call(oracle_main, base).heavy  # the same without the bad flag starts


# =========================================================================== agents.experiments


@pytest.mark.parametrize("kind", ["missing", "folder", "bytes", "empty", "pid", "out-file",
                                  "results-under-a-file"])
def test_experiments_flags(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    import agents.experiments
    import pneuma_gym.protocol

    monkeypatch.setattr(pneuma_gym.protocol, "evaluate_suite", _heavy)
    monkeypatch.setattr(agents.experiments, "run_experiment", _heavy)
    files = _bad_files(tmp_path)
    good = _gains_dir(tmp_path, seeds=[0]) / "cmaes-s0" / "best_gains.json"
    out = fresh_out(tmp_path)
    fixed = {"pid": _gains_dir(tmp_path, "pid", seeds=[0]) / "cmaes-s0" / "best_gains.json",
             "out-file": good, "results-under-a-file": good}.get(kind, files.get(kind))
    argv = ["--fixed", str(fixed), "--out", str(files["bytes"] if kind == "out-file" else out),
            "--results", str(files["under-a-file"] if kind.startswith("results") else out)]
    before = snapshot(out)
    named = {"pid": "pid/shared", "out-file": "bytes.bin",
             "results-under-a-file": "afile"}.get(kind, str(fixed))
    assert_rejected(call(agents.experiments.main, argv), [named], out, before)
    assert call(agents.experiments.main, ["--fixed", str(good), "--out", str(out),
                                          "--results", str(out)]).heavy


# =========================================================================== subprocess smoke


def _python() -> str:
    return sys.executable


@pytest.mark.parametrize("argv", [
    ["-m", "tuning.cli", "run", "--seed", "-1", "--out", "{out}"],
    ["-m", "agents.oracle", "--segments", "a", "--out", "{out}"],
    ["-m", "agents.train", "--out", "{file}", "--no-progress"],
])
def test_real_entry_points_exit_2_without_a_traceback(tmp_path: Path, argv: list[str]) -> None:
    out = fresh_out(tmp_path)
    file = tmp_path / "afile"
    file.write_text("x")
    before = snapshot(out)
    argv = [a.format(out=out, file=file) for a in argv]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([_python(), *argv], capture_output=True, text=True, cwd=tmp_path,
                          env=env, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], proc.stderr
    assert snapshot(out) == before and file.read_text() == "x"
