"""examples/rig_loop.py: the base controller with tuned gains (a best_gains.json) plus an
exported ValveControl-v0 residual policy, run tick by tick through RigIO on the
simulator, reproduces the env's rollout of the same policy on the same case: the same
observations bit for bit (pneuma_gym.envs.features.interval_observation), the same J to
1e-9. Also pneuma_gym.stepping against the compiled closed loop of simulate()."""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, see agents)

# isort: split
from pathlib import Path

import numpy as np
import pytest
from script_modules import load_script

from agents import export
from agents.deploy import load_policy
from pneuma_gym import simulate
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.controllers.gains import GainSet
from pneuma_gym.params import preset
from pneuma_gym.plant.integrator import Solver
from pneuma_gym.plant.pack import pack
from pneuma_gym.plant.sensors import platform_seeds
from pneuma_gym.stepping import BaseController, PlantStepper

ROOT = Path(__file__).resolve().parents[1]
VC = "PneumaGym/ValveControl-v0"
SUITE, CASE = "val-v0-quick", 0


rig_loop = load_script("examples/rig_loop.py", "rig_loop")


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A tiny residual agent on tuned (not hand-tuned) base gains, exported to ONNX and
    numpy; returns the two sheets' paths."""
    from test_export import ENTRIES, train_tiny

    tmp = tmp_path_factory.mktemp("rig")
    hand = hand_tuned("cooperative")
    gains = tmp / "best_gains.json"
    GainSet("cooperative", "shared", tuple(1.25 * v for v in hand.values)).save(gains)
    kw = {"suite": "train-v0-quick", "mode": "residual", "preview_intervals": 4,
          "base_gains": str(gains), "residual_scale": 0.5}
    run = train_tiny(tmp, "ppo", VC, ENTRIES["ppo", VC], kw)
    sheets = []
    for fmt in ("onnx", "numpy"):
        sheets.append(export.export(run, fmt, tmp / f"policy{export.SUFFIX[fmt]}", "final")[1])
    return sheets[0], sheets[1]


@pytest.mark.parametrize("which", [0, 1], ids=["onnx", "numpy"])
def test_the_rig_loop_reproduces_the_env(exported: tuple[Path, Path], which: int) -> None:
    sheet_path = exported[which]
    sheet = rig_loop.load_sheet(sheet_path)
    policy = load_policy(sheet_path.parent / sheet["policy"]["file"])
    gains_file = sheet["env"]["kwargs"]["base_gains"]
    assert [g["value"] for g in sheet["base_controller"]["gains"]] == \
        list(GainSet.load(gains_file).values)
    j_rig, log = rig_loop.rig_run(sheet, policy, SUITE, CASE, gains_file)
    j_env, env_obs = rig_loop.env_run(sheet, policy, SUITE, CASE)
    assert len(log.observations) == len(env_obs) > 100
    for k, (a, b) in enumerate(zip(log.observations, env_obs, strict=True)):
        assert np.array_equal(a, b), f"decision {k}"
    acts = np.array(log.actions)
    assert np.ptp(acts, axis=0).max() > 1e-3  # the residuals vary: they are in the loop
    assert j_rig == pytest.approx(j_env, rel=1e-9)
    # without the residuals the loop plays another J: the comparison above can fail
    j_zero, _ = rig_loop.rig_run(sheet, lambda o: np.zeros((1, 3), np.float32), SUITE, CASE,
                                 gains_file)
    assert abs(j_zero - j_rig) > 1e-6 * j_rig


def test_the_script_prints_both_js(exported: tuple[Path, Path],
                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert rig_loop.main([str(exported[1]), "--suite", SUITE, "--case", str(CASE)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("rig loop: J = ") and out[1].startswith("env:      J = ")
    assert rig_loop.main([str(exported[1].with_name("missing.json"))]) == 2


def test_stepping_reproduces_the_compiled_closed_loop() -> None:
    """PlantStepper + BaseController tick by tick = simulate() (the compiled loop) on the
    same plant, demand and sensor seed: positions and J."""
    from pneuma_gym.scenarios import get_scenario

    scenario = get_scenario("paper-heave", duration_s=0.3)
    ro = simulate("cooperative", scenario=scenario, plant="paper-rig", seed=5)
    plant = PlantStepper(pack(preset("paper-rig")), platform_seeds(5, 1)[0], Solver())
    controller = BaseController("cooperative")
    demand = ro.demand
    assert demand.shape[0] == 300
    x = np.empty_like(demand)
    for k in range(demand.shape[0]):
        assert plant.advance(controller.step(demand[k], plant.read_positions()), demand[k]) == 0
        x[k] = plant.positions
    np.testing.assert_array_equal(x[:-1], ro.x[1:])  # recorded at the start of each tick
    assert plant.cost(demand.shape[0]).total == pytest.approx(ro.cost.total, rel=1e-12)
