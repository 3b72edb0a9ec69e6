"""The README's ``python`` snippets run as they stand (each in a fresh folder and
namespace), and its shell commands use the venv's programs (they work pasted into a shell
after ``make demo``)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def python_blocks(path: Path) -> list[str]:
    """The ```python blocks of a Markdown file, in order (as tests/test_tutorial.py)."""
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.M | re.S)


def test_the_readme_has_its_snippets() -> None:
    assert len(python_blocks(README)) == 2


@pytest.mark.slow  # 320 evaluations, five figures, two envs: ~15 s
@pytest.mark.parametrize("index", [0, 1])
def test_a_readme_snippet_runs(index: int, tmp_path: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = python_blocks(README)[index]
    exec(compile(code, f"README.md, python block {index + 1}", "exec"),
         {"__name__": "readme"})


def test_shell_commands_use_the_venv() -> None:
    """In ```sh blocks, every command is ``make``, or a program of ``.venv/bin``."""
    text = README.read_text()
    for block in re.findall(r"^```sh\n(.*?)^```", text, flags=re.M | re.S):
        for line in block.splitlines():
            line = line.strip()
            if not line or line.startswith("#") or line.startswith("--"):
                continue  # blank, a comment, a continuation of the line before
            assert line.split()[0] in ("make",) or line.startswith(".venv/bin/"), line
    # inline commands complete enough to paste (a flag, no RUN / a|b / [--x] placeholders)
    prose = re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)
    for span in re.findall(r"`([^`]+)`", prose):
        cmd = " ".join(span.split())
        if not re.match(r"(pneuma-tune|python|pip) ", cmd):
            continue
        placeholder = re.search(r"[|\[]|\b[A-Z]{2,}\b", cmd)
        if cmd.startswith("pip ") or (" --" in cmd and not placeholder):
            raise AssertionError(f"`{cmd}`: not the venv's (.venv/bin/...)")
