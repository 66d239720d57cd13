"""The fit's run simulators: a local process pool, or a Dask cluster.

``make_evaluator`` gives one evaluator of a set of runs, ``open_evaluators`` several
named sets sharing one set of workers. Both ``fitting`` (every stage) and ``supply``
(the regulator stage) take their evaluators from here, so neither imports the other
for them. The scheduler address is an argument (``eer fit --scheduler`` and ``eer
run --scheduler`` pass it down); nothing here reads the environment.

Modules: ``worker`` (:class:`WorkerState`, what a worker holds and how it simulates),
``local`` (:class:`Evaluator`, :class:`EvaluatorPool`, :class:`RunSubset`),
``cluster`` (:class:`DaskEvaluator`).
"""

from __future__ import annotations

from contextlib import contextmanager

from pipeline.calibrate.evaluators.cluster import DaskEvaluator
from pipeline.calibrate.evaluators.local import Evaluator, EvaluatorPool, RunSubset
from pipeline.calibrate.evaluators.worker import RUNS, WorkerState

__all__ = [
    "RUNS",
    "DaskEvaluator",
    "Evaluator",
    "EvaluatorPool",
    "RunSubset",
    "WorkerState",
    "make_evaluator",
    "open_evaluators",
]


def make_evaluator(items, base, names, solver, workers, *, scheduler: str | None = None):
    """The run simulator of the fit.

    Parameters
    ----------
    items, base, names, solver, workers
        As for :class:`Evaluator`.
    scheduler : str, optional
        Address of a Dask scheduler (e.g. ``tcp://host:8786``): the runs are simulated
        on that cluster (:class:`DaskEvaluator`); None: a local process pool of
        ``workers`` processes.
    """
    if scheduler:
        return DaskEvaluator(items, base, names, solver, workers, address=scheduler)
    return Evaluator(items, base, names, solver, workers)


@contextmanager
def open_evaluators(sets: dict, base, names, solver, workers, *, scheduler: str | None = None):
    """Evaluators of several named sets of runs that share one set of workers.

    Locally that is one :class:`EvaluatorPool` (worker processes start once per fit,
    not once per stage); with a Dask ``scheduler`` address, one :class:`DaskEvaluator`
    per set on the cluster. Yields a dict: set name -> evaluator.
    """
    if scheduler:
        evs = {
            k: make_evaluator(v, base, names, solver, workers, scheduler=scheduler)
            for k, v in sets.items()
        }
        try:
            yield evs
        finally:
            for evaluator in evs.values():
                evaluator.close()
        return
    with EvaluatorPool(sets, base, names, solver, workers) as pool:
        yield {k: pool.evaluator(k) for k in sets}
