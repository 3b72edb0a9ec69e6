"""``docs/tutorial.md``: every ``python`` block, run in order in one namespace in a fresh
folder, as a reader pasting them into one interpreter would (the blocks assert what the
text claims)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"


def python_blocks(path: Path) -> list[str]:
    """The ```python blocks of a Markdown file, in order.

    Parameters
    ----------
    path : pathlib.Path
        The Markdown file.

    Returns
    -------
    list of str
        The code of each block.
    """
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.M | re.S)


def test_the_tutorial_has_its_steps() -> None:
    blocks = python_blocks(TUTORIAL)
    assert len(blocks) == 4
    assert "simulate(" in blocks[0] and "tune(" in blocks[1]
    assert "GainSet.load" in blocks[2] and "gym.make(" in blocks[3]


@pytest.mark.slow  # a 48-evaluation study, five rollouts and a 400-step episode, ~25 s
def test_the_tutorial_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "tutorial"}
    for i, code in enumerate(python_blocks(TUTORIAL)):
        exec(compile(code, f"{TUTORIAL.name}, block {i + 1}", "exec"), namespace)
    run = tmp_path / "runs" / "tutorial" / "tuned"
    for name in ("best_gains.json", "config.toml", "convergence.png",
                 "tuned_vs_hand_tuned.png"):
        assert (run / name).is_file(), name
    assert (tmp_path / "runs" / "tutorial" / "tuned-rollout" / "tracking.png").is_file()
