"""From a rig's logs to a controller on the rig, in seven steps, on a synthetic rig.

    python examples/rig_workflow.py runs/rig-workflow           # the figures of the doc
    python examples/rig_workflow.py runs/rig-workflow --quick   # small budgets (the test's)

The "rig" is a hidden plant (:func:`rig_plant`: paper-rig with another rig's friction,
valve offsets, valve size and damping) that only this file knows, as a real rig's
parameters are known to nobody. Each step runs the command a user types (printed before
it runs, and run in this process by the same entry points) and prints its figure:

1. **logs**: the hand-tuned cooperative controller on the rig: a log to fit on, one to
   validate on, and the logs of the rig's three own tasks, whose demand columns are the
   trajectories of step 3;
2. **fit** the plant to the fit log, validated on the other (``pneuma-tune fit``): the
   error of each fitted parameter against the hidden truth;
3. **a suite** of the three task trajectories on the fitted plant (``pneuma-tune suite
   new``), and, for step 7 only, the same trajectories on the rig's true plant;
4. **tune** the cooperative gains on the suite (``pneuma-tune run --suite``) and **bench**
   every tuner there against the hand-tuned gains (``pneuma-tune bench --suite``);
5. **a residual agent** (PPO, ValveControl-v0 in residual mode) trained on the fitted
   plant's suite around the tuned gains (``python -m agents.train``);
6. **export** the gains (``pneuma-tune export``) and the policy as ONNX (``python -m
   agents.export``);
7. **the rig loop** (``examples/rig_loop.py``) replays hand-tuned, tuned, and tuned +
   residual on every task, on the fitted plant and on the true one: the J on the true
   plant, and how much of the improvement found on the fitted plant survives there (the
   sim-to-real gap a user meets).

Everything lands in the folder given; ``workflow.json`` holds every figure printed.
``docs/rig-workflow.md`` walks through the same steps and quotes a full run's figures.
"""

from __future__ import annotations

import agents  # noqa: F401  (first: sets OMP_WAIT_POLICY before numba's and torch's threads)

# isort: split
import argparse
import dataclasses
import json
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))  # rig_loop, beside this file

import rig_loop  # noqa: E402

from pneuma_gym.params import PlantParams, preset  # noqa: E402

#: the rig's three own tasks: (name, registered scenario, its overrides)
TASKS = (("lift", "paper-heave", {}), ("tilt", "roll-heave", {}),
         ("wander", "random-smooth", {"seed": 1001}))


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How much each step computes: the full run's (the doc's figures) or the test's."""

    fit_log_s: float = 20.0
    task_s: float = 10.0
    fit_budget: int = 1500
    tune_budget: int = 300
    bench: bool = True  # the full user plan (5 seeds, budgets 100 and 300)
    train_steps: int = 300_000


FULL = Sizes()
QUICK = Sizes(fit_log_s=8.0, task_s=2.0, fit_budget=200, tune_budget=16, bench=False,
              train_steps=512)


def rig_plant() -> PlantParams:
    """The hidden plant of the synthetic rig."""
    return preset("paper-rig").replace(
        valve={"effective_area": 2.1e-6}, friction={"viscous": 210.0},
        branches=[{"friction_scale": 1.3, "null_offset": 0.02},
                  {"friction_scale": 1.1, "null_offset": -0.015},
                  {"friction_scale": 0.75, "null_offset": 0.01}])


def _say(text: str) -> None:
    print(text, flush=True)


def _command(program: str, main: Callable[[list[str]], int], argv: Sequence[str]) -> None:
    """Print the command line a user types, then run it in this process."""
    _say("$ " + program + " " + " ".join(shlex.quote(str(a)) for a in argv))
    code = main([str(a) for a in argv])
    if code != 0:
        raise SystemExit(f"rig_workflow: the step above exited with status {code}")


def _tune(argv: Sequence[str]) -> None:
    from tuning.cli import main

    _command(".venv/bin/pneuma-tune", main, argv)


def step_logs(folder: Path, sizes: Sizes) -> dict[str, Any]:
    """1. The rig's logs (hand-tuned cooperative controller, sensor noise on)."""
    import pneuma_gym
    from pneuma_gym.scenarios import get_scenario

    logs = folder / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    plant = rig_plant()
    made = {}
    runs = [("fit", get_scenario("random-smooth", duration_s=sizes.fit_log_s), 1),
            ("check", get_scenario("roll-heave", duration_s=min(10.0, sizes.fit_log_s)), 2)]
    runs += [(name, get_scenario(sc, duration_s=sizes.task_s, **over), 10 + k)
             for k, (name, sc, over) in enumerate(TASKS)]
    for name, scenario, seed in runs:
        ro = pneuma_gym.simulate("cooperative", scenario=scenario, plant=plant, seed=seed)
        ro.save_csv(logs / f"{name}.csv", measured=True)
        made[name] = float(ro.t[-1])
    _say(f"1. logs of the rig in {logs}: " +
         ", ".join(f"{n}.csv ({s:.0f} s)" for n, s in made.items()))
    return {"logs_s": made}


def step_fit(folder: Path, sizes: Sizes) -> dict[str, Any]:
    """2. Fit the plant to the fit log, validated on the check log."""
    from pneuma_gym.fitting.parameters import parameter_space

    _tune(["fit", "--log", folder / "logs" / "fit.csv", "--validate",
           folder / "logs" / "check.csv", "--budget", sizes.fit_budget, "--out",
           folder / "fit", "--no-progress", "--force"])
    summary = json.loads((folder / "fit" / "fit_summary.json").read_text())
    names = list(summary["parameters"])
    truth = parameter_space(rig_plant(), names).base_values()
    errors = {n: 100.0 * (summary["parameters"][n]["value"] - t) / abs(t)
              for n, t in zip(names, truth, strict=True)}
    _say("2. fitted parameters, error against the hidden truth: " +
         ", ".join(f"{n} {e:+.2f} %" for n, e in errors.items()))
    return {"fit_error_pct": errors, "fit_max_abs_error_pct": max(map(abs, errors.values()))}


def step_suites(folder: Path) -> dict[str, Any]:
    """3. A suite of the three task trajectories on the fitted plant (and on the truth)."""
    from pneuma_gym.params import save

    tasks = [folder / "logs" / f"{name}.csv" for name, _, _ in TASKS]
    _tune(["suite", "new", "--scenarios", *tasks, "--plant",
           folder / "fit" / "fitted_plant.toml", "--out", folder / "rig-suite.toml",
           "--force"])
    # only this simulation has the rig's true plant: step 7's stand-in for the rig itself
    save(rig_plant(), folder / "true_plant.toml")
    _tune(["suite", "new", "--scenarios", *tasks, "--plant", folder / "true_plant.toml",
           "--out", folder / "true-suite.toml", "--force"])
    _say(f"3. {folder / 'rig-suite.toml'}: {len(tasks)} cases on the fitted plant")
    return {}


def step_tune(folder: Path, sizes: Sizes) -> dict[str, Any]:
    """4. Tune the cooperative gains on the suite; bench every tuner there."""
    suite = folder / "rig-suite.toml"
    _tune(["run", "--suite", suite, "--budget", sizes.tune_budget, "--out",
           folder / "tuned", "--no-progress", "--no-figures", "--force"])
    from pneuma_gym.controllers.defaults import hand_tuned
    from pneuma_gym.protocol import evaluate_suite

    status = json.loads((folder / "tuned" / "run_status.json").read_text())
    hand = float(evaluate_suite("cooperative", hand_tuned("cooperative"), str(suite)).cost[0])
    figures: dict[str, Any] = {"tuned_j": status["best_cost"], "hand_tuned_j": hand}
    _say(f"4. tuned cooperative gains: mean J {status['best_cost']:.4f} on the suite "
         f"(hand-tuned {hand:.4f})")
    if sizes.bench:
        _tune(["bench", "--suite", suite, "--out", folder / "bench", "--no-progress",
               "--force"])
        figures["bench_report"] = str(folder / "bench" / "benchmark.md")
        _say(f"   every tuner against the hand-tuned gains: {figures['bench_report']}")
    return figures


def step_train(folder: Path, sizes: Sizes) -> dict[str, Any]:
    """5. A residual PPO agent on the fitted plant's suite, around the tuned gains."""
    from agents.train import main

    suite = folder / "rig-suite.toml"
    argv = ["--env", "PneumaGym/ValveControl-v0", "--algo", "ppo", "--timesteps",
            sizes.train_steps, "--env-kwargs", f"suite:{suite}", "mode:residual",
            f"base_gains:{folder / 'tuned' / 'best_gains.json'}", "--eval-suite", suite,
            "--out", folder / "agent", "--no-progress"]
    if sizes.train_steps < 10_000:  # the test's: a few short rollouts, one evaluation
        argv += ["--n-envs", "2", "--hyperparams", "n_steps:64", "batch_size:64",
                 "n_epochs:2", "--eval-freq", str(sizes.train_steps)]
    _command(".venv/bin/python -m agents.train", main, argv)
    best = json.loads((folder / "agent" / "best.json").read_text())
    _say(f"5. residual agent: best validation J {best['val_j']:.4f} at {best['timesteps']} "
         "steps (on the fitted plant's suite)")
    return {"agent_best_val_j": best["val_j"], "agent_best_steps": best["timesteps"]}


def step_export(folder: Path) -> dict[str, Any]:
    """6. The gains and the policy, in the forms a rig's controller loads."""
    from agents.export import main

    _tune(["export", folder / "tuned", "--out", folder / "gains.json"])
    _command(".venv/bin/python -m agents.export", main,
             [folder / "agent", "--format", "onnx", "--out", folder / "policy.onnx"])
    _say(f"6. exported {folder / 'gains.json'} and {folder / 'policy.onnx'} (its sheet: "
         f"{folder / 'policy.md'})")
    return {}


def step_rig_loop(folder: Path) -> dict[str, Any]:
    """7. Hand-tuned, tuned and tuned + residual through the rig loop, on the fitted plant
    and on the true one."""
    from agents.deploy import load_policy
    from pneuma_gym.controllers.defaults import hand_tuned

    sheet = rig_loop.load_sheet(folder / "policy.json")
    policy = load_policy(folder / sheet["policy"]["file"])
    hand = folder / "hand_gains.json"
    hand_tuned("cooperative").save(hand)

    def zero(obs: np.ndarray) -> np.ndarray:  # no residual: the base controller alone
        return np.zeros((len(obs), 3), dtype=np.float32)

    table: dict[str, dict[str, list[float]]] = {}
    n_cases = len(TASKS)
    for plant, suite in (("fitted", "rig-suite.toml"), ("true", "true-suite.toml")):
        rows: dict[str, list[float]] = {"hand-tuned": [], "tuned": [], "tuned + residual": []}
        for case in range(n_cases):
            s = str(folder / suite)
            rows["hand-tuned"].append(rig_loop.rig_run(sheet, zero, s, case, hand)[0])
            rows["tuned"].append(rig_loop.rig_run(sheet, zero, s, case, folder / "gains.json")[0])
            rows["tuned + residual"].append(
                rig_loop.rig_run(sheet, policy, s, case, folder / "gains.json")[0])
        table[plant] = rows
    j_env = rig_loop.env_run(sheet, policy, str(folder / "true-suite.toml"), 0)[0]
    mean = {p: {k: float(np.mean(v)) for k, v in rows.items()} for p, rows in table.items()}

    def gain(p: str, k: str) -> float:  # % lower J than the hand-tuned gains
        return 100.0 * (1.0 - mean[p][k] / mean[p]["hand-tuned"])

    kept = {k: (gain("true", k) / gain("fitted", k) if gain("fitted", k) else float("nan"))
            for k in ("tuned", "tuned + residual")}
    _say("7. J through the rig loop, mean over the tasks (fitted plant | true plant):")
    for k in ("hand-tuned", "tuned", "tuned + residual"):
        extra = "" if k == "hand-tuned" else (
            f"  ({gain('fitted', k):+.1f} % | {gain('true', k):+.1f} % lower than "
            f"hand-tuned; {100 * kept[k]:.0f} % of the fitted plant's gain kept)")
        _say(f"   {k:17} {mean['fitted'][k]:8.4f} | {mean['true'][k]:8.4f}{extra}")
    return {"j": table, "j_mean": mean,
            "improvement_pct": {p: {k: gain(p, k) for k in ("tuned", "tuned + residual")}
                                for p in mean},
            "improvement_kept": kept,
            "rig_loop_vs_env_rel": abs(table["true"]["tuned + residual"][0] - j_env) / j_env}


def summary_table(figures: dict[str, Any]) -> str:
    """The figures of a run (its ``workflow.json``) as the Markdown tables the doc quotes."""
    lines = ["| fitted parameter | error against the hidden plant |", "|---|---:|"]
    lines += [f"| `{n}` | {e:+.2f} % |" for n, e in figures["fit_error_pct"].items()]
    lines += ["", "| gains (mean J over the 3 tasks, rig loop) | fitted plant | true plant | "
              "lower than hand-tuned: fitted / true | share of the gain kept on the true "
              "plant |", "|---|---:|---:|---:|---:|"]
    mean, better = figures["j_mean"], figures["improvement_pct"]
    for k in ("hand-tuned", "tuned", "tuned + residual"):
        if k == "hand-tuned":
            rest = "— | —"
        else:
            rest = (f"{better['fitted'][k]:.1f} % / {better['true'][k]:.1f} % | "
                    f"{100 * figures['improvement_kept'][k]:.0f} %")
        lines.append(f"| {k} | {mean['fitted'][k]:.4f} | {mean['true'][k]:.4f} | {rest} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the seven steps into a folder; the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folder", type=Path, help="where every step writes (created)")
    p.add_argument("--quick", action="store_true",
                   help="small budgets and a 512-step agent (half a minute; numbers that show "
                        "the path, not results)")
    args = p.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    folder = args.folder
    folder.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Any] = {"sizes": dataclasses.asdict(sizes), "step_s": {}}
    steps: list[tuple[str, Callable[[], dict[str, Any]]]] = [
        ("logs", lambda: step_logs(folder, sizes)), ("fit", lambda: step_fit(folder, sizes)),
        ("suites", lambda: step_suites(folder)), ("tune", lambda: step_tune(folder, sizes)),
        ("train", lambda: step_train(folder, sizes)), ("export", lambda: step_export(folder)),
        ("rig loop", lambda: step_rig_loop(folder))]
    for name, step in steps:
        t0 = time.perf_counter()
        figures |= step()
        figures["step_s"][name] = round(time.perf_counter() - t0, 1)
        _say(f"   ({name}: {figures['step_s'][name]:.1f} s)")
    (folder / "workflow.json").write_text(json.dumps(figures, indent=2) + "\n")
    _say(f"every figure above is in {folder / 'workflow.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
