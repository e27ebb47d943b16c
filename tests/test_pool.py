"""The studies' process pool (master/studies/pool.py): a block that ends by an exception (a failed
run, or SIGINT/SIGTERM raised by the CLI) cancels the runs not yet started instead of waiting for
them all, and a block that ends normally runs everything."""
from __future__ import annotations

import time

import pytest

from master.studies.pool import process_pool


def test_an_interrupted_block_cancels_the_runs_not_started():
    futs = []
    with pytest.raises(KeyboardInterrupt):
        with process_pool(1) as pool:
            futs = [pool.submit(time.sleep, 0.5) for _ in range(12)]
            raise KeyboardInterrupt  # as the CLI raises SIGTERM in the main thread
    # one worker: at most one run in progress and two queued for it (the executor's call queue
    # holds max_workers + 1), whatever the timing; every other one was never started
    assert sum(f.cancelled() for f in futs) >= 12 - 3
    assert all(f.done() for f in futs)


def test_a_block_that_ends_normally_runs_everything():
    with process_pool(2) as pool:
        futs = [pool.submit(pow, k, 2) for k in range(6)]
    assert [f.result() for f in futs] == [k * k for k in range(6)]
