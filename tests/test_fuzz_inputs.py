"""Property-based fuzzing of every input read from a file (issue 13).

Scenario CSV and TOML files, plant TOML files and gain JSON files (``best_gains.json`` as
``--warm-start`` and the envs' ``base_gains`` read it) get random bytes, random documents,
wrong headers, keys and types, NaN and infinities, huge numbers and unit slips. Each loader
must either return a valid object or raise its documented error (``ScenarioError``,
``ParameterError``) with a message that names the file, line, column or field and the
valid range -- never a raw ``KeyError``, ``TypeError``, ``UnicodeDecodeError``, ...

The example counts are small for CI and deterministic (``derandomize=True``);
``PNEUMA_FUZZ_EXAMPLES=N`` runs every property with N examples instead, e.g.
``PNEUMA_FUZZ_EXAMPLES=2000 python -m pytest -q tests/test_fuzz_inputs.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from pneuma_gym.toml_files import MAX_TEXT_BYTES, check_output_dir, read_text, read_toml

_EXAMPLES = int(os.environ.get("PNEUMA_FUZZ_EXAMPLES", "0"))


def fuzz(n: int) -> settings:
    """Hypothesis settings: ``n`` examples in CI (``PNEUMA_FUZZ_EXAMPLES`` overrides),
    deterministic, no deadline (the first call may compile or import)."""
    return settings(max_examples=_EXAMPLES or n, deadline=None, derandomize=True,
                    database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


_COUNTER = iter(range(10**9))


def _write(folder: Path, suffix: str, data: bytes | str) -> Path:
    """A fresh file in ``folder`` (hypothesis reuses the function's tmp_path)."""
    path = folder / f"f{next(_COUNTER)}{suffix}"
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    path.write_bytes(data)
    return path


# =========================================================================== any file


@pytest.mark.parametrize("case", ["missing", "folder", "nul", "huge", "latin-1", "bom"])
def test_read_text_failures_name_the_file(tmp_path: Path, case: str) -> None:
    path = {"missing": tmp_path / "none.txt", "folder": tmp_path, "nul": "a\x00b",
            "huge": tmp_path / "huge.csv", "latin-1": tmp_path / "l1.toml",
            "bom": tmp_path / "bom.toml"}[case]
    if case == "huge":  # sparse: the size check must refuse it before reading
        with open(path, "wb") as f:
            f.truncate(MAX_TEXT_BYTES + 1)
    if case == "latin-1":
        path.write_bytes("x = 'caf\xe9'\n".encode("latin-1"))
    if case == "bom":
        path.write_bytes(b"\xef\xbb\xbfx = 1\n")
        assert read_toml(path, "config file", ValueError) == {"x": 1}
        return
    match = {"missing": "does not exist", "folder": "is a folder", "nul": "NUL",
             "huge": "more than the 67108864", "latin-1": "not UTF-8 text"}[case]
    with pytest.raises(ValueError, match=f"^config file .*{match}"):
        read_text(path, "config file", ValueError)


def test_check_output_dir(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    assert check_output_dir(tmp_path, "--out", ValueError) == tmp_path
    assert check_output_dir(tmp_path / "new" / "deeper", "--out", ValueError)
    for bad, match in ((tmp_path / "file", "is a file, not a folder"),
                       (tmp_path / "file" / "sub", "'.*file' is a file, not a folder"),
                       ("a\x00b", "NUL"), (tmp_path / ("x" * 300), "too long")):
        with pytest.raises(ValueError, match=match):
            check_output_dir(bad, "--out", ValueError)
    assert not (tmp_path / "new").exists()  # nothing created
