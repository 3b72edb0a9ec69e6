"""Amortised gain tuners: how close one forward pass gets to tuning each case.

    python -m agents.amortized --suite full --out runs/amortized --results results \\
        --ship agents/models/gain_tuner.json

A user with a new trajectory or a newly fitted rig can run a CMA-ES study (hundreds of
rollouts), or ask an amortised tuner, which maps the case's plant and scenario features
(the GainTuning-v0 observation) to gains in one forward pass. This benchmark measures the
tuners on ``test-v0`` against the best fixed gains, every one as a correction ``fixed *
4 ** a`` of the same fixed gains:

* **fixed gains**: the CMA-ES studies of the agent plan (on ``train-v0`` and on a sample
  of ``train-proc-v0``), the one of lowest ``val-v0`` J;
* **per-family gains**: one CMA-ES search per family over its contexts of the labelled
  sample, chosen by the case's family;
* **supervised tuner**: ridge regression (:mod:`agents.gain_tuner`) of the best action of
  each of N ``train-proc-v0`` contexts (one CMA-ES search per context) on the
  observation, its degree and penalty selected on ``val-v0``; and the same with the
  family as a privileged feature;
* **RL tuners**: GainTuning-v0 PPO and SAC trained on ``train-proc-v0`` (5 seeds, the
  agent plan's ``tuning`` runs, checkpoints selected on ``val-v0``);
* **per-case search**: the same CMA-ES search on each test case (hindsight), and the
  hindsight oracle of ``results/oracle.csv`` (480 rollouts, full bounds).

It writes ``amortized.md``, ``amortized.csv`` and figures to ``--results``, the agent
plan's report to ``--results``/``agents-<plan>``, and with ``--ship`` the supervised tuner
as the default model of ``python -m agents.suggest``. Every search and training is cached
in ``--out``: a killed run resumes where it stopped. User errors exit with status 2 and a
one-line message.

    python -m agents.amortized --suite full ... --dask-scheduler 127.0.0.1:8786

evaluates the fixed gains' CMA-ES batches on a Dask cluster and trains every RL run there
as one task (as ``python -m agents.benchmark --dask-scheduler``, with the results of a
local run), while this process runs the label searches beside them. On 2 cores, a
2-worker ``LocalCluster`` and this process are the fastest way through the full plan.
A cluster away for ``--dask-timeout`` s stops the run with status 1, resumably.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from agents.amortized_plan import AmortizedPlan, get_plan
from agents.amortized_records import AmortizedResults, Labels, Supervised
from agents.amortized_search import (
    SearchSettings,
    context_search,
    family_search,
    gains_of,
    observations,
    per_case_j,
)
from agents.benchmark_records import AgentRun, FixedBaseline
from agents.gain_tuner import fit
from pneuma_gym.protocol import get_suite
from pneuma_gym.protocol.tables import FAMILIES
from tuning.objective import DASK_TIMEOUT_S

PROG = "python -m agents.amortized"


def _progress(label: str, total: int, enabled: bool) -> Callable[[int], None]:
    """A callable ``done -> None`` printing ``label done/total`` at most every 10 %."""
    step = max(1, total // 10)

    def show(done: int) -> None:
        if enabled and (done % step == 0 or done == total):
            print(f"  {label}: {done}/{total}", flush=True)
    return show


def label_suite(suite: str, settings: SearchSettings, cache: Path, progress: bool,
                what: str) -> Labels:
    """Search the best action of every case of ``suite`` (cached per case)."""
    s = get_suite(suite)
    obs = observations(suite)
    show = _progress(what, len(s.cases), progress)
    recs = []
    for i in range(len(s.cases)):
        recs.append(context_search(suite, i, settings, cache))
        show(i + 1)
    return Labels(obs, [c.family for c in s.cases], np.array([r["action"] for r in recs]),
                  np.array([r["j"] for r in recs]), np.array([r["j_fixed"] for r in recs]),
                  np.array([r["wall_s"] for r in recs]),
                  np.array([r["evaluations"] for r in recs]))


def one_hot(families: list[str]) -> np.ndarray:
    """(n, families) indicator of each case's family, in the order of ``FAMILIES``."""
    names = list(FAMILIES)
    out = np.zeros((len(families), len(names)))
    for i, f in enumerate(families):
        out[i, names.index(f)] = 1.0
    return out


def fit_supervised(plan: AmortizedPlan, labels: Labels, n: int, fixed: FixedBaseline,
                   val_obs: np.ndarray, test_obs: np.ndarray, val_suite: str,
                   test_suite: str, privileged: bool = False,
                   meta: dict[str, Any] | None = None) -> Supervised:
    """Fit every (degree, ridge) candidate on the first ``n`` labels, keep the one of the
    lowest validation IQM of J / fixed gains, and score it on the test suite."""
    from agents.amortized_search import CONTROLLER, LAYOUT
    from pneuma_gym.controllers.gains import layout_for
    from pneuma_gym.envs.features import PLANT_FEATURE_NAMES, SCENARIO_FEATURE_NAMES
    from pneuma_gym.stats import iqm

    layout = layout_for(CONTROLLER, LAYOUT)
    names = list(PLANT_FEATURE_NAMES + SCENARIO_FEATURE_NAMES)
    x, vx, tx = labels.obs[:n], val_obs, test_obs
    if privileged:
        val_fam = [c.family for c in get_suite(val_suite).cases]
        test_fam = [c.family for c in get_suite(test_suite).cases]
        x = np.hstack([x, one_hot(labels.families[:n])])
        vx, tx = np.hstack([vx, one_hot(val_fam)]), np.hstack([tx, one_hot(test_fam)])
        names += [f"family_{f}" for f in FAMILIES]
    f_gains = fixed.gains[fixed.selected].values
    tuners = [fit(x, labels.actions[:n], degree=d, ridge=r, fixed=f_gains,
                  lower=layout.lower, upper=layout.upper, feature_names=names,
                  meta=meta) for d in plan.degrees for r in plan.ridges]
    val_j = per_case_j(np.array([t.gains(vx) for t in tuners]), val_suite)
    scores = [iqm(v / fixed.val_j[fixed.selected]) for v in val_j]
    best = int(np.argmin(scores))
    candidates = [{"degree": t.degree, "ridge": t.ridge, "val_iqm_over_fixed": s}
                  for t, s in zip(tuners, scores, strict=True)]
    test_j = per_case_j(tuners[best].gains(tx)[None], test_suite)[0]
    return Supervised(tuners[best], float(scores[best]), candidates, test_j)


def _forward_us(fn: Callable[[np.ndarray], Any], obs: np.ndarray, n: int = 200) -> float:
    """Median µs of ``fn`` on one observation (1, O)."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn(obs)
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def searches(plan: AmortizedPlan, fixed: FixedBaseline, test_suite: str, out: Path,
             progress: bool) -> tuple[Labels, Labels, dict[str, list[float]]]:
    """The plan's CMA-ES searches around the selected fixed gains (cached under ``out``):
    the labels of ``plan.label_suite``, the per-case searches of ``test_suite``, and the
    best action of each family over its first contexts of the labels."""
    f_gains = tuple(float(v) for v in fixed.gains[fixed.selected].values)
    label_settings = SearchSettings(f_gains, plan.label_budget, plan.label_popsize)
    print(f"labels: one CMA-ES search ({plan.label_budget} rollouts) per context of "
          f"{plan.label_suite}", flush=True)
    labels = label_suite(plan.label_suite, label_settings, out / "labels" / plan.label_suite,
                         progress, "labelled contexts")
    test_search = label_suite(test_suite, label_settings, out / "labels" / test_suite,
                              progress, f"per-case searches on {test_suite}")
    family_settings = SearchSettings(f_gains, plan.family_budget, plan.family_popsize)
    family_actions: dict[str, list[float]] = {}
    print(f"per-family gains: one CMA-ES search ({plan.family_budget} points) per family "
          f"over its first {plan.family_contexts} contexts", flush=True)
    for family in FAMILIES:
        idx = [i for i, f in enumerate(labels.families) if f == family][:plan.family_contexts]
        if not idx:
            continue
        rec = family_search(plan.label_suite, family, idx, family_settings,
                            out / "families" / plan.label_suite)
        family_actions[family] = rec["action"]
    return labels, test_search, family_actions


def run_amortized(plan: AmortizedPlan, out: Path, results: Path, progress: bool = True,
                  command: str = "", oracle_csv: Path | None = None,
                  ship: Path | None = None, agents_csv: Path | None = None,
                  dask_scheduler: str = "", dask_timeout: float = DASK_TIMEOUT_S) -> Path:
    """Run the plan (resumably) and write the report; return the path of
    ``amortized.md``.

    ``oracle_csv``: ``results/oracle.csv`` (its row is left out when absent or of other
    cases); ``ship``: where to write the supervised tuner too; ``agents_csv``: the
    ``train-v0`` agent benchmark's CSV, whose residual PPO the report quotes.
    ``dask_scheduler``: the fixed gains' studies and the trainings on this Dask
    scheduler, the searches in this process meanwhile (empty: everything here, one
    after the other).

    Raises
    ------
    tuning.config.ClusterError
        The cluster stayed away ``dask_timeout`` s (what finished is kept).
    """
    from agents.amortized_report import write_report
    from agents.benchmark import fixed_baseline, run_trainings
    from agents.benchmark_plan import get_plan as get_agent_plan
    from agents.benchmark_report import write_report as write_agents_report

    t0 = time.perf_counter()
    out = out.absolute()
    aplan = get_agent_plan(plan.agents)
    test_suite, val_suite = aplan.test_suite, aplan.val_suite
    if dask_scheduler:
        # the searches need only the fixed gains: they run here while the cluster trains
        first = fixed_baseline(aplan, out, progress=progress, dask_scheduler=dask_scheduler,
                               dask_timeout=dask_timeout)
        with ThreadPoolExecutor(1) as pool:
            trainings = pool.submit(run_trainings, aplan, out, progress=progress,
                                    dask_scheduler=dask_scheduler, dask_timeout=dask_timeout)
            labels, test_search, family_actions = searches(plan, first, test_suite, out,
                                                           progress)
            fixed, runs = trainings.result()
    else:
        fixed, runs = run_trainings(aplan, out, progress=progress)
        labels, test_search, family_actions = searches(plan, fixed, test_suite, out,
                                                       progress)
    agents_report = write_agents_report(aplan, fixed, runs, results / f"agents-{aplan.name}",
                                        command=command, wall_s=time.perf_counter() - t0)
    f_gains = tuple(float(v) for v in fixed.gains[fixed.selected].values)
    val_obs, test_obs = observations(val_suite), test_search.obs
    test_families = [c.family for c in get_suite(test_suite).cases]
    family_gains = np.array([gains_of(np.array(f_gains), family_actions.get(f, [0.0] * 4))
                             for f in test_families])
    test_j: dict[str, np.ndarray] = {
        "fixed gains": fixed.test_j[fixed.selected][None],
        "per-family gains": per_case_j(family_gains[None], test_suite),
    }
    meta = {"label_suite": plan.label_suite, "val_suite": val_suite,
            "fixed_gains_from": fixed.selected_label, "command": command}
    supervised = fit_supervised(plan, labels, labels.obs.shape[0], fixed, val_obs, test_obs,
                                val_suite, test_suite, meta=meta)
    privileged = fit_supervised(plan, labels, labels.obs.shape[0], fixed, val_obs, test_obs,
                                val_suite, test_suite, privileged=True)
    test_j["supervised tuner"] = supervised.test_j[None]
    test_j["supervised, family given"] = privileged.test_j[None]
    for algo in aplan.algos:
        j = np.array([r.test_j for r in runs if (r.task, r.algo) == ("tuning", algo)])
        if j.size:
            test_j[f"RL tuner: {algo}"] = j
    test_j["per-case search (hindsight)"] = test_search.j[None]
    oracle = oracle_j(oracle_csv, test_suite) if oracle_csv is not None else None
    if oracle is not None:
        test_j["hindsight oracle (results/oracle.csv)"] = oracle[None]

    # learning curve over the number of labelled contexts (supervised)
    curve = []
    for n in plan.context_counts:
        sup = fit_supervised(plan, labels, n, fixed, val_obs, test_obs, val_suite, test_suite)
        curve.append({"contexts": n, "val_iqm_over_fixed": sup.val_score,
                      "test_j": sup.test_j})

    seconds = _times(supervised, runs, test_obs, test_search)
    if ship is not None:
        supervised.tuner.save(ship)
        print(f"wrote the supervised tuner to {ship}", flush=True)
    from agents.amortized_report import agents_csv_ratio

    extra = {"test_suite": test_suite, "val_suite": val_suite,
             "residual_train_v0": agents_csv_ratio(agents_csv, "residual", "ppo")
             if agents_csv is not None else None}
    res = AmortizedResults(plan, fixed, test_j, seconds, supervised, privileged, curve,
                           labels, test_search, family_actions, runs, agents_report,
                           time.perf_counter() - t0, command, extra)
    return write_report(res, results)


def _times(supervised: Supervised, runs: list[AgentRun], test_obs: np.ndarray,
           test_search: Labels) -> dict[str, str]:
    """The time to gains for a new case, per method, as the report prints it."""
    sup_us = _forward_us(supervised.tuner.gains, test_obs[:1])
    out = {"fixed gains": "none (the same gains)", "per-family gains": "none (a lookup)",
           "supervised tuner": f"one forward pass, {sup_us:.0f} µs",
           "supervised, family given": f"one forward pass, {sup_us:.0f} µs"}
    from agents.evaluate import load_agent

    for algo in sorted({r.algo for r in runs if r.task == "tuning"}):
        run = next(r for r in runs if (r.task, r.algo) == ("tuning", algo))
        _, policy = load_agent(run.run_dir)
        us = _forward_us(policy, test_obs[:1].astype(np.float32), n=50)
        out[f"RL tuner: {algo}"] = f"one forward pass, {us / 1000:.2f} ms"
    study = (f"a study: {np.median(test_search.evaluations):.0f} rollouts, "
             f"{np.median(test_search.wall_s):.1f} s (median)")
    out["per-case search (hindsight)"] = study
    out["hindsight oracle (results/oracle.csv)"] = "a study: 480 rollouts"
    return out


def oracle_j(path: Path, test_suite: str) -> np.ndarray | None:
    """The hindsight oracle's J (cases,) of ``test_suite`` from ``results/oracle.csv``
    (its ``oracle-fixed`` rows), None when the file is absent or lacks a case."""
    import csv

    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = {r["case"]: float(r["J"]) for r in csv.DictReader(f)
                if r.get("suite") == test_suite and r.get("method") == "oracle-fixed"}
    ids = get_suite(test_suite).case_ids
    if not all(c in rows for c in ids):
        return None
    return np.array([rows[c] for c in ids])


def check_inputs(out: Path, results: Path, ship: Path | None, dask_scheduler: str = "",
                 dask_timeout: float = DASK_TIMEOUT_S) -> None:
    """The folders and files the run writes, and the cluster's address, checked before
    anything runs.

    Raises
    ------
    ValueError
        An ``out`` or ``results`` that cannot be a folder, a ``ship`` that is a folder, a
        ``dask_scheduler`` that is not ``[scheme://]host:port``, a ``dask_timeout`` < 1 s.
    """
    from agents.benchmark import check_dask_options
    from pneuma_gym.toml_files import check_output_dir

    check_dask_options(dask_scheduler, dask_timeout)

    check_output_dir(out, "--out", ValueError)
    check_output_dir(results, "--results", ValueError)
    if ship is not None and (ship.is_dir() or ship.suffix != ".json"):
        raise ValueError(f"--ship {ship} must be a .json file path")


def main(argv: list[str] | None = None) -> int:
    """The command line of ``python -m agents.amortized``; returns the exit status."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", default="quick", help="plan: quick | full (default quick)")
    p.add_argument("--out", type=Path, default=None,
                   help="benchmark folder, every search and training cached there "
                        "(default runs/amortized-<suite>)")
    p.add_argument("--results", type=Path, default=None,
                   help="where amortized.md, amortized.csv and figures go (default: --out)")
    p.add_argument("--oracle-csv", type=Path, default=Path("results/oracle.csv"),
                   help="the hindsight oracles' CSV (default results/oracle.csv; its row is "
                        "left out if absent or of other cases)")
    p.add_argument("--agents-csv", type=Path, default=Path("results/agents.csv"),
                   help="the train-v0 agent benchmark's CSV, whose residual PPO the report "
                        "quotes (default results/agents.csv; skipped if absent)")
    p.add_argument("--ship", type=Path, default=None,
                   help="also write the supervised tuner there (the default model of "
                        "python -m agents.suggest is agents/models/gain_tuner.json)")
    p.add_argument("--dask-scheduler", default="",
                   help="tune the fixed gains' batches and train every RL run on this Dask "
                        "scheduler ([tcp://]host:port; the run folders on a file system "
                        "every worker mounts at the same path), the searches here "
                        "meanwhile (default: none, all here)")
    p.add_argument("--dask-timeout", type=float, default=DASK_TIMEOUT_S,
                   help="s the run waits in total for the scheduler and a worker to "
                        f"(re)appear before it stops (resumable) (default {DASK_TIMEOUT_S:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    args = p.parse_args(argv)
    from agents.benchmark import StaleRunError
    from agents.train import TrainError
    from tuning.config import ClusterError

    try:
        plan = get_plan(args.suite)
        out = args.out or Path(f"runs/amortized-{plan.name}")
        results = args.results or out
        check_inputs(out, results, args.ship, args.dask_scheduler, args.dask_timeout)
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    command = f"{PROG} " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        path = run_amortized(plan, out, results, not args.no_progress, command,
                             args.oracle_csv, args.ship, args.agents_csv,
                             args.dask_scheduler, args.dask_timeout)
    except (FileNotFoundError, StaleRunError, TrainError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"{PROG}: error: {exc}; every finished search and training is kept in "
              f"{out}: run the same command again (with or without --dask-scheduler) to "
              "resume", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
