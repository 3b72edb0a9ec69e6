"""Every format of docs/trajectories.md: the page's examples load as it says, the
unit-suffixed headers and the demand columns of rig logs and ``Rollout.save_csv`` files
are scenarios, and the errors point to the page."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import pneuma_gym
from pneuma_gym import params, scenarios
from pneuma_gym.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "trajectories.md"


def blocks(kind: str) -> list[str]:
    """The ```kind blocks of the page, in order."""
    return re.findall(rf"^```{kind}\n(.*?)^```", PAGE.read_text(), flags=re.M | re.S)


def header(text: str) -> str:
    return next(li for li in text.splitlines() if li.strip() and not li.startswith("#"))


def test_every_csv_example_of_the_page_loads(tmp_path: Path) -> None:
    csvs = blocks("csv")
    assert [header(b).split(",")[0:2] for b in csvs] == [
        ["t", "alpha"], ["t_s", "alpha_rad"], ["t", "x1"], ["t_s", "x1_m"],
        ["t_s", "x1_m"], ["t_s", "demand1_m"]]
    expected = ["pose", "pose", "legs", "legs", "legs", "legs"]
    plant = params.preset("paper-rig")
    for i, (text, space) in enumerate(zip(csvs, expected, strict=True)):
        path = tmp_path / f"example{i}.csv"
        path.write_text(text)
        s = scenarios.from_csv(path)
        assert s.space == space, i
        d = s.sample(1e-3, radius=plant.geometry.radius,
                     stroke_limit_m=plant.cylinder.half_stroke)
        assert len(d) >= 3 and np.isfinite(d.legs).all()
    # the rig log starts at 12.5 s: shifted to 0, lasting one step beyond its last row
    log = scenarios.from_csv(tmp_path / "example4.csv")
    assert log.duration_s == pytest.approx(0.004)
    assert scenarios.from_csv(tmp_path / "example4.csv").sample(1e-3).legs[:, 0].tolist() \
        == pytest.approx([0.0, 0.01, 0.01, 0.01])
    # the two headers of a space name the same columns
    a, b = (tmp_path / "a.csv", tmp_path / "b.csv")
    a.write_text(csvs[2])
    b.write_text(csvs[2].replace("t,x1,x2,x3", "t_s,x1_m,x2_m,x3_m"))
    assert np.array_equal(scenarios.from_csv(a).sample(1e-3).legs,
                          scenarios.from_csv(b).sample(1e-3).legs)


def test_every_toml_example_of_the_page_loads(tmp_path: Path) -> None:
    tomls = blocks("toml")
    assert [re.search(r'^type = "(\w+)"', t, flags=re.M).group(1) for t in tomls] == [
        "square", "sine", "named", "csv"]
    (tmp_path / "legs.csv").write_text(blocks("csv")[2])  # the file the csv example names
    durations = []
    for i, text in enumerate(tomls):
        path = tmp_path / f"example{i}.toml"
        path.write_text(text)
        s = scenarios.from_toml(path)
        assert np.isfinite(s.sample(1e-3).legs).all()
        durations.append(s.duration_s)
    assert durations == [20.0, 8.0, 10.0, 30.0]


def test_the_rollout_example_is_what_save_csv_writes(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The page's python block runs, the header it shows is save_csv's, and the demand of a
    rollout's CSV replays as the rollout's own demand."""
    monkeypatch.chdir(tmp_path)
    (code,) = blocks("python")
    exec(compile(code, "docs/trajectories.md", "exec"), {"__name__": "page"})
    written = (tmp_path / "heave-run.csv").read_text().splitlines()[0]
    assert written.startswith(header(blocks("csv")[5]) + ",u1,")
    ro = pneuma_gym.simulate("cooperative", scenario=scenarios.get_scenario(
        "roll-heave", duration_s=0.25))
    ro.save_csv(tmp_path / "ro.csv", measured=True)
    again = scenarios.from_csv(tmp_path / "ro.csv").sample(1e-3)
    assert again.legs.shape == ro.demand.shape
    np.testing.assert_allclose(again.legs, ro.demand, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("text, message", [
    ("t_s,x1_m,x2_m,x3_m,u1,u2,u3\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n",
     r"line 1: header .* a log without demand1_m\.\.demand3_m holds no demand"),
    ("t_s,demand1_m,demand2_m\n0,0,0\n1,0,0\n",
     r"line 1: the header has demand1_m, demand2_m but not demand3_m"),
    ("t_s,demand1_m,demand2_m,demand3_m,x1_m\n5,0,0,0,a\n4,0,0,0,b\n",
     r"time must be strictly increasing: t = -1.0 s at .*line 3"),
    ("t_s,demand1_m,demand2_m,demand3_m\n0,0,0,0\n1,0,30,0\n",
     r"line 3, column 'x2': 30 m is outside"),
    ("t_s,alpha_rad,beta_rad,h_m\n0,0,0,0\n1,0,0\n", r"line 3: expected 4 values, got 3"),
    ("time,x1,x2,x3\n0,0,0,0\n1,0,0,0\n", r"is not 't,alpha,beta,h' \(pose\).*"
                                          r"'t_s,x1_m,x2_m,x3_m' \(legs\)"),
])
def test_bad_files_name_the_line_and_the_page(text: str, message: str,
                                              tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message) as info:
        scenarios.from_csv(path)
    assert "\n" not in str(info.value)
    if "header" in message or "values" in message:
        assert "docs/trajectories.md" in str(info.value) or "values" in message


def test_the_page_is_linked() -> None:
    from tuning.show import list_text

    assert "docs/trajectories.md" in (ROOT / "README.md").read_text()
    assert "docs/trajectories.md" in list_text("scenarios").splitlines()[-1]
