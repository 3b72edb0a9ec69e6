"""The soak test (``reliability/soak.py``) on a reduced run, its memory judge and its CLI.

The full soak (10^6 env steps, issue 13) is a documented command (``reliability/README.md``);
here a 640-vector-step run (40 960 env steps, ~280 autoresets) must repeat bit for bit
with the same seed (in another process, with another ``PYTHONHASHSEED`` and another numba
thread count), differ with another seed, keep memory flat, and a leak injected into the
vector env must make the same judge fail.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from script_modules import load_script

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "reliability" / "soak.py"
#: the reduced soak: 640 vector steps of 64 envs; the warm-up (30 %, 192 steps) covers the
#: first episode ends (100-160 steps), when the suite's episodes are cached
ENV_STEPS = 640 * 64
WARMUP = 0.3


soak = load_script("reliability/soak.py", "reliability_soak")


def _reduced(seed: int = 0, **kw: Any) -> Any:
    return soak.run_soak(ENV_STEPS, 64, seed=seed,
                         limits=soak.Limits(warmup_fraction=WARMUP), **kw)


@pytest.fixture(scope="module")
def baseline() -> Any:
    """The reduced soak with seed 0 on every core numba has (a parallel test run gives its
    workers one thread each by default; the other process's run below uses one)."""
    import numba

    return _reduced(0, threads=numba.config.NUMBA_NUM_THREADS)


# --- the reduced soak -----------------------------------------------------------------
@pytest.mark.slow
def test_reduced_soak_is_flat_and_exercises_autoreset(baseline: Any) -> None:
    res = baseline
    assert res.vector_steps == 640 and res.env_steps == ENV_STEPS
    assert res.failures == [], res.failures
    assert res.anomalies == dict.fromkeys(soak.ANOMALIES, 0)
    # every episode that ended before the last step was reset at the next one
    assert res.episodes_ended >= 64 * 2 and res.truncations + res.terminations == res.episodes_ended
    assert res.episodes_ended - 64 <= res.autoresets <= res.episodes_ended
    m = res.memory
    assert m.warmup_step == 200 * 64 and m.py_bytes_per_step is not None
    assert len(res.windows) >= 15 and abs(m.rss_growth) < 16 * soak.MiB
    assert [c.step for c in res.checkpoints] == list(range(0, ENV_STEPS + 1, ENV_STEPS // 32))


#: a short soak (64 vector steps, before the first episode ends) is enough to tell two
#: seeds apart from the first reset on, and the same seed from a repeat of it in the same
#: process: the full reduced run is needed by the memory judge and the autoresets, which
#: the baseline fixture, the injected leak and the other process's run exercise
SHORT_STEPS = 64 * 64


@pytest.mark.slow
def test_same_seed_same_run_other_seed_other_run() -> None:
    first, again, other = (soak.run_soak(SHORT_STEPS, 64, seed=seed) for seed in (0, 0, 1))
    assert again.digest == first.digest
    assert [c.digest for c in again.checkpoints] == [c.digest for c in first.checkpoints]
    assert soak.compare_runs(first.to_json(), again.to_json()) is None
    assert other.digest != first.digest
    assert other.checkpoints[0].digest != first.checkpoints[0].digest  # the first reset
    assert soak.compare_runs(first.to_json(), other.to_json()) is not None


@pytest.mark.slow
def test_cli_in_another_process_with_one_thread_reproduces_the_run(
        baseline: Any, tmp_path: Path) -> None:
    """The same seed in another process, with another ``PYTHONHASHSEED`` and one numba
    thread instead of every core: the same hash at every checkpoint."""
    earlier = tmp_path / "a.json"
    earlier.write_text(json.dumps(baseline.to_json()))
    out = tmp_path / "b.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": "12345"}
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--steps", str(ENV_STEPS), "--warmup", str(WARMUP),
         "--threads", "1", "--compare", str(earlier), "--json", str(out), "--no-progress"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "identical hashes" in proc.stdout and "soak: passed" in proc.stdout
    again = json.loads(out.read_text())
    assert again["digest"] == baseline.digest
    assert [c["digest"] for c in again["checkpoints"]] == [c.digest
                                                           for c in baseline.checkpoints]
    assert again["autoresets"] == baseline.autoresets


@pytest.mark.slow
def test_an_injected_leak_fails_the_judge(monkeypatch: pytest.MonkeyPatch) -> None:
    """A vector env that keeps, per step, 512 KiB of numpy (RSS and tracemalloc see it) and
    300 small Python objects (blocks and tracemalloc) fails each memory check. (At 64 KiB a
    step, a test process whose heap earlier tests had left full of freed chunks absorbed
    the leak without its resident memory growing: the leak must outgrow any such heap.)"""
    from pneuma_gym.envs.vector import NativeVectorEnv

    kept: list[Any] = []
    step = NativeVectorEnv.step

    def leaky_step(self: NativeVectorEnv, actions: np.ndarray) -> Any:
        kept.append((np.ones(65536), [(i,) for i in range(300)]))
        return step(self, actions)

    monkeypatch.setattr(NativeVectorEnv, "step", leaky_step)
    # half the reduced soak: 320 steps leak 160 MiB, ten times the RSS limit
    res = soak.run_soak(ENV_STEPS // 2, 64, seed=0, limits=soak.Limits(warmup_fraction=WARMUP))
    assert len(kept) == 320
    text = " | ".join(res.failures)
    assert len(res.failures) == 3, text
    for name in ("RSS grew", "Python blocks grew", "tracemalloc"):
        assert name in text, text


@pytest.mark.slow
def test_one_step_episodes_are_reset_every_other_step() -> None:
    """GainTuning-v0 ends every episode after one step (terminated); in NEXT_STEP mode the
    next step only resets. Its step info names the scenario too, so the count must not
    read resets off the ``scenario`` key."""
    res = soak.run_soak(40, 4, env_id="PneumaGym/GainTuning-v0", seed=0)
    assert res.vector_steps == 10 and res.anomalies == dict.fromkeys(soak.ANOMALIES, 0)
    assert res.episodes_ended == res.terminations == 20 and res.autoresets == 20


# --- the judge, on synthetic readings (no env) ----------------------------------------
def _checkpoints(rss: np.ndarray, blocks: np.ndarray | None = None) -> list[Any]:
    blocks = np.full(rss.shape, 1000) if blocks is None else blocks
    return [soak.Checkpoint(int(k * 1000), int(r), int(b), "")
            for k, (r, b) in enumerate(zip(rss, blocks, strict=True))]


def test_check_memory_passes_flat_noisy_readings_and_ignores_the_warmup() -> None:
    rng = np.random.default_rng(0)
    rss = 300 * soak.MiB + rng.normal(0, 1 * soak.MiB, 101)
    rss[:10] -= np.linspace(200, 0, 10) * soak.MiB  # growth in the warm-up only
    report = soak.check_memory(_checkpoints(rss), [], 100_000, soak.Limits())
    assert report.failures == [] and report.warmup_step == 10_000
    assert report.rss_peak == int(rss.max()) and report.py_growth is None


def test_check_memory_fails_a_steady_rss_growth_and_reports_its_slope() -> None:
    rss = 300 * soak.MiB + np.linspace(0, 40, 101) * soak.MiB  # 40 MiB over 100 000 steps
    report = soak.check_memory(_checkpoints(rss), [], 100_000, soak.Limits())
    assert report.rss_slope == pytest.approx(40 * soak.MiB, rel=1e-9)  # per 10^5 steps
    assert report.rss_growth == pytest.approx(36 * soak.MiB, rel=1e-9)  # after warm-up
    assert len(report.failures) == 1 and "RSS grew 36.0 MiB" in report.failures[0]
    lenient = soak.Limits(max_rss_growth=64 * soak.MiB)
    assert soak.check_memory(_checkpoints(rss), [], 100_000, lenient).failures == []


def test_check_memory_fails_python_growth_from_blocks_or_tracemalloc() -> None:
    flat = np.full(101, 300 * soak.MiB)
    blocks = np.linspace(1000, 100_000, 101)
    report = soak.check_memory(_checkpoints(flat, blocks), [], 100_000, soak.Limits())
    assert len(report.failures) == 1 and "Python blocks" in report.failures[0]
    windows = [soak.TraceWindow(s, s + 100, s + 500, rate)
               for s, rate in zip(range(20_000, 100_000, 1000), [0.0] * 10 + [60.0] * 70,
                                  strict=False)]
    report = soak.check_memory(_checkpoints(flat), windows, 100_000, soak.Limits())
    assert report.py_bytes_per_step == 60.0  # the median: a few quiet windows do not hide it
    assert len(report.failures) == 1 and "tracemalloc" in report.failures[0]


@pytest.mark.parametrize(("field", "value"), [("warmup_fraction", 0.95),
                                              ("max_rss_growth", -1.0),
                                              ("max_py_growth", float("nan"))])
def test_limits_reject_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        soak.Limits(**{field: value})


def test_compare_runs_names_the_first_interval_that_differs() -> None:
    def run(digests: list[str], seed: int = 0) -> dict[str, Any]:
        return {"env_id": soak.DEFAULT_ENV, "num_envs": 4, "env_steps": 400, "seed": seed,
                "env_kwargs": {}, "digest": digests[-1],
                "checkpoints": [{"step": 100 * k, "digest": d} for k, d in enumerate(digests)]}

    a = run(["a0", "a1", "a2", "a3", "a4"])
    assert soak.compare_runs(a, run(["a0", "a1", "a2", "a3", "a4"])) is None
    why = soak.compare_runs(a, run(["a0", "a1", "x2", "x3", "x4"]))
    assert why is not None and "between env steps 100 and 200" in why
    assert "not comparable" in (soak.compare_runs(a, run(["a0"] * 5, seed=1)) or "")


def test_run_soak_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="env_steps = 0 must be a whole number >= 1"):
        soak.run_soak(0)
    with pytest.raises(ValueError, match="seed = -1"):
        soak.run_soak(10, seed=-1)
    with pytest.raises(ValueError, match="is not one of"):
        soak.run_soak(10, env_id="PneumaGym/Nope-v0")


def test_env_kwargs_are_those_ppo_trains_with() -> None:
    import yaml

    ppo = yaml.safe_load((ROOT / "agents" / "hyperparams" / "ppo.yml").read_text())
    from pneuma_gym.envs.registration import ENV_IDS

    assert set(soak.ENV_KWARGS) == set(ENV_IDS)
    for env_id, kwargs in soak.ENV_KWARGS.items():
        assert kwargs == ppo[env_id]["env_kwargs"], env_id


# --- command-line errors: exit 2, a message, no traceback, nothing written ------------
@pytest.mark.parametrize(("argv", "message"), [
    (["--steps", "0"], "--steps: 0 must be >= 1"),
    (["--steps", "1e6"], "--steps: '1e6' is not a whole number"),
    (["--num-envs", "-3"], "--num-envs: -3 must be >= 1"),
    (["--seed", "-1"], "--seed: -1 must be >= 0"),
    (["--env", "PneumaGym/Nope-v0"], "invalid choice: 'PneumaGym/Nope-v0'"),
    (["--warmup", "1.5"], "--warmup: 1.5 must be in [0, 0.9]"),
    (["--max-rss-growth-mib", "inf"], "must be a finite number >= 0"),
])
def test_cli_rejects_bad_flags(capsys: pytest.CaptureFixture[str], argv: list[str],
                               message: str) -> None:
    with pytest.raises(SystemExit) as exc:
        soak.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and message in err and "Traceback" not in err


def test_cli_overwrites_nothing_and_checks_compare_files(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    existing = tmp_path / "old.json"
    existing.write_text("keep me")
    cases = [
        (["--json", str(existing)], "exists; not overwritten"),
        (["--compare", str(tmp_path / "missing.json")], "not a soak result JSON"),
        (["--compare", str(existing)], "not a soak result JSON"),
    ]
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"env_id": soak.DEFAULT_ENV, "num_envs": 64, "env_steps": 640,
                                 "seed": 0, "digest": "x", "checkpoints": []}))
    cases.append((["--compare", str(other), "--steps", "6400"], "use the same --env"))
    for argv, message in cases:
        with pytest.raises(SystemExit) as exc:
            soak.main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and message in err, (argv, err)
    assert existing.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.json", "other.json"]
