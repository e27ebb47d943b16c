"""The process pool of the studies that run cases in parallel (paper, robustness, seeds).

``concurrent.futures.ProcessPoolExecutor`` used as a ``with`` block waits, when the block ends by an
exception, for every run submitted, started or not: a ``dpcosim paper --jobs 2`` stopped by SIGTERM
or Ctrl-C (the CLI raises them as an exception in the main thread) went on running its remaining
cases for minutes. :func:`process_pool` cancels the runs not yet started instead; the runs in
progress end first (one case each), so no worker is left behind.
"""
from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def process_pool(jobs: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``jobs`` spawned worker processes (spawn: no state forked from the caller, whose
    FMUs and threads must not be copied); on an exception the runs not started are cancelled."""
    pool = ProcessPoolExecutor(max_workers=max(1, int(jobs)), mp_context=mp.get_context("spawn"))
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
