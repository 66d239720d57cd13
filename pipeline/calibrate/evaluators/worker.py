"""The worker side of the fit's evaluators: what one worker holds and how it simulates.

A worker (a process of the local pool, a Dask worker, or the fit's own process when it
runs serially) holds a :class:`WorkerState`: the sets of runs, the parameter set the
free values are written into, the free parameters' names, the solver tolerances, and
the simulators it has built. A run's simulator is built on its first use and reused by
every later parameter vector, which only changes numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import ModelError, ParameterError
from pipeline.model import Simulator

#: the default name of an evaluator's set of runs in the worker state
RUNS = "runs"


@dataclass
class WorkerState:
    """What one worker holds for the fit.

    Parameters
    ----------
    sets : dict
        Set name -> its runs (a list, or a dict by run index, of ``RunFitData``).
    base : ParameterSet
        The parameter set the free values are written into.
    names : list of str
        Names of the free parameters (the order of the vectors).
    solver : dict
        Solver tolerances passed to the model.
    sims : dict
        ``(set name, run index)`` -> the run's simulator, built on first use.
    token : str or None
        The evaluator this state belongs to (a Dask worker serves one evaluator at a
        time; a new token resets the state).
    """

    sets: dict
    base: object
    names: list
    solver: dict
    sims: dict = field(default_factory=dict)
    token: str | None = None

    def simulate(self, run_index: int, vector, tag: str = RUNS) -> np.ndarray | str:
        """Simulate run ``run_index`` of set ``tag`` with free values ``vector``.

        Returns
        -------
        ndarray or str
            The signals at the run's residual samples (``item.valid`` rows), shape
            (n_valid, n_signals) [SI]; or an error message naming the run on a failure
            (one failing run must not stop the fit's others).
        """
        item = self.sets[tag][run_index]
        key = (tag, run_index)
        try:
            if key not in self.sims:
                self.sims[key] = Simulator.for_run(
                    item.meta,
                    item.valve_table,
                    "replay",
                    solver=self.solver,
                    params=self.base,
                    names=self.names,
                    t=item.t,
                )
            out = self.sims[key].run(np.asarray(vector, dtype=float), item.signals)
        except (ModelError, ParameterError) as exc:  # e.g. an operating point the model refuses
            return f"{item.run_id}: {exc}"
        except (ValueError, FloatingPointError, ZeroDivisionError) as exc:
            return f"{item.run_id}: {type(exc).__name__}: {exc}"
        out = np.ascontiguousarray(out[item.valid])  # only the residual samples travel back
        if not np.all(np.isfinite(out)):
            return f"{item.run_id}: non-finite model output"
        return out

    def task(self, args) -> tuple:
        """``(k, run_index, simulation)`` of one task ``(k, tag, run_index, vector)``."""
        k, tag, run_index, vector = args
        return k, run_index, self.simulate(run_index, vector, tag)


#: This worker process's state (set by the pool's initializer, :func:`init_process`).
_PROCESS: WorkerState | None = None


def init_process_from_file(path: str, parent: int | None = None) -> None:
    """Initializer of a local pool's worker process whose state was written to ``path``
    (a pickle of ``(sets, base, names, solver)``, :class:`~pipeline.calibrate.evaluators.
    local.EvaluatorPool`): as :func:`init_process`.

    The pool passes a path and not the state itself: the state (the runs' tables, tens
    of MB) would travel in the start message of each worker, which the parent writes
    while that worker imports the package, one worker after the other.
    """
    import pickle

    with open(path, "rb") as fh:
        sets, base, names, solver = pickle.load(fh)
    init_process(sets, base, names, solver, parent)


def init_process(sets, base, names, solver, parent: int | None = None) -> None:
    """Initializer of a local pool's worker process: its :class:`WorkerState`; with
    ``parent`` (the pool's process id) it dies with that process
    (:func:`pipeline.parallel.die_with_parent`)."""
    global _PROCESS
    if parent is not None:
        from pipeline.parallel import die_with_parent

        die_with_parent(parent)
    _PROCESS = WorkerState(sets, base, list(names), dict(solver or {}))


def process_task(args) -> tuple:
    """One task on this worker process's state (the pool's picklable task function)."""
    if _PROCESS is None:
        raise RuntimeError("worker process not initialised (init_process)")
    return _PROCESS.task(args)
