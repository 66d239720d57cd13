"""Run per-run work in parallel: serially, on a local process pool, or on Dask.

Every per-run task is a pure function of picklable arguments (file paths,
numbers), so the same call runs on this machine or on a Dask cluster with identical
results. Results come back in the order of the inputs.

The scheduler address is an argument of every call here. Only the command line reads
the environment: each CLI's ``--scheduler`` option defaults to ``$EER_SCHEDULER``,
resolved once by :func:`scheduler_address` at the CLI edge and passed down.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from pipeline import fp_env
from pipeline.progress import progress_bar

#: prctl(2) option: the signal a process gets when its parent exits (Linux)
PR_SET_PDEATHSIG = 1


def default_workers() -> int:
    """Number of worker processes to use by default: the machine's cores."""
    return max(1, os.cpu_count() or 1)


#: Environment variable that is the default of every CLI's ``--scheduler``.
SCHEDULER_ENV = "EER_SCHEDULER"


def scheduler_address(option: str | None = None) -> str | None:
    """The Dask scheduler a command uses: its ``--scheduler`` value, else ``$EER_SCHEDULER``.

    Called once per command, at the CLI edge; the library below takes the result as an
    argument and never reads the environment.

    Parameters
    ----------
    option : str or None
        The ``--scheduler`` option's value: None when not given (then the environment
        decides); an empty string means no scheduler, whatever the environment says.

    Returns
    -------
    str or None
        The address (e.g. ``tcp://host:8786``), or None to work locally.
    """
    value = os.environ.get(SCHEDULER_ENV) if option is None else option
    return value or None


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
        Address of a Dask scheduler (e.g. ``tcp://host:8786``); when given the work
        goes to that cluster instead of local processes.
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
    address = scheduler or None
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
        before = set(multiprocessing.active_children())
        # the workers pin their floating-point paths as this process did, then die with it
        init, initargs = fp_env.worker_initializer("pipeline.parallel:die_with_parent", os.getpid())
        pool = ProcessPoolExecutor(
            max_workers=min(workers, len(items)), initializer=init, initargs=initargs
        )
        try:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                advance()
        except BaseException:
            # Ctrl-C / SIGTERM: do not wait for the rest of the queue
            _abandon(pool, [c for c in multiprocessing.active_children() if c not in before])
            raise
        pool.shutdown(wait=True)
    return results


def die_with_parent(parent: int) -> None:
    """In a pool's worker process: be killed when ``parent`` (the pid that made the pool)
    exits (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; elsewhere nothing), and leave at
    once if it is already gone.

    A signal that lands while the pool forks a worker can leave that worker out of
    every table of the parent (the pool's, multiprocessing's), so nothing stops it; it
    waits for work for ever and holds the pipes it inherited (the caller's stdout and
    stderr) open. Seen under load in tests/test_pipeline.py: SIGTERM in validate's
    pool, the test's ``communicate`` waiting 600 s on the orphan's stderr.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
        except (OSError, AttributeError):  # no prctl in this libc: the parent's cleanup only
            pass
    if os.getppid() != parent:
        os._exit(0)


def _abandon(pool: ProcessPoolExecutor, started=()) -> None:
    """Cancel what has not started and stop the workers (they clean up their own
    temporary files: the atomic writes remove them when interrupted).

    ``started``: the child processes that appeared since the pool was made. A signal
    that lands while the pool forks a worker can leave it out of the pool's own table;
    alive and waiting for work, it would hold the interpreter's exit (multiprocessing
    joins its children there) for ever, so it is stopped with the others.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    processes += [c for c in started if c not in processes]
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=2.0)  # compiled code sees the signal only when it returns
        if proc.is_alive():
            proc.kill()  # a temporary file it leaves is removed by the next eer run
            proc.join(timeout=5.0)
