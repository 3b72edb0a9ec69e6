"""Wall time of the quick benchmark (``pneuma-tune bench --suite quick``) from empty study
folders, kernels already compiled. Part of ``make bench``; prints, as its last line::

    bench_quick_s=<seconds>
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from pneuma_gym.protocol import evaluate_suite
from tuning.bench import run_bench
from tuning.bench_plan import PLANS
from tuning.bench_report import write_report


def main() -> None:
    plan = PLANS["quick"]
    evaluate_suite("pid", [40.0, 20.0, 0.3], plan.train)  # compile / load the kernels
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_bench(plan, Path(tmp) / "runs")
        write_report(res, Path(tmp) / "results", "pneuma-tune bench --suite quick")
        wall = time.perf_counter() - t0
    print(f"quick benchmark: {len(res.runs)} studies, tables and figures")
    print(f"bench_quick_s={wall:.1f}")


if __name__ == "__main__":
    main()
