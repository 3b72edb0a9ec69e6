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


def fresh_out(tmp_path: Path) -> Path:
    """A new output folder that already holds a run's files (to check nothing is
    overwritten)."""
    folder = tmp_path / f"out{next(_COUNTER)}"
    folder.mkdir()
    for name in ("config.toml", "best_gains.json", "history.csv", "notes.txt"):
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
    return [command, "--out", str(out), "--no-progress", "--budget", "2", *flags]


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
    out = fresh_out(tmp_path)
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
        assert flag != "--suite" or text in ("train-v0", "train-v0-quick", "val-v0",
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
    if kind == "empty" and flag in ("--plant", "--config"):
        assert res.heavy, res.err  # an empty TOML file: the ideal preset, no settings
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


def test_tune_run_corrupt_journal(tmp_path: Path, tune_main) -> None:
    """An --out whose study.journal is not an optuna journal: exit 2 naming it, the file
    kept as it was."""
    out = fresh_out(tmp_path)
    (out / "study.journal").write_bytes(b"not a journal\n")
    before = snapshot(out)
    assert_rejected(call(tune_main, _tune_argv("run", out)), ["study.journal"], out, before)


def test_tune_compare_checks_before_the_first_study(tmp_path: Path, tune_main) -> None:
    """A gains file as --warm-start holds one controller's gains: compare (which tunes
    both) refuses it before the PID study runs; so with an unusable --results."""
    gains = tmp_path / "pid.json"
    gains.write_text(json.dumps({"controller": "pid", "layout": "shared",
                                 "gains": {"Kp": 40, "Ki": 20, "Kd": 0.3}}))
    (tmp_path / "afile").write_text("x")
    for argv, named in ((["--warm-start", str(gains)], str(gains)),
                        (["--results", str(tmp_path / "afile")], "afile")):
        out = fresh_out(tmp_path)
        before = snapshot(out)
        assert_rejected(call(tune_main, _tune_argv("compare", out, *argv)), [named], out,
                        before)


@fuzz(40)
@given(text=st.one_of(st.text(max_size=8), st.sampled_from(["quick", "full", "Quick", ""])))
def test_tune_bench_suite(tmp_path: Path, tune_main, text: str) -> None:
    out = fresh_out(tmp_path)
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
