"""Episode jobs run one after another or in parallel processes, with a progress bar."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence

from tqdm import tqdm


def run_jobs(fn: Callable[[object], int], jobs: Sequence, workers: int, bar: tqdm) -> None:
    """Runs ``fn(job)`` for every job, in ``workers`` spawned processes when more than one, advancing ``bar``
    by what each call returns."""
    if workers > 1 and len(jobs) > 0:
        with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for done in pool.imap_unordered(fn, jobs):
                bar.update(done)
    else:
        for job in jobs:
            bar.update(fn(job))
