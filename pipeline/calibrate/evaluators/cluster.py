"""The fit's residual simulations on a Dask cluster: a drop-in for the local
:class:`~pipeline.calibrate.evaluators.local.Evaluator`.

Same interface (``simulate(vectors, runs) -> out[k][j]``, ``n_sim``, ``on_batch``,
``close``, context manager) and the same per-run function: each task runs
:meth:`WorkerState.simulate <pipeline.calibrate.evaluators.worker.WorkerState.simulate>`
on a worker, which builds the run's simulator once per worker process and reuses it
for every later parameter vector, exactly as the local process pool does; so results
are identical to the local evaluator's. The prepared runs are scattered to the cluster
once; every evaluation then sends only the parameter vector.

``make_evaluator`` / ``open_evaluators`` (``pipeline.calibrate.evaluators``) choose
this evaluator when the fit is given a scheduler address (docs/scaling.md). Workers
must run one thread each (``dask worker --nthreads 1``); a lock keeps a
multi-threaded worker correct, but serial.
"""

from __future__ import annotations

import threading
import uuid
from collections.abc import Callable

import numpy as np

from pipeline.calibrate.evaluators.worker import RUNS, WorkerState

_LOCK = threading.Lock()
#: This Dask worker process's state (the evaluator it serves now, by token).
_STATE: WorkerState | None = None


def _simulate_remote(token: str, run_index: int, item, base, names, solver, vector):
    """Simulate ``item`` (run ``run_index``) with free values ``vector`` on a worker.

    ``token`` names the evaluator: a new one resets the worker's cached simulators.
    """
    global _STATE
    with _LOCK:
        if _STATE is None or _STATE.token != token:
            _STATE = WorkerState({RUNS: {}}, base, list(names), dict(solver), token=token)
        _STATE.sets[RUNS].setdefault(run_index, item)
        return _STATE.simulate(run_index, np.asarray(vector, dtype=float))


class DaskEvaluator:
    """Simulates runs for many free-parameter vectors on a Dask cluster.

    Parameters
    ----------
    items, base_params, names, solver
        As for the local ``Evaluator``: the runs (``prepare_run``), the parameter set
        the free values are written into, the free parameters' names (order of the
        vectors) and the solver tolerances.
    workers : int
        Ignored (the cluster decides); kept for the local evaluator's signature.
    client : dask.distributed.Client, optional
        Client to use; else one is opened to ``address``.
    address : str, optional
        Scheduler address, e.g. ``tcp://host:8786`` (needed without ``client``).

    Attributes
    ----------
    n_sim : int
        Simulations run so far.
    on_batch : callable or None
        Called with the number of simulations after every :meth:`simulate` batch.
    """

    def __init__(
        self,
        items,
        base_params,
        names,
        solver,
        workers: int = 1,
        *,
        client=None,
        address: str | None = None,
    ):
        from dask.distributed import Client

        self.items = list(items)
        self.names = list(names)
        self.base_params = base_params  # the values of the parameters not in names
        self.n_sim = 0
        self.on_batch: Callable[[int], None] | None = None
        self._own = client is None
        if client is None:
            if not address:
                raise ValueError("DaskEvaluator needs a client or a scheduler address")
            client = Client(address)
        self.client = client
        self._token = uuid.uuid4().hex
        self._solver = dict(solver or {})
        self._items = client.scatter(self.items)
        self._base = client.scatter(base_params, broadcast=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Release the scattered data (and the client if this evaluator opened it)."""
        if self.client is None:
            return
        if self._own:
            self.client.close()
        self.client = None

    def simulate(self, vectors, runs=None) -> list[list]:
        """Return ``out[k][j]``: run ``runs[j]`` simulated with ``vectors[k]``.

        Each entry is an ndarray (n_t, n_signals) or an error message (str).
        """
        runs = list(range(len(self.items))) if runs is None else list(runs)
        vectors = [np.asarray(v, dtype=float) for v in vectors]
        keys, futures = [], []
        for k, v in enumerate(vectors):
            for j, r in enumerate(runs):
                keys.append((k, j))
                futures.append(
                    self.client.submit(
                        _simulate_remote,
                        self._token,
                        r,
                        self._items[r],
                        self._base,
                        self.names,
                        self._solver,
                        v,
                        pure=False,
                    )
                )
        self.n_sim += len(futures)
        out: list[list] = [[None] * len(runs) for _ in vectors]
        for (k, j), res in zip(keys, self.client.gather(futures), strict=True):
            out[k][j] = res
        if self.on_batch is not None:
            self.on_batch(len(futures))
        return out
