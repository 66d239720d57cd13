"""The fit's run simulators: a local process pool, or a Dask cluster.

``make_evaluator`` gives one evaluator of a set of runs, ``open_evaluators`` several
named sets sharing one set of workers. Both ``fitting`` (every stage) and ``supply``
(the regulator stage) take their evaluators from here, so neither imports the other
for them.
"""

from __future__ import annotations

from contextlib import contextmanager

from pipeline.calibrate.problem import Evaluator, EvaluatorPool


def make_evaluator(items, base, names, solver, workers):
    """The run simulator of the fit: a local process pool, or the Dask cluster when a
    scheduler is configured (``EER_SCHEDULER``, set by ``eer run --scheduler``)."""
    from pipeline.parallel import scheduler_address

    if scheduler_address():
        from pipeline.dask_evaluator import DaskEvaluator

        return DaskEvaluator(items, base, names, solver, workers)
    return Evaluator(items, base, names, solver, workers)


@contextmanager
def open_evaluators(sets: dict, base, names, solver, workers):
    """Evaluators of several named sets of runs that share one set of workers.

    Locally that is one :class:`EvaluatorPool` (worker processes start once per fit,
    not once per stage); with a Dask scheduler, one ``DaskEvaluator`` per set on the
    cluster. Yields a dict: set name -> evaluator.
    """
    from pipeline.parallel import scheduler_address

    if scheduler_address():
        evs = {k: make_evaluator(v, base, names, solver, workers) for k, v in sets.items()}
        try:
            yield evs
        finally:
            for ev in evs.values():
                ev.close()
        return
    with EvaluatorPool(sets, base, names, solver, workers) as pool:
        yield {k: pool.evaluator(k) for k in sets}
