"""Tests of pneuma_gym.plots: the paper-style figures are written and show their data."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pneuma_gym import plots
from pneuma_gym.rollout import Rollout, simulate
from pneuma_gym.scenarios import get_scenario

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# axes per figure: (rows, columns)
AXES = {"tracking": 3, "pose": 6, "pair_average": 6, "pair_difference": 3, "valves": 6}


@pytest.fixture(scope="module")
def single() -> Rollout:
    """Fig. 6 case: cylinder 1 square wave at 0.5 Hz, PID, ideal plant (10 s)."""
    return simulate("pid", scenario="paper-single-0.5", plant="ideal")


@pytest.fixture(scope="module")
def heave_pair() -> tuple[Rollout, Rollout]:
    """Fig. 7-9 case, shortened to 4 s: cooperative and PID on the paper rig."""
    scen = get_scenario("paper-heave", duration_s=4)
    return simulate("cooperative", scenario=scen), simulate("pid", scenario=scen)


def _check_pngs(paths: list[Path], folder: Path) -> None:
    assert [p.name for p in paths] == list(plots.FILES)
    for p in paths:
        assert p.parent == folder
        assert p.is_file()
        assert p.read_bytes()[:8] == PNG_SIGNATURE, p
        assert p.stat().st_size > 10_000, p


def _lines(ax, label: str):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, [ln.get_label() for ln in ax.get_lines()]
    return found[0]


def test_paper_figures_single_rollout(single: Rollout, tmp_path: Path) -> None:
    folder = tmp_path / "new" / "single"  # created, parents included
    paths = plots.paper_figures(single, folder)
    _check_pngs(paths, folder)


def test_rollout_plot_with_compare(heave_pair, tmp_path: Path) -> None:
    coop, pid = heave_pair
    paths = coop.plot(tmp_path, compare=pid)
    _check_pngs(paths, tmp_path)


def test_axes_counts_and_titles(heave_pair) -> None:
    coop, pid = heave_pair
    figs = {
        "tracking": plots.tracking_figure(coop, pid),
        "pose": plots.pose_figure(coop, pid),
        "pair_average": plots.pair_average_figure(coop, pid),
        "pair_difference": plots.pair_difference_figure(coop, pid),
        "valves": plots.valve_figure(coop),
    }
    for name, fig in figs.items():
        assert len(fig.axes) == AXES[name], name
        title = fig._suptitle.get_text()
        assert "cooperative" in title and "paper-heave" in title and "paper-rig" in title
        if name != "valves":
            assert "pid" in title
        for ax in fig.axes:
            assert ax.get_ylabel(), (name, ax.get_title())
            assert ax.get_legend() is not None, (name, ax.get_title())
        assert all(ax.get_xlabel() == "time (s)" for ax in fig.axes[-AXES[name] // 3:])


def test_tracking_lines_are_the_data(heave_pair) -> None:
    coop, pid = heave_pair
    fig = plots.tracking_figure(coop, pid)
    for c in range(3):
        ax = fig.axes[c]
        np.testing.assert_array_equal(_lines(ax, "cooperative").get_ydata(), coop.x[:, c] * 1e3)
        np.testing.assert_array_equal(_lines(ax, "pid").get_ydata(), pid.x[:, c] * 1e3)
        np.testing.assert_array_equal(_lines(ax, "demand").get_ydata(), coop.demand[:, c] * 1e3)
        np.testing.assert_array_equal(_lines(ax, "cooperative").get_xdata(), coop.t)
        # distinct styles for the two controllers
        a, b = _lines(ax, "cooperative"), _lines(ax, "pid")
        assert (a.get_color(), a.get_linestyle()) != (b.get_color(), b.get_linestyle())


def test_single_tracking_cylinder_1(single: Rollout) -> None:
    fig = plots.tracking_figure(single)
    assert len(fig.axes) == 3
    line = _lines(fig.axes[0], "pid")
    np.testing.assert_array_equal(line.get_ydata(), single.x[:, 0] * 1e3)


def test_pose_and_pair_lines_are_the_data(heave_pair) -> None:
    coop, pid = heave_pair
    fig = plots.pose_figure(coop, pid)
    h = _lines(fig.axes[0], "cooperative")  # row 0, column 0: h (mm)
    np.testing.assert_allclose(h.get_ydata(), coop.pose[:, 2] * 1e3)
    fig = plots.pair_difference_figure(coop, pid)
    diff = coop.pair_errors()["difference"]
    for p, ax in enumerate(fig.axes):
        (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("cooperative")]
        np.testing.assert_allclose(line.get_ydata(), diff[:, p] * 1e3)


def test_figure_path_argument(single: Rollout, tmp_path: Path) -> None:
    path = tmp_path / "sub" / "valves.png"
    fig = plots.valve_figure(single, path=path)
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert len(fig.axes) == 6


def test_mismatched_compare_raises(single: Rollout, heave_pair, tmp_path: Path) -> None:
    coop, _ = heave_pair
    with pytest.raises(ValueError, match="same time grid"):
        plots.paper_figures(coop, tmp_path / "bad", compare=single)
    assert not (tmp_path / "bad").exists()  # validated before anything is written
    for make in (plots.tracking_figure, plots.pose_figure, plots.pair_average_figure,
                 plots.pair_difference_figure):
        with pytest.raises(ValueError, match="same time grid"):
            make(coop, single)
    # same length, shifted times
    shifted = dataclasses.replace(coop, t=coop.t + 0.5)
    with pytest.raises(ValueError, match="same time grid"):
        plots.tracking_figure(coop, shifted)


def test_no_pyplot_state(single: Rollout) -> None:
    """Figures are not registered with pyplot (no leak, no global backend change)."""
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    plots.tracking_figure(single)
    plots.valve_figure(single)
    assert plt.get_fignums() == before
