"""The fit's residual simulations on a Dask cluster: a drop-in for the calibration's
``Evaluator`` (``pipeline.calibrate.problem``).

Same interface (``simulate(vectors, runs) -> out[k][j]``, ``n_sim``, ``close``,
context manager) and the same per-run function: each task runs
``problem._simulate_one`` on a worker, which builds the run's simulator once per
worker process and reuses it for every later parameter vector, exactly as the local
process pool does; so results are identical to the local evaluator's. The prepared
runs are scattered to the cluster once; every evaluation then sends only the
parameter vector.

Not wired into ``eer fit`` yet: the calibration chooses its evaluator (see
docs/scaling.md). Workers must run one thread each (``dask worker --nthreads 1``);
a lock keeps a multi-threaded worker correct, but serial.
"""

from __future__ import annotations

import threading
import uuid

import numpy as np

_LOCK = threading.Lock()


def _simulate_remote(token: str, run_index: int, item, base, names, solver, vector):
    """Simulate ``item`` (run ``run_index``) with free values ``vector`` on a worker.

    ``token`` names the evaluator: a new one resets the worker's cached simulators.
    """
    from pipeline.calibrate import problem

    with _LOCK:
        state = problem._W
        if state.get("token") != token:
            problem._init_worker({problem.RUNS: {}}, base, names, solver)
            state["token"] = token
        state["sets"][problem.RUNS].setdefault(run_index, item)
        return problem._simulate_one(run_index, np.asarray(vector, dtype=float))


class DaskEvaluator:
    """Simulates runs for many free-parameter vectors on a Dask cluster.

    Parameters
    ----------
    items, base_params, names, solver
        As for ``pipeline.calibrate.problem.Evaluator``: the runs (``prepare_run``), the
        parameter set the free values are written into, the free parameters' names
        (order of the vectors) and the solver tolerances.
    workers : int
        Ignored (the cluster decides); kept for the local evaluator's signature.
    client : dask.distributed.Client, optional
        Client to use; else one is opened to ``address``.
    address : str, optional
        Scheduler address (default ``EER_SCHEDULER``).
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

        from pipeline.parallel import scheduler_address

        self.items = list(items)
        self.names = list(names)
        self.n_sim = 0
        self._own = client is None
        if client is None:
            address = scheduler_address(address)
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
        return out
