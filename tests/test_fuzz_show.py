"""Property-based fuzzing of the read-only commands ``pneuma-tune show``, ``export`` and
``list`` on damaged run folders.

A real run folder (a two-evaluation study) is damaged one file at a time: random bytes,
truncated at a random byte, emptied, deleted, or replaced by a folder (tests run as root,
so a file made unreadable by ``chmod 000`` would still be read: a folder where the file
belongs is what cannot be read). ``show`` and ``export`` must then either work or end with
exit status 2 and one line on stderr naming the damaged file, never a traceback; and
whatever happens, the run folder is byte for byte as it was (no lock file, no repaired
journal, no new study) and ``export --out`` writes no file on an error. ``list`` gets
random words. The commands run in-process (``main(argv)``); the one study is made once.
``PNEUMA_FUZZ_EXAMPLES=N`` runs N examples per property.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tuning.cli import main
from tuning.show import LISTS

_EXAMPLES = int(os.environ.get("PNEUMA_FUZZ_EXAMPLES", "0"))
#: the files of a run folder that show / export read or may meet
TARGETS = ("config.toml", "run_status.json", "study.journal", "best_gains.json",
           "history.csv")
#: the files whose damage must be an error (what show reads to say anything at all)
ESSENTIAL = ("config.toml",)


def fuzz(n: int) -> settings:
    return settings(max_examples=_EXAMPLES or n, deadline=None, derandomize=True,
                    database=None, suppress_health_check=[HealthCheck.too_slow,
                                                          HealthCheck.function_scoped_fixture])


def _call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code  # type: ignore[assignment]
    return code, out.getvalue(), err.getvalue()


def _snapshot(folder: Path) -> dict[str, tuple[bool, bytes]]:
    """Every name under ``folder`` -> (is a folder, bytes of a file)."""
    return {str(p.relative_to(folder)): (p.is_dir(), b"" if p.is_dir() else p.read_bytes())
            for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished two-evaluation run of 0.2 s of paper-heave, without figures' extras."""
    base = tmp_path_factory.mktemp("run")
    scen = base / "short.toml"
    scen.write_text('type = "named"\nscenario = "paper-heave"\nduration_s = 0.2\n')
    out = base / "run"
    code, _, err = _call(["run", "--scenarios", str(scen), "--optimizer", "random",
                          "--budget", "2", "--batch", "2", "--fast", "--no-progress",
                          "--no-figures", "--out", str(out)])
    assert code == 0, err
    for name in TARGETS:
        assert (out / name).is_file(), name
    return out


@st.composite
def damages(draw: st.DrawFn) -> tuple[str, str, bytes | int | None]:
    """(file, how, data): random bytes, a truncation point, or nothing."""
    target = draw(st.sampled_from(TARGETS))
    how = draw(st.sampled_from(("bytes", "truncate", "empty", "delete", "folder")))
    data: bytes | int | None = None
    if how == "bytes":
        data = draw(st.one_of(st.binary(max_size=300),
                              st.sampled_from([b"\x00" * 64, b"\xff\xfe garbage",
                                               b'{"state": 3}', b"[1, 2]", b"x = 1\n",
                                               b'{"op_code": 0}\n'])))
    elif how == "truncate":
        data = draw(st.floats(0.0, 1.0))  # the fraction kept
    return target, how, data


def _damage(folder: Path, target: str, how: str, data: bytes | float | None) -> None:
    path = folder / target
    if how == "bytes":
        assert isinstance(data, bytes)
        path.write_bytes(data)
    elif how == "truncate":
        assert isinstance(data, float)
        raw = path.read_bytes()
        path.write_bytes(raw[:int(len(raw) * data)])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "delete":
        path.unlink()
    else:
        path.unlink()
        path.mkdir()
        (path / "inner").write_text("x")


_COUNTER = iter(range(10**9))


@fuzz(60)
@given(damage=damages(), command=st.sampled_from(("show", "export", "export-out")))
def test_a_damaged_run_folder_is_shown_or_named_never_changed(
        run_dir: Path, tmp_path: Path, damage: tuple[str, str, bytes | float | None],
        command: str) -> None:
    target, how, data = damage
    folder = tmp_path / f"run{next(_COUNTER)}"
    shutil.copytree(run_dir, folder)
    _damage(folder, target, how, data)
    before = _snapshot(folder)
    out_file = tmp_path / f"export{next(_COUNTER)}" / "gains.json"
    argv = {"show": ["show", str(folder)], "export": ["export", str(folder)],
            "export-out": ["export", str(folder), "--out", str(out_file)]}[command]
    code, out, err = _call(argv)
    event(f"{target} {how}: exit {code}")
    assert "Traceback" not in err, err
    assert _snapshot(folder) == before, "reading a run changed it"
    if code == 0:
        assert target not in ESSENTIAL or how == "truncate", (target, how)
        assert out.strip() or out_file.is_file()
        return
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pneuma-tune: error: "), err
    assert target in err or str(folder) in err, err
    assert not out_file.parent.exists(), "a failed export wrote its --out"


@pytest.mark.parametrize(("target", "how", "says"), [
    ("config.toml", "bytes", "config.toml"),
    ("config.toml", "folder", "config.toml"),
    ("study.journal", "folder", "study.journal"),
    ("study.journal", "bytes", "study.journal"),
])
def test_damage_that_hides_the_study_is_an_error(run_dir: Path, tmp_path: Path, target: str,
                                                  how: str, says: str) -> None:
    """A config or a journal that cannot be read is named, not taken for "no trials
    yet" (a journal replaced by a folder used to show an empty study)."""
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    _damage(folder, target, how, b"\x00\xff not toml nor json")
    before = _snapshot(folder)
    for argv in (["show", str(folder)], ["export", str(folder)]):
        code, _, err = _call(argv)
        assert code == 2 and says in err and "Traceback" not in err, (argv, err)
    assert _snapshot(folder) == before


def test_show_and_export_leave_a_sound_run_byte_for_byte(run_dir: Path,
                                                         tmp_path: Path) -> None:
    """Showing a run used to append a create-study record to its journal each time."""
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    before = _snapshot(folder)
    for argv in (["show", str(folder)], ["export", str(folder)], ["show", str(folder)]):
        code, out, err = _call(argv)
        assert code == 0 and out.strip(), err
    assert "trials: 2 complete" in _call(["show", str(folder)])[1]
    assert _snapshot(folder) == before


@fuzz(40)
@given(what=st.one_of(st.text(max_size=12).filter(lambda w: not w.startswith("-")),
                      st.sampled_from([*LISTS, "plant", "Scenarios", ""])))
def test_list_names_what_it_lists(what: str) -> None:
    code, out, err = _call(["list", what])
    assert "Traceback" not in err
    if what in LISTS:
        assert code == 0 and out.strip(), err
    else:
        assert code == 2 and not out, (code, out)
        assert err.strip().splitlines()[-1].startswith("pneuma-tune"), err
        assert repr(what) in err or what in err, err
