"""Tests of rig logs (pneuma_gym.fitting.logs): reading, writing, the Rollout CSV as a log,
and every check of a bad log, each with the line, column and value it must name."""

from __future__ import annotations

import dataclasses
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pneuma_gym import kinematics, scenarios
from pneuma_gym.errors import LogError
from pneuma_gym.fitting import RigLog, log_from_arrays, read_log, write_log
from pneuma_gym.fitting.logs import COLUMNS
from pneuma_gym.rollout import Rollout, simulate

COLS = ["t_s", *COLUMNS["x"], *COLUMNS["u"], *COLUMNS["p_cap"], *COLUMNS["p_rod"],
        *COLUMNS["demand"]]


def _rows(n: int = 4) -> list[list[str]]:
    """n valid data rows (cells as text) in the order of COLS."""
    return [[f"{k * 1e-3:g}", "0.001", "-0.002", "0.003", "0.2", "-0.1", "0",
             "400000", "410000", "420000", "300000", "310000", "320000",
             "0.01", "0.02", "-0.01"] for k in range(n)]


def _text(header: list[str] | None = None, rows: list[list[str]] | None = None,
          cells: dict[tuple[int, str], str] | None = None, drop: tuple[str, ...] = ()) -> str:
    """A log file's text: the header on line 1, data row r on line r + 2; ``cells`` sets
    (row, column) cells, ``drop`` removes columns."""
    header = list(COLS if header is None else header)
    rows = _rows() if rows is None else rows
    for (r, col), value in (cells or {}).items():
        rows[r][header.index(col)] = value
    keep = [i for i, col in enumerate(header) if col not in drop]
    lines = [",".join(header[i] for i in keep)] + [",".join(r[i] for i in keep) for r in rows]
    return "\n".join(lines) + "\n"


def _write(tmp_path: Path, text: str, name: str = "bad.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------- reading and writing


def test_read_a_log(tmp_path: Path) -> None:
    log = read_log(_write(tmp_path, _text(), "rig-01.csv"))
    assert log.name == "rig-01" and log.source == str(tmp_path / "rig-01.csv")
    assert log.n == 4 and log.channels == ("u", "p_cap", "p_rod", "demand")
    np.testing.assert_array_equal(log.t, [0, 1e-3, 2e-3, 3e-3])
    np.testing.assert_array_equal(log.x, np.tile([0.001, -0.002, 0.003], (4, 1)))
    np.testing.assert_array_equal(log.u[0], [0.2, -0.1, 0])
    np.testing.assert_array_equal(log.p_cap[1], [4e5, 4.1e5, 4.2e5])
    np.testing.assert_array_equal(log.p_rod[2], [3e5, 3.1e5, 3.2e5])
    np.testing.assert_array_equal(log.demand[3], [0.01, 0.02, -0.01])
    np.testing.assert_array_equal(log.lines, [2, 3, 4, 5])
    assert log.lines.dtype == np.int64 and log.where(2).endswith("rig-01.csv, line 4")
    assert log.dt == pytest.approx(1e-3) and log.uniform and log.duration_s == pytest.approx(3e-3)
    for arr in (log.t, log.x, log.u, log.p_cap, log.p_rod, log.demand, log.lines):
        assert not arr.flags.writeable and arr.flags.c_contiguous
    assert read_log(tmp_path / "rig-01.csv", name="run A").name == "run A"


def test_required_columns_only(tmp_path: Path) -> None:
    log = read_log(_write(tmp_path, _text(header=COLS[:4], rows=[r[:4] for r in _rows()])))
    assert log.channels == () and log.u is None and log.p_cap is None
    assert log.p_rod is None and log.demand is None


def test_columns_in_another_order_and_extra_columns(tmp_path: Path) -> None:
    reference = read_log(_write(tmp_path, _text(), "a.csv"))
    order = COLS[::-1]
    rows = [[dict(zip(COLS, r, strict=True))[c] for c in order] for r in _rows()]
    # extra columns, even text, and names close to log columns, are ignored, not parsed
    header = ["note", *order, "x1", "h_m"]
    rows = [["run one", *r, "oops", "0.5"] for r in rows]
    log = read_log(_write(tmp_path, _text(header=header, rows=rows), "b.csv"))
    for field in ("t", "x", "u", "p_cap", "p_rod", "demand", "lines"):
        np.testing.assert_array_equal(getattr(log, field), getattr(reference, field), field)


def test_comments_and_blank_lines_keep_line_numbers(tmp_path: Path) -> None:
    head, *rows = _text().splitlines()
    text = "\n".join(["# rig 1, run 7", "", head, '# "a quote, unclosed', rows[0], "", "  ",
                      rows[1], " # indented comment", rows[2], rows[3]]) + "\n"
    log = read_log(_write(tmp_path, text, "ok.csv"))
    np.testing.assert_array_equal(log.lines, [5, 8, 10, 11])
    bad = text.replace(rows[1], rows[1].replace("-0.002", "x"), 1)
    with pytest.raises(LogError, match=r"bad.csv, line 8, column 'x2_m': 'x' is not a number"):
        read_log(_write(tmp_path, bad))
    # a check over the arrays names the file line of the row, too
    late = text.replace(rows[2], rows[2].replace("0.2,", "9,", 1), 1)
    with pytest.raises(LogError, match=r"bad.csv, line 10, column 'u1': 9 is outside"):
        read_log(_write(tmp_path, late))


def _as_written(a: np.ndarray) -> np.ndarray:
    return np.array([float(f"{v:.9g}") for v in a.ravel()]).reshape(a.shape)


def test_write_read_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    n = 300
    t = 1.7e9 + np.arange(n) * 1e-3 + rng.uniform(0, 1e-5, n)  # epoch time, jittered
    x = rng.uniform(-0.05, 0.05, (n, 3))
    u = rng.uniform(-1.2, 1.2, (n, 3))
    p_cap = rng.uniform(1e5, 7e5, (n, 3))
    p_rod = rng.uniform(1e5, 7e5, (n, 3))
    demand = rng.uniform(-0.03, 0.03, (n, 3))
    log = log_from_arrays(t, x, u=u, p_cap=p_cap, p_rod=p_rod, demand=demand, name="r")
    path = tmp_path / "round.csv"
    write_log(log, path)
    assert path.read_text().splitlines()[0] == ",".join(COLS)
    back = read_log(path)
    np.testing.assert_array_equal(back.t, t)  # time exactly, epoch offset and all
    for field in ("x", "u", "p_cap", "p_rod", "demand"):
        np.testing.assert_array_equal(getattr(back, field), _as_written(getattr(log, field)))
    assert not back.uniform and back.dt == pytest.approx(1e-3, rel=1e-2)
    # a subset of the channels comes back as that subset
    part = log_from_arrays(t[:5], x[:5], p_rod=p_rod[:5])
    write_log(part, path)
    again = read_log(path)
    assert again.channels == ("p_rod",) and again.u is None
    np.testing.assert_array_equal(again.p_rod, _as_written(p_rod[:5]))


# ----------------------------------------------------------------- a Rollout's CSV is a log


@pytest.fixture(scope="module")
def rollout() -> Rollout:
    """0.3 s of roll-pitch on paper-rig (position-sensor noise on)."""
    return simulate("cooperative", scenario=scenarios.get_scenario("roll-pitch", duration_s=0.3),
                    plant="paper-rig", seed=1)


@pytest.mark.parametrize("measured", [False, True])
def test_rollout_csv_is_a_log(rollout: Rollout, tmp_path: Path, measured: bool) -> None:
    path = tmp_path / "ro.csv"
    rollout.save_csv(path, measured=measured)
    log = read_log(path)
    assert log.channels == ("u", "p_cap", "p_rod", "demand") and log.n == len(rollout.t)
    np.testing.assert_allclose(log.t, rollout.t, rtol=1e-9, atol=0)
    expected = rollout.x_meas if measured else rollout.x
    np.testing.assert_allclose(log.x, expected, rtol=0, atol=1e-9)
    other = rollout.x if measured else rollout.x_meas
    assert np.abs(log.x - other).max() > 1e-6  # the sensor noise tells the two apart
    np.testing.assert_allclose(log.u, rollout.command, rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(log.p_cap, rollout.p_cap, rtol=1e-8)
    np.testing.assert_allclose(log.p_rod, rollout.p_rod, rtol=1e-8)
    np.testing.assert_allclose(log.demand, rollout.demand, rtol=1e-8, atol=1e-15)
    assert log.uniform and log.dt == pytest.approx(1e-3)


def test_save_csv_measured_changes_only_the_positions(rollout: Rollout, tmp_path: Path) -> None:
    rollout.save_csv(tmp_path / "a.csv")
    rollout.save_csv(tmp_path / "b.csv", measured=False)
    rollout.save_csv(tmp_path / "m.csv", measured=True)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    header = (tmp_path / "a.csv").read_text().splitlines()[0].split(",")
    true = np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1)
    meas = np.loadtxt(tmp_path / "m.csv", delimiter=",", skiprows=1)
    changed = {header[i] for i in np.flatnonzero((true != meas).any(axis=0))}
    assert changed == {"x1_m", "x2_m", "x3_m", "alpha_rad", "beta_rad", "h_m"}
    pose = dict(zip(header, meas.T, strict=True))
    a, b, h = kinematics.forward(rollout.x_meas, rollout.plant.geometry.radius)
    np.testing.assert_allclose(pose["alpha_rad"], a, rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(pose["beta_rad"], b, rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(pose["h_m"], h, rtol=1e-8, atol=1e-15)


# ----------------------------------------------------------------- bad files


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"bad.csv: empty file .*t_s, x1_m, x2_m, x3_m"),
        ("# only a comment\n\n", r"bad.csv: empty file"),
        (_text(cells={(1, "t_s"): '"0.001'}),
         r"bad.csv, lines 3-5: not valid CSV: unexpected end of data"),
        (_text(cells={(1, "t_s"): '"0.001"x'}), r"bad.csv, line 3: not valid CSV"),
        (_text(header=[*COLS, "x2_m"], rows=[[*r, "0"] for r in _rows()]),
         r"bad.csv, line 1: the header names the column 'x2_m' twice \(columns 3 and 17\)"),
        (_text(header=["t_s", "x1", *COLS[2:]]),
         r"bad.csv, line 1: the required column 'x1_m' is missing \(required: t_s, x1_m, "
         r"x2_m, x3_m\); the columns found are 't_s', 'x1', 'x2_m', .*'demand3_m'; column "
         r"'x1' is not a log column \(did you mean 'x1_m'\?\)"),
        (_text(header=["time", "x1_mm", *COLS[2:]]),
         r"line 1: the required columns 't_s', 'x1_m' are missing.*found are 'time', "
         r"'x1_mm'.*column 'x1_mm' is not a log column \(did you mean 'x1_m'\?\)"),
        (_text(drop=("u3",)),
         r"line 1: column 'u3' is missing: the header has 'u1', 'u2', and a group "
         r"\(u1, u2, u3\) is given whole or not at all"),
        (_text(header=[*COLS[:7], "p_cap1_Pa", *COLS[8:]]),
         r"column 'p_cap1_pa' is missing: .*column 'p_cap1_Pa' is not a log column "
         r"\(did you mean 'p_cap1_pa'\?\)"),
        (_text(drop=("demand1_m", "demand3_m")), r"column 'demand1_m' is missing"),
        (_text().replace(",-0.01\n", "\n", 3),
         r"bad.csv, line 2: 15 cells, but the header \(line 1\) names 16 columns"),
        (_text(cells={(2, "x2_m"): "abc"}),
         r"bad.csv, line 4, column 'x2_m': 'abc' is not a number"),
        (_text(cells={(0, "p_rod2_pa"): ""}), r"line 2, column 'p_rod2_pa': '' is not a number"),
        (_text(rows=_rows(1)), r"bad.csv: a log needs at least 2 data rows, got 1"),
        (_text(rows=[]), r"bad.csv: a log needs at least 2 data rows, got 0"),
        (_text(cells={(1, "u2"): "nan"}), r"bad.csv, line 3, column 'u2': nan is not finite"),
        (_text(cells={(3, "p_rod1_pa"): "-inf", (2, "demand3_m"): "inf"}),
         r"line 4, column 'demand3_m': inf is not finite"),  # the first row of any column
        (_text(cells={(3, "t_s"): "NaN"}), r"line 5, column 't_s': nan is not finite"),
        (_text(cells={(2, "t_s"): "0.001"}),
         r"bad.csv, line 4, column 't_s': time 0.001 s does not follow 0.001 s at line 3; "
         r"time must be strictly increasing"),
        (_text(cells={(3, "t_s"): "0.0015"}),
         r"line 5, column 't_s': time 0.0015 s does not follow 0.002 s at line 4"),
        (_text(cells={(0, "t_s"): "5", (1, "t_s"): "90000", (2, "t_s"): "90006",
                      (3, "t_s"): "90007"}),
         r"bad.csv, line 3, column 't_s': 90000 s is 89995 s after the first time \(5 s at "
         r"line 2\), more than the 86400 s \(24 h\) a log may span; milliseconds"),
        (_text(cells={(1, "x3_m"): "12.5", (3, "x3_m"): "30"}),
         r"bad.csv, line 3, column 'x3_m': 12.5 m is outside \[-2.5, 2.5\] m, the range of "
         r"every valid plant: millimetres in a metres column\? \(2 of the column's 4 values are "
         r"outside it\)"),
        (_text(cells={(0, "x1_m"): "-2.6"}), r"line 2, column 'x1_m': -2.6 m is outside"),
        (_text(cells={(2, "demand2_m"): "20"}),
         r"line 4, column 'demand2_m': 20 m is outside \[-2.5, 2.5\] m.*millimetres"),
        (_text(cells={(2, "u1"): "7.5", (3, "u1"): "10"}),
         r"bad.csv, line 4, column 'u1': 7.5 is outside \[-1.5, 1.5\] \(commands are in "
         r"\[-1, 1\]; up to 1.5 in magnitude they saturate\): volts 0..10\? u = \(V - 5\)/5 "
         r"\(2 of the column's 4 values are outside it\)"),
        (_text(cells={(1, "u3"): "-1.6"}), r"line 3, column 'u3': -1.6 is outside"),
        (_text(cells={(1, "p_cap2_pa"): "0"}),
         r"bad.csv, line 3, column 'p_cap2_pa': 0 Pa is outside \(0, 1e\+08\] Pa, absolute "
         r"pressure: bar or kPa, or gauge rather than absolute\?"),
        (_text(cells={(2, "p_rod3_pa"): "-20000"}), r"line 4, column 'p_rod3_pa': -20000 Pa"),
        (_text(cells={(2, "p_rod3_pa"): "2e8"}), r"line 4, column 'p_rod3_pa': 2e\+08 Pa is"),
        (_text(cells={(0, "p_cap1_pa"): "4", (1, "p_cap1_pa"): "4.5", (2, "p_cap1_pa"): "5",
                      (3, "p_cap1_pa"): "4"}),
         r"bad.csv, line 2, column 'p_cap1_pa': 4 Pa, and every value of the column is below "
         r"20000 Pa \(the largest, 5 Pa, at line 4\).*bar or kPa, or gauge rather than"),
        (_text(cells={(r, "p_rod2_pa"): "19999" for r in range(4)}),
         r"line 2, column 'p_rod2_pa': 19999 Pa, and every value"),
    ],
)
def test_bad_files(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(LogError, match=match):
        read_log(_write(tmp_path, text))


def test_values_at_the_bounds_are_accepted(tmp_path: Path) -> None:
    # commands up to 1.5 saturate, positions up to 2.5 m, a pressure column may dip below
    # 2e4 Pa if it reaches it somewhere, and a log may span exactly 24 h
    cells = {(0, "u1"): "1.5", (1, "u2"): "-1.5", (2, "x1_m"): "2.5", (3, "demand3_m"): "-2.5",
             (0, "p_cap3_pa"): "100", (1, "p_cap3_pa"): "20000", (2, "p_rod1_pa"): "1e8",
             (3, "t_s"): "86400"}
    log = read_log(_write(tmp_path, _text(cells=cells), "edge.csv"))
    assert log.u[0, 0] == 1.5 and log.duration_s == 86400.0 and not log.uniform


def test_bad_paths(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"log file '.*nope.csv' does not exist"):
        read_log(tmp_path / "nope.csv")
    with pytest.raises(LogError, match=r"log file '.*' is a folder, not a file"):
        read_log(tmp_path)
    path = tmp_path / "latin1.csv"
    path.write_bytes(_text().encode() + "# caf\xe9\n".encode("latin-1"))
    with pytest.raises(LogError, match=r"log file '.*latin1.csv' is not UTF-8 text "
                                       r"\(byte b'\\xe9' cannot be decoded\)"):
        read_log(path)
    big = tmp_path / "big.csv"
    with big.open("wb") as f:
        f.truncate(64 * 2**20 + 1)  # sparse: nothing is written
    with pytest.raises(LogError, match=r"log file '.*big.csv' has 67108865 bytes, more than "
                                       r"the 67108864 \(64 MiB\) accepted"):
        read_log(big)


def test_reading_a_large_file_needs_little_memory(tmp_path: Path) -> None:
    # ~4 MB of text; the numbers of 16 columns are ~0.6 times that as float64
    n = 20_000
    rng = np.random.default_rng(1)
    log = log_from_arrays(np.arange(n) * 1e-3, rng.uniform(-0.05, 0.05, (n, 3)),
                          u=rng.uniform(-1, 1, (n, 3)), p_cap=rng.uniform(1e5, 6e5, (n, 3)),
                          p_rod=rng.uniform(1e5, 6e5, (n, 3)),
                          demand=rng.uniform(-0.03, 0.03, (n, 3)))
    path = tmp_path / "large.csv"
    write_log(log, path)
    size = path.stat().st_size
    tracemalloc.start()
    try:
        back = read_log(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert back.n == n
    assert peak < 2 * size, f"reading {size} bytes peaked at {peak} bytes"


# ----------------------------------------------------------------- arrays


def test_log_from_arrays(tmp_path: Path) -> None:
    t = 10.0 + np.array([0.0, 1e-3, 2e-3, 3.5e-3])  # t[0] != 0 is kept
    x = np.zeros((4, 3))
    log = log_from_arrays(t, x, demand=x + 0.01)
    assert log.name == "arrays" and log.source == "arrays" and log.channels == ("demand",)
    np.testing.assert_array_equal(log.t, t)
    np.testing.assert_array_equal(log.lines, [0, 1, 2, 3])
    assert log.where(2) == "arrays, row 2"
    assert log.dt == pytest.approx(1e-3) and not log.uniform
    assert log.duration_s == pytest.approx(3.5e-3)
    x[0, 0] = 1.0  # the log holds a copy
    assert log.x[0, 0] == 0.0 and not log.x.flags.writeable
    view = x[:]
    view.setflags(write=False)  # read-only, but x can still change it
    direct = RigLog(name="v", source="arrays", t=t, x=view, u=None, p_cap=None, p_rod=None,
                    demand=None, lines=np.arange(4))
    x[0, 0] = 2.0
    assert direct.x[0, 0] == 1.0
    # a read-only log's own arrays (and slices of them) are kept as they are
    again = dataclasses.replace(direct, t=direct.t[1:], x=direct.x[1:], lines=direct.lines[1:])
    assert np.shares_memory(again.x, direct.x) and again.where(0) == "v, row 1"
    with pytest.raises(ValueError, match="read-only"):
        log.t[0] = 1.0
    # integer arrays and lists are numbers too
    assert log_from_arrays([0, 1], [[0, 0, 0], [0, 0, 0]]).x.dtype == np.float64


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"x": np.zeros((4, 2))},
         r"arrays: x must have shape \(N, 3\) = \(4, 3\), N the length of t \(one column "
         r"per cylinder\), got shape \(4, 2\)"),
        ({"u": np.zeros((3, 3))}, r"u must have shape \(N, 3\) = \(4, 3\).*got shape \(3, 3\)"),
        ({"p_cap": np.zeros(4)}, r"p_cap must have shape .*got shape \(4,\)"),
        ({"t": np.zeros((4, 1))}, r"t must have shape \(N,\), got shape \(4, 1\)"),
        ({"demand": np.full((4, 3), "a")}, r"demand must be an array of numbers, got dtype <U1"),
        ({"p_rod": [[1e5, 1e5, 1e5], [1e5]]}, r"p_rod must be an array of numbers"),
        ({"t": [0.0], "x": np.zeros((1, 3))}, r"arrays: a log needs at least 2 rows, got 1"),
        ({"x": np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0], [0, 0, 0]])},
         r"arrays, row 1, x\[:, 1\] \(x2_m\): nan is not finite"),
        ({"t": [0.0, 2e-3, 1e-3, 3e-3]},
         r"arrays, row 2, t: time 0.001 s does not follow 0.002 s at row 1"),
        ({"u": np.full((4, 3), 5.0), "name": "rig A"},
         r"rig A, row 0, u\[:, 0\] \(u1\): 5 is outside \[-1.5, 1.5\].*volts"),
        ({"p_rod": np.full((4, 3), 6.0)},
         r"arrays, row 0, p_rod\[:, 0\] \(p_rod1_pa\): 6 Pa, and every value.*at row 0"),
    ],
)
def test_bad_arrays(kwargs: dict, match: str) -> None:
    args = {"t": np.arange(4) * 1e-3, "x": np.zeros((4, 3)), **kwargs}
    with pytest.raises(LogError, match=match):
        log_from_arrays(**args)


def test_a_log_built_or_changed_directly_is_checked(tmp_path: Path) -> None:
    log = read_log(_write(tmp_path, _text(), "ok.csv"))
    # a slice that keeps its lines still names the file's lines
    tail = dataclasses.replace(log, t=log.t[2:], x=log.x[2:], u=None, p_cap=None,
                               p_rod=None, demand=None, lines=log.lines[2:])
    assert tail.n == 2 and tail.channels == () and tail.where(0).endswith("ok.csv, line 4")
    with pytest.raises(LogError, match=r"ok.csv, line 4, column 'x1_m': 10 m is outside"):
        dataclasses.replace(tail, x=tail.x * 1e4)
    with pytest.raises(LogError, match=r"lines must have shape \(N,\) = \(4,\), the shape of "
                                       r"t, got shape \(2,\)"):
        RigLog(name="n", source="s", t=log.t, x=log.x, u=None, p_cap=None, p_rod=None,
               demand=None, lines=log.lines[:2])


def test_the_example_of_the_docs_reads(tmp_path: Path) -> None:
    doc = (Path(__file__).resolve().parents[1] / "docs" / "fit-logs.md").read_text()
    example = doc.split("```csv\n", 1)[1].split("```", 1)[0]
    log = read_log(_write(tmp_path, example, "rig1-heave.csv"))
    assert (log.n, log.dt, log.channels) == (4, pytest.approx(1e-3), ("u", "p_cap", "p_rod"))
    assert log.where(2).endswith("rig1-heave.csv, line 5")
    assert "log.n, log.dt, log.channels      # 4 rows, 0.001 s, ('u', 'p_cap', 'p_rod')" in doc
    assert "log.where(2)                     # 'rig1-heave.csv, line 5'" in doc


def test_the_package_facade_reaches_the_readers() -> None:
    import pneuma_gym

    assert pneuma_gym.fitting.read_log is read_log
