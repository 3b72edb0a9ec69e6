"""examples/rig_workflow.py, the worked path of docs/rig-workflow.md, end to end in its
quick sizes: logs of a hidden-plant rig, fit, a suite of the rig's trajectories on the
fitted plant, tuning on it, a residual agent, the exports, and the rig loop on the fitted
and on the true plant."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
import json
import math
from pathlib import Path

import pytest
from script_modules import load_script

from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.params import load

ROOT = Path(__file__).resolve().parents[1]


workflow = load_script("examples/rig_workflow.py", "rig_workflow")


@pytest.mark.slow  # the seven steps at small budgets, a 512-step agent: about 30 s
def test_the_worked_path_runs_in_order_and_prints_every_figure(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "wf"
    assert workflow.main([str(out), "--quick"]) == 0
    text = capsys.readouterr().out
    for step in range(1, 8):
        assert f"\n{step}. " in "\n" + text, step
    for command in ("pneuma-tune fit --log", "pneuma-tune suite new", "pneuma-tune run "
                    "--suite", "agents.train --env PneumaGym/ValveControl-v0",
                    "pneuma-tune export", "agents.export"):
        assert "$ .venv/bin/" in text and command in text, command
    for name in ("fit/fitted_plant.toml", "rig-suite.toml", "true-suite.toml",
                 "tuned/best_gains.json", "agent/model.zip", "gains.json", "policy.onnx",
                 "policy.json", "workflow.json"):
        assert (out / name).is_file(), name
    figures = json.loads((out / "workflow.json").read_text())
    # 2. every fitted parameter's error against the hidden plant, a finite percentage
    errors = figures["fit_error_pct"]
    assert len(errors) == 8 and all(math.isfinite(e) for e in errors.values())
    # 3. the suite runs the rig's trajectories on the plant the fit wrote
    suite_text = (out / "rig-suite.toml").read_text()
    assert "fitted_plant.toml" in suite_text and "lift.csv" in suite_text
    assert load(out / "true_plant.toml") == workflow.rig_plant()
    # 6. the exported gains are the tuned ones
    assert GainSet.load(out / "gains.json") == GainSet.load(out / "tuned" / "best_gains.json")
    # 7. the rig loop: three J per gains and plant, and the loop is the env's rollout
    for plant in ("fitted", "true"):
        for gains in ("hand-tuned", "tuned", "tuned + residual"):
            js = figures["j"][plant][gains]
            assert len(js) == 3 and all(0 < j < 100 for j in js), (plant, gains, js)
    assert figures["rig_loop_vs_env_rel"] < 1e-9
    # the tuned gains beat the hand-tuned ones on the plant they were tuned on, and the
    # rig loop's J there is the tuning study's (the same cases, controller and cost)
    assert figures["j_mean"]["fitted"]["tuned"] < figures["j_mean"]["fitted"]["hand-tuned"]
    assert figures["j_mean"]["fitted"]["tuned"] == pytest.approx(figures["tuned_j"], rel=1e-6)
    assert figures["j_mean"]["fitted"]["hand-tuned"] == pytest.approx(
        figures["hand_tuned_j"], rel=1e-6)
    assert set(figures["improvement_kept"]) == {"tuned", "tuned + residual"}
    assert set(figures["step_s"]) == {"logs", "fit", "suites", "tune", "train", "export",
                                      "rig loop"}


def test_the_doc_quotes_the_full_run() -> None:
    """docs/rig-workflow.md's tables are summary_table() of results/rig_workflow.json, the
    workflow.json of a run at the full sizes."""
    import dataclasses

    figures = json.loads((ROOT / "results" / "rig_workflow.json").read_text())
    assert figures["sizes"] == dataclasses.asdict(workflow.FULL)
    doc = (ROOT / "docs" / "rig-workflow.md").read_text()
    block = doc.split("<!-- rig-workflow table: begin -->\n")[1].split(
        "<!-- rig-workflow table: end -->")[0]
    assert block.strip() == workflow.summary_table(figures)
