"""``pneuma-tune compare``: both controllers tuned alike, a table beside the paper's."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from tuning.cli import main


@pytest.mark.slow
def test_compare_writes_the_tables(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc = main(["compare", "--budget", "16", "--batch", "8", "--fast", "--no-progress",
               "--scenarios", "paper-single-0.5", "--eval-plants", "2",
               "--out", str(tmp_path / "cmp"), "--results", str(tmp_path / "res")])
    assert rc == 0
    md = (tmp_path / "res" / "compare.md").read_text()
    out = capsys.readouterr().out
    assert md in out  # the report is printed too, and where it went
    assert (f"wrote {tmp_path / 'res' / 'compare.md'} and {tmp_path / 'res' / 'compare.csv'}"
            in out)
    assert str(tmp_path / "cmp" / "pid") in out
    assert "the two studies (config, best gains, history, figures) are in" in out
    head = next(line for line in md.splitlines() if line.startswith("| quantity"))
    # the paper's values (for its hand-adjusted controllers) stand beside the hand-tuned
    assert [c.strip() for c in head.strip("|").split("|")] == [
        "quantity", "unit", "PID hand-tuned", "paper (hand-adjusted PID)", "PID tuned",
        "cooperative hand-tuned", "paper (hand-adjusted cooperative)", "cooperative tuned"]
    assert "(tuned) (paper)" not in md
    assert "max pairwise difference error" in md
    assert "~10" in md  # the paper's PID asynchrony beside ours
    assert "cost J on the 2 evaluation plants" in md
    rows = list(csv.DictReader((tmp_path / "res" / "compare.csv").open()))
    assert len(rows) == 4 * 2
    assert {r["entry"] for r in rows} == {"PID hand-tuned", "PID tuned",
                                          "cooperative hand-tuned", "cooperative tuned"}
    for ctrl in ("pid", "cooperative"):  # each tuning run left its study and outputs
        run = tmp_path / "cmp" / ctrl
        assert (run / "best_gains.json").is_file() and (run / "study.journal").is_file()
    tuned = [float(r["J"]) for r in rows if r["entry"] == "PID tuned"]
    assert all(j > 0 for j in tuned)


def test_compare_rejects_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["compare", "--eval-plants", "0", "--out", str(tmp_path)]) == 2
    assert "eval-plants" in capsys.readouterr().err
    assert main(["compare", "--plant", "paper-rigg", "--budget", "1",
                 "--out", str(tmp_path)]) == 2
    assert "did you mean 'paper-rig'" in capsys.readouterr().err
