"""Stopping a worker pool (``pipeline.parallel``): no child process outlives it.

A signal that lands while a ``ProcessPoolExecutor`` forks its workers can leave a
worker out of the pool's own table; alive and waiting for work, it would hold the
interpreter's exit, which joins every child without a timeout.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

from pipeline.parallel import _abandon, map_runs


def _wait_for_work() -> None:
    time.sleep(60.0)


def test_abandon_stops_a_child_the_pool_does_not_list():
    ctx = multiprocessing.get_context("fork")
    pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx)
    pool.submit(time.sleep, 0.0).result()  # the pool's own worker is up
    stray = ctx.Process(target=_wait_for_work)  # as a worker forked but not yet listed
    stray.start()
    t0 = time.monotonic()
    _abandon(pool, [stray])
    assert not stray.is_alive() and stray.exitcode is not None
    assert not any(p.is_alive() for p in (pool._processes or {}).values())
    assert time.monotonic() - t0 < 10.0  # terminate, join(2 s), kill: bounded


def test_map_runs_keeps_order_with_workers():
    assert map_runs(abs, [-3, 2, -1], workers=2, quiet=True) == [3, 2, 1]
