"""Replaying logs: a perfect model reproduces its own logs in both modes, restarts and
slow logs work, and a log that a replay cannot use is refused with a clear error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pneuma_gym
from pneuma_gym.controllers.defaults import hand_tuned
from pneuma_gym.errors import ParameterError
from pneuma_gym.fitting.logs import log_from_arrays
from pneuma_gym.fitting.parameters import parameter_space
from pneuma_gym.fitting.replay import FitProblem, ReplaySettings, prepare_log
from pneuma_gym.params import preset

BASE = preset("paper-rig")
#: the base plant with perfect sensors: its logs hold the true positions
QUIET = dataclasses.replace(BASE, sensors=dataclasses.replace(
    BASE.sensors, position_noise=0.0, position_resolution=0.0))
SPACE = parameter_space(QUIET, "branches[*].friction_scale,valve.effective_area")
Z_TRUE = SPACE.z(SPACE.base_values())


@pytest.fixture(scope="module")
def rollout() -> pneuma_gym.Rollout:
    return pneuma_gym.simulate("cooperative", scenario="paper-heave", plant=QUIET, seed=3)


def _log(ro: pneuma_gym.Rollout, every: int = 1, **drop: bool):
    sl = slice(None, None, every)
    return log_from_arrays(ro.t[sl], ro.x[sl], u=None if drop.get("u") else ro.command[sl],
                           p_cap=ro.p_cap[sl], p_rod=ro.p_rod[sl],
                           demand=None if drop.get("demand") else ro.demand[sl],
                           name="quiet")


def _problem(log, **settings) -> FitProblem:
    st = ReplaySettings(**settings)
    return FitProblem(SPACE, (prepare_log(log, st, QUIET),), st)


def test_open_loop_replay_of_a_perfect_model_reproduces_its_log(rollout) -> None:
    prob = _problem(_log(rollout), position_sigma=1e-9)
    (tr,) = prob.simulate(Z_TRUE[None])
    assert not tr.failed[0]
    assert np.max(np.abs(tr.x[0] - rollout.x)) < 1e-9
    assert np.max(np.abs(tr.p_cap[0] - rollout.p_cap)) < 1e-3  # Pa
    ev = prob.evaluate(np.stack([Z_TRUE, np.clip(Z_TRUE + 0.3, -1, 1)]))
    assert ev.cost[0] < 1e-3 < 1.0 < ev.cost[1]  # in units of 1 nm: a wrong plant stands out


def test_closed_loop_replay_of_a_perfect_model_reproduces_its_log(rollout) -> None:
    prob = _problem(_log(rollout, u=True), mode="closed-loop",
                    gains=hand_tuned("cooperative"), position_sigma=1e-9)
    (tr,) = prob.simulate(Z_TRUE[None])
    assert np.max(np.abs(tr.x[0] - rollout.x)) < 1e-9


def test_a_slow_log_replays_in_closed_loop_at_its_sample_times(rollout) -> None:
    """The paper logged at 4 Hz: every 250th tick of a 1 kHz loop."""
    slow = _log(rollout, every=250, u=True, demand=True)
    assert slow.n == 80
    prob = _problem(slow, mode="closed-loop", gains=hand_tuned("cooperative"),
                    scenario="paper-heave", position_sigma=1e-9)
    assert prob.logs[0].record_every == 250
    (tr,) = prob.simulate(Z_TRUE[None])
    np.testing.assert_allclose(tr.x[0], rollout.x[::250], atol=1e-9)


def test_restarts_put_the_legs_on_the_measured_positions(rollout) -> None:
    """With a wrong plant a free replay drifts; restarted every 0.1 s it stays close."""
    log = _log(rollout)
    wrong = np.clip(Z_TRUE + np.array([0.0, 0.0, 0.0, 0.4]), -1, 1)  # a larger valve
    free = _problem(log, position_sigma=2e-5).evaluate(wrong[None])
    shot = _problem(log, segment_s=0.1, position_sigma=2e-5)
    assert len(shot.logs[0].segments) == 200
    restarted = shot.evaluate(wrong[None])
    assert restarted.cost[0] < 0.1 * free.cost[0]
    at_truth = shot.evaluate(Z_TRUE[None]).cost[0]
    assert at_truth < 0.05  # the restart positions come from a local fit: < 4.5 um RMS


def test_clusters_follow_segments_and_logs(rollout) -> None:
    prob = _problem(_log(rollout), segment_s=0.5, channels=("x", "p_cap"),
                    position_sigma=2e-5)
    labels = prob.clusters()
    assert labels.shape == (prob.n_residuals,) == (2 * 3 * rollout.t.size,)
    assert len(np.unique(labels)) == 20  # 1 s blocks of 20 s


def test_an_infeasible_candidate_fails_with_the_penalty(rollout) -> None:
    space = parameter_space(QUIET, "friction.static", {"friction.static": (10.0, 60.0)})
    st = ReplaySettings(position_sigma=2e-5)
    prob = FitProblem(space, (prepare_log(_log(rollout), st, QUIET),), st)
    ev = prob.evaluate(np.array([[-1.0], [1.0]]))  # static 10 N < Coulomb 30 N; 60 N
    assert ev.failed.tolist() == [True, False]
    assert ev.cost[0] == prob.penalty > ev.cost[1]


def test_logs_a_replay_cannot_use_are_refused(rollout) -> None:
    with pytest.raises(ParameterError, match="has no valve commands"):
        _problem(_log(rollout, u=True))
    with pytest.raises(ParameterError, match="has no demand columns"):
        _problem(_log(rollout, u=True, demand=True), mode="closed-loop",
                 gains=hand_tuned("cooperative"))
    uneven = log_from_arrays(np.r_[rollout.t[:10], rollout.t[10:20] + 5e-4], rollout.x[:20],
                             u=rollout.command[:20], name="uneven")
    with pytest.raises(ParameterError, match=r"evenly spaced samples.*row 10"):
        _problem(uneven)
    off_grid = log_from_arrays(rollout.t[:20] + np.r_[0, 3e-4, np.zeros(18)],
                               rollout.x[:20], demand=rollout.demand[:20], name="off")
    with pytest.raises(ParameterError, match=r"not on the 0\.001 s control grid"):
        _problem(off_grid, mode="closed-loop", gains=hand_tuned("cooperative"))
    with pytest.raises(ParameterError, match="has no p_rod columns"):
        _problem(log_from_arrays(rollout.t, rollout.x, u=rollout.command, name="x"),
                 channels=("x", "p_rod"))


@pytest.mark.parametrize(("settings", "match"), [
    ({"mode": "closed"}, "did you mean 'closed-loop'"),
    ({"mode": "closed-loop"}, "needs the gains"),
    ({"segment_s": -1.0}, "segment_s"),
    ({"channels": ("p_cap",)}, "use x"),
    ({"position_sigma": 0.0}, "position_sigma"),
])
def test_bad_replay_settings_are_refused(settings: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        ReplaySettings(**settings)
