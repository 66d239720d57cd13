"""The fit's run simulations on this machine: in-process or in a local process pool.

:class:`EvaluatorPool` is one set of worker processes for several named sets of runs
(the fit's stages); :class:`Evaluator` simulates one set for many free-parameter
vectors, on its own pool or a shared one; :class:`RunSubset` restricts an evaluator to
some of its runs.
"""

from __future__ import annotations

import os
import pickle
import shutil
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

from pipeline import fp_env
from pipeline.calibrate.evaluators.worker import RUNS, WorkerState, process_task


class EvaluatorPool:
    """One set of worker processes for several sets of runs (the fit's stages).

    Starting a worker costs about 2 s (a Python process, the package, the compiled
    model); a fit that opened a pool per stage paid that three times. Each set keeps
    its own simulators in the workers. The workers read their state from one file
    that the pool writes when it starts and removes when it closes: the start of a
    2-worker pool for the 36 runs took 2.2-2.8 s so, against 3.4-4.7 s with the state
    in each worker's start message (2026-12-25).

    Parameters
    ----------
    sets : dict of str to list of RunFitData
        The sets of runs, by name.
    base_params, names, solver, workers
        As for :class:`Evaluator`; shared by every set.
    """

    def __init__(self, sets, base_params, names, solver, workers: int = 1):
        self.sets = {k: list(v) for k, v in sets.items()}
        longest = max((len(v) for v in self.sets.values()), default=1)
        self.workers = max(1, min(int(workers), os.cpu_count() or 1, longest or 1))
        self._pool = None
        self._payload: str | None = None  # folder of the workers' state file
        self._args = (self.sets, base_params, list(names), dict(solver or {}))
        # serial: this pool's own state, so that two serial evaluators never share one
        self._state = WorkerState(*self._args) if self.workers == 1 else None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Shut the worker processes down."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._payload is not None:
            shutil.rmtree(self._payload, ignore_errors=True)
            self._payload = None

    def run(self, tasks):
        """Results ``(k, run_index, simulation)`` of ``tasks`` ``(k, tag, run_index,
        vector)``, in order: on the process pool (started on first use) or serially."""
        if self._state is not None:
            return (self._state.task(t) for t in tasks)
        if self._pool is None:
            from pipeline.model.jit_cache import announce_compile

            announce_compile()  # the workers' first simulation may compile the kernel
            # the workers' state goes through a file, written once: in the start message
            # of each worker it was written while that worker imported the package, one
            # worker after the other (2.6 s each for the fit's runs, 2026-12-24)
            self._payload = tempfile.mkdtemp(prefix="eer-pool-")
            path = os.path.join(self._payload, "state.pickle")
            with open(path, "wb") as fh:
                pickle.dump(self._args, fh, protocol=pickle.HIGHEST_PROTOCOL)
            # a spawned worker pins its floating-point paths as this process did before
            # it imports numpy (pipeline.fp_env), then reads its state
            init, initargs = fp_env.worker_initializer(
                "pipeline.calibrate.evaluators.worker:init_process_from_file", path, os.getpid()
            )
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=get_context("spawn"), initializer=init, initargs=initargs
            )
        return self._pool.map(process_task, tasks, chunksize=1)

    def evaluator(self, tag: str) -> Evaluator:
        """An :class:`Evaluator` of set ``tag`` on these workers (closing it keeps them)."""
        return Evaluator(self.sets[tag], self._args[1], self._args[2], None, pool=self, tag=tag)


class Evaluator:
    """Simulates runs for many free-parameter vectors, in-process or in a process pool.

    Parameters
    ----------
    items : list of RunFitData
        The runs.
    base_params : ParameterSet
        The set the free values are written into.
    names : list of str
        Names of the free parameters (order of the vectors).
    solver : dict
        Solver tolerances passed to the model.
    workers : int
        Worker processes (1 = in this process).
    pool : EvaluatorPool, optional
        Workers to share (:meth:`EvaluatorPool.evaluator`); ``items`` are then its set
        ``tag`` and ``base_params``, ``solver``, ``workers`` are the pool's.
    tag : str
        Name of the set of runs in the workers.

    Attributes
    ----------
    n_sim : int
        Simulations run so far.
    on_batch : callable or None
        Called with the number of simulations after every :meth:`simulate` batch
        (e.g. to advance a progress bar); None: nothing is called.
    """

    def __init__(self, items, base_params, names, solver, workers: int = 1, *, pool=None, tag=RUNS):
        self.items = list(items)
        self.names = list(names)
        self.base_params = base_params  # the values of the parameters not in names
        self.n_sim = 0
        self.on_batch: Callable[[int], None] | None = None
        self.tag = tag
        self._own = pool is None
        self._shared = (
            EvaluatorPool({tag: self.items}, base_params, names, solver, workers)
            if pool is None
            else pool
        )
        self.workers = self._shared.workers

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Shut the worker pool down (if this evaluator started it)."""
        if self._own:
            self._shared.close()

    def simulate(self, vectors, runs=None) -> list[list]:
        """Return ``out[k][j]``: run ``runs[j]`` simulated with ``vectors[k]``.

        Each entry is an ndarray (n_valid, n_signals), the residual samples of the run
        (``item.valid`` rows) [SI], or an error message (str).
        """
        runs = list(range(len(self.items))) if runs is None else list(runs)
        vectors = [np.asarray(v, dtype=float) for v in vectors]
        out: list[list] = [[None] * len(runs) for _ in vectors]
        pos = {r: j for j, r in enumerate(runs)}
        # longest runs first: better load balance
        order = sorted(runs, key=lambda r: -self.items[r].t.size)
        tasks = [(k, self.tag, r, v) for r in order for k, v in enumerate(vectors)]
        self.n_sim += len(tasks)
        for k, r, res in self._shared.run(tasks):
            out[k][pos[r]] = res
        if self.on_batch is not None:
            self.on_batch(len(tasks))
        return out


class RunSubset:
    """An evaluator restricted to some of its runs (a fit that left failed runs out).

    ``simulate(vectors, runs)`` takes positions in ``indices``; entries are as the
    wrapped evaluator's. ``n_sim`` and ``on_batch`` are the wrapped evaluator's.
    """

    def __init__(self, evaluator, indices):
        self.evaluator = evaluator
        self.indices = list(indices)
        self.items = [evaluator.items[i] for i in self.indices]
        self.base_params = getattr(evaluator, "base_params", None)

    @property
    def n_sim(self) -> int:
        """Simulations run by the wrapped evaluator."""
        return self.evaluator.n_sim

    @property
    def on_batch(self) -> Callable[[int], None] | None:
        """The wrapped evaluator's batch hook (see :class:`Evaluator`)."""
        return self.evaluator.on_batch

    @on_batch.setter
    def on_batch(self, hook: Callable[[int], None] | None) -> None:
        self.evaluator.on_batch = hook

    def simulate(self, vectors, runs=None) -> list[list]:
        """As the wrapped evaluator's ``simulate``, with ``runs`` positions in ``indices``."""
        runs = range(len(self.indices)) if runs is None else runs
        return self.evaluator.simulate(vectors, [self.indices[r] for r in runs])
