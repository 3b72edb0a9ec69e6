"""Studies of ``pneuma-tune run`` and ``pneuma-tune fit`` as optuna's own tools read them
(optuna-dashboard, which opens our journal files, and ``optuna.importance``): physical
parameter names with their distributions, the cost parts as numeric attributes, the
settings as study attributes, parameter importances."""

from __future__ import annotations

import io
import json
import wsgiref.util
from pathlib import Path

import optuna
import optuna_dashboard  # the test extra installs it
import pytest
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

from pneuma_gym.controllers.gains import layout_for
from tuning.cli import main


def _storage(run_dir: Path) -> JournalStorage:
    return JournalStorage(JournalFileBackend(str(run_dir / "study.journal")))


def _get(app, path: str) -> dict:
    """GET ``path`` from a WSGI app; the JSON it answers."""
    environ: dict = {"PATH_INFO": path, "REQUEST_METHOD": "GET", "wsgi.input": io.BytesIO()}
    wsgiref.util.setup_testing_defaults(environ)
    status: list[str] = []
    body = b"".join(app(environ, lambda s, h, exc_info=None: status.append(s)))
    assert status[0].startswith("200"), (path, status, body[:300])
    return json.loads(body)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tools") / "run"
    assert main(["run", "--controller", "pid", "--optimizer", "tpe", "--budget", "16",
                 "--batch", "8", "--fast", "--scenarios", "paper-single-0.1",
                 "--no-progress", "--no-figures", "--out", str(out)]) == 0
    return out


def test_a_tuning_study_holds_physical_gains_parts_and_settings(tuned: Path) -> None:
    (summary,) = optuna.get_all_study_summaries(_storage(tuned))
    study = optuna.load_study(study_name=summary.study_name, storage=_storage(tuned))
    layout = layout_for("pid", "shared")
    trial = study.trials[0]
    assert list(trial.params) == list(layout.names)
    for name, lo, hi in zip(layout.names, layout.lower, layout.upper, strict=True):
        dist = trial.distributions[name]
        assert (dist.low, dist.high, dist.log) == (lo, hi, True)
        assert lo <= trial.params[name] <= hi
    for part in ("tracking_mm", "sync_mm", "chatter"):
        assert isinstance(trial.user_attrs[part], float)
    assert study.user_attrs["config"]["controller"] == "pid"
    importances = optuna.importance.get_param_importances(study)
    assert set(importances) == set(layout.names)


def test_optuna_dashboard_reads_a_tuning_study(tuned: Path) -> None:
    app = optuna_dashboard.wsgi(_storage(tuned))
    (study,) = _get(app, "/api/studies")["study_summaries"]
    detail = _get(app, f"/api/studies/{study['study_id']}")
    names = {p["name"] for p in detail["union_search_space"]}
    assert names == set(layout_for("pid", "shared").names)
    trial = detail["trials"][0]
    attrs = {a["key"]: a["value"] for a in trial["user_attrs"]}
    assert float(attrs["tracking_mm"]) > 0
    importances = _get(app, f"/api/studies/{study['study_id']}/param_importances")
    (per_objective,) = importances["param_importances"]
    assert {p["name"] for p in per_objective} == names


def test_optuna_dashboard_reads_a_fit_study(tmp_path: Path) -> None:
    optuna_dashboard = pytest.importorskip("optuna_dashboard")
    import pneuma_gym
    from pneuma_gym.scenarios import get_scenario

    # 5 s of the step: a fit study (its replays are what the dashboard reads) in seconds
    ro = pneuma_gym.simulate("pid", scenario=get_scenario("paper-single-0.1", duration_s=5.0),
                             plant="paper-rig", seed=1)
    ro.save_csv(tmp_path / "rig.csv", measured=True)
    out = tmp_path / "fit"
    assert main(["fit", "--log", str(tmp_path / "rig.csv"), "--out", str(out), "--budget",
                 "12", "--batch", "12", "--params", "valve.effective_area,friction.viscous",
                 "--no-progress", "--no-polish", "--no-figures"]) == 0
    app = optuna_dashboard.wsgi(_storage(out))
    (study,) = _get(app, "/api/studies")["study_summaries"]
    detail = _get(app, f"/api/studies/{study['study_id']}")
    assert {p["name"] for p in detail["union_search_space"]} == {"valve.effective_area",
                                                                  "friction.viscous"}
    attrs = {a["key"] for a in detail["trials"][0]["user_attrs"]}
    assert "rms_x_um[rig]" in attrs


def test_studies_made_before_with_z_parameters_still_read() -> None:
    """Journals written before the gains were stored by name hold z0 .. z3: a resumed run
    reads them as they are."""
    import numpy as np

    from tuning.study_space import GainStudySpace, ZSpace

    layout = layout_for("cooperative", "shared")
    z = np.array([0.1, -0.4, 0.7, -1.0])
    space = GainStudySpace(layout)
    np.testing.assert_allclose(space.from_params(ZSpace(4).to_params(z)), z)
    np.testing.assert_allclose(space.from_params(space.to_params(z)), z, atol=1e-12)
    assert all(lo <= v <= hi for v, lo, hi in zip(space.to_params(z).values(), layout.lower,
                                                  layout.upper, strict=True))


def test_a_storage_that_cannot_be_opened_is_one_line(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    url = f"sqlite:///{tmp_path}/no/such/folder/study.db"
    code = main(["run", "--storage", url, "--force", "--budget", "8", "--no-progress",
                 "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and f"--storage {url!r} cannot be opened: " in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
