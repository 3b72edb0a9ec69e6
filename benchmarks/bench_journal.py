"""Study journal overhead per trial. Run with ``python benchmarks/bench_journal.py`` (part of
``make bench``; a few seconds). Prints, as its last lines::

    journal_trial_ms_optuna=<ms of storage per trial, optuna's JournalFileBackend (fsync
                             after every append)>
    journal_trial_ms=<the same with tuning.journal.JournalFile (fsync at most once a s)>
    journal_speedup=<the first over the second>

A study of TRIALS trials of a 4-parameter objective that costs nothing, so the time is
optuna's bookkeeping and the journal's appends; both backends in this process, on the same
file system (a temporary folder next to the repository's ``runs/``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import optuna
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

from tuning.journal import JournalFile, JournalFlock

TRIALS = 300
ROOT = Path(__file__).resolve().parents[1]


def per_trial_ms(backend: JournalFileBackend) -> float:
    """ms per trial of a study on ``backend`` (random sampler, seed 0)."""
    study = optuna.create_study(storage=JournalStorage(backend),
                                sampler=optuna.samplers.RandomSampler(seed=0))
    start = time.perf_counter()
    study.optimize(lambda t: sum(t.suggest_float(f"g{i}", 0, 1) for i in range(4)),
                   n_trials=TRIALS)
    return 1e3 * (time.perf_counter() - start) / TRIALS


def main() -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    (ROOT / "runs").mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory(dir=ROOT / "runs") as tmp:
        optuna_path = Path(tmp) / "optuna.journal"
        eager = per_trial_ms(JournalFileBackend(str(optuna_path),
                                                lock_obj=JournalFlock(optuna_path)))
        ours = per_trial_ms(JournalFile(Path(tmp) / "ours.journal"))
    print(f"journal_trial_ms_optuna={eager:.2f}")
    print(f"journal_trial_ms={ours:.2f}")
    print(f"journal_speedup={eager / ours:.2f}")


if __name__ == "__main__":
    main()
