"""Run per-run work in parallel: serially, on a local process pool, or on Dask.

Every per-run task is a pure function of picklable arguments (file paths,
numbers), so the same call runs on this machine or on a Dask cluster
(``--scheduler tcp://host:8786`` or ``EER_SCHEDULER``) with identical results.
Results come back in the order of the inputs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from pipeline.progress import progress_bar


def default_workers() -> int:
    """Number of worker processes to use by default: the machine's cores."""
    return max(1, os.cpu_count() or 1)


def scheduler_address(explicit: str | None = None) -> str | None:
    """The Dask scheduler to use: ``explicit``, else ``$EER_SCHEDULER``, else None."""
    return explicit or os.environ.get("EER_SCHEDULER") or None


def use_scheduler(address: str | None) -> None:
    """Make ``address`` the scheduler of this process's per-run work (sets ``EER_SCHEDULER``).

    Does nothing for None, so ``$EER_SCHEDULER`` from the environment still applies.
    """
    if address:
        os.environ["EER_SCHEDULER"] = address


def map_runs(
    fn: Callable[..., Any],
    items: Sequence[Any],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    description: str = "working",
    quiet: bool = False,
    client=None,
) -> list[Any]:
    """Apply ``fn`` to every item and return the results in input order.

    Parameters
    ----------
    fn : callable
        A module-level (picklable) function of one item.
    items : sequence
    workers : int, optional
        Local worker processes (default: the number of cores); 1 runs serially.
    scheduler : str, optional
        Address of a Dask scheduler; when given (or ``EER_SCHEDULER`` is set)
        the work goes to that cluster instead of local processes.
    description : str
        Label of the progress bar.
    quiet : bool
        No progress output.
    client : dask.distributed.Client, optional
        An existing Dask client to use (tests pass a LocalCluster's).

    Notes
    -----
    ``fn`` should catch the errors it expects and return them as data, so that
    one failing run never stops the others.
    """
    items = list(items)
    results: list[Any] = [None] * len(items)
    if not items:
        return results
    address = scheduler_address(scheduler)
    with progress_bar(description, len(items), quiet) as advance:
        if client is not None or address:
            from dask.distributed import Client
            from dask.distributed import as_completed as dask_completed

            own = client is None
            client = client or Client(address)
            try:
                futures = client.map(fn, items, pure=False)
                index = {f.key: i for i, f in enumerate(futures)}
                for fut in dask_completed(futures):
                    results[index[fut.key]] = fut.result()
                    advance()
            finally:
                if own:
                    client.close()
            return results
        workers = default_workers() if workers is None else max(1, int(workers))
        if workers == 1 or len(items) == 1:
            for i, item in enumerate(items):
                results[i] = fn(item)
                advance()
            return results
        pool = ProcessPoolExecutor(max_workers=min(workers, len(items)))
        try:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                advance()
        except BaseException:
            _abandon(pool)  # Ctrl-C / SIGTERM: do not wait for the rest of the queue
            raise
        pool.shutdown(wait=True)
    return results


def _abandon(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and stop the workers (they clean up their own
    temporary files: the atomic writes remove them when interrupted)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=2.0)  # compiled code sees the signal only when it returns
        if proc.is_alive():
            proc.kill()  # a temporary file it leaves is removed by the next eer run
            proc.join(timeout=5.0)
