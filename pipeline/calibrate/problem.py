"""The calibration problem: measured runs, their simulators, and the scaled residuals.

Data are loaded and decimated once, outside the residual function; each run's
simulator is built once (per worker process) and reused by every evaluation, which
only changes numbers. Runs are simulated in parallel in a process pool.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np
import pandas as pd

from pipeline.calibrate import adapter
from pipeline.errors import ModelError, ParameterError


@dataclass
class RunFitData:
    """One measured run prepared for the fit (picklable, no simulator inside).

    ``t`` [s] and ``measured`` (n_t, n_signals) [SI] are on the fit's (decimated) time
    base; ``valid`` marks samples whose every fitted signal the run has is finite;
    ``present`` marks the signals the run has at all (an optional channel, e.g. the
    force sensor, may be absent: its residuals are then zero for this run).
    """

    run_id: str
    meta: object
    t: np.ndarray
    signals: tuple[str, ...]
    measured: np.ndarray
    valid: np.ndarray
    valve_table: pd.DataFrame = field(repr=False)
    present: np.ndarray | None = None
    #: (n_valid, n_signals) 0/1: which residual samples of each signal count (the
    #: force channel only where the model represents it, force_checks.force_residual_mask)
    mask: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """Length of the run [s]."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


def prepare_run(
    run,
    signals: tuple[str, ...],
    decimate: int = 1,
    max_cycles: int | None = None,
    supply: bool = False,
) -> RunFitData:
    """Prepare a ``Run`` for the fit: its 1 kHz time base, residual mask every ``decimate``-th.

    The model ticks at the bench's 1 kHz (its controller and valve events live on that
    clock), so the simulation keeps the full time base; only every ``decimate``-th
    sample enters the residuals (``valid``). ``max_cycles`` cuts the run at the end of
    that cycle (a cheaper simulation for the global stage). ``supply`` keeps the
    measured supply pressure ``p_s`` [Pa abs] in the valve table, so that the replay
    follows it instead of the regulator model.
    """
    data = run.data
    if max_cycles:
        from pipeline.cycles import find_cycles

        cyc = find_cycles(data)
        if len(cyc) > max_cycles:
            t_cut = float(cyc["t_end"].iloc[max_cycles - 1])
            data = data[data["t"] <= t_cut]
    t = data["t"].to_numpy(dtype=float)
    measured = np.column_stack([data[s].to_numpy(dtype=float) for s in signals])
    present = np.isfinite(measured).any(axis=0)
    measured[:, ~present] = 0.0  # absent channel: no residual (Residuals.vector)
    valid = np.all(np.isfinite(measured), axis=1)
    keep = np.zeros(t.size, dtype=bool)
    keep[:: max(1, int(decimate))] = True
    valid &= keep
    valves = data[["t", "val1", "val2", "val3", *(["p_s"] if supply else [])]].copy()
    mask = None
    if "force" in signals and present[list(signals).index("force")]:
        from types import SimpleNamespace

        from pipeline.calibrate.force_checks import force_residual_mask

        try:
            counted = force_residual_mask(SimpleNamespace(data=data, meta=run.meta))
        except ParameterError:
            counted = None  # an operating point the model refuses: the run fails, named
        if counted is not None:
            mask = np.ones((int(valid.sum()), len(signals)))
            mask[:, list(signals).index("force")] = counted[valid]
    return RunFitData(
        run.meta.run_id, run.meta, t, tuple(signals), measured, valid, valves, present, mask
    )


def spread_subset(items: list[RunFitData], k: int) -> list[int]:
    """``k`` runs spread over the operating points (sorted by ps, pb, vt, every n-th)."""
    if k <= 0 or k >= len(items):
        return list(range(len(items)))
    order = sorted(
        range(len(items)),
        key=lambda i: (
            float(items[i].meta.supply_pressure_bar),
            float(items[i].meta.critical_pressure_bar),
            float(items[i].meta.tank_volume_l),
        ),
    )
    picks = np.linspace(0, len(order) - 1, k).round().astype(int)
    return sorted({order[i] for i in picks})


# --- worker side -------------------------------------------------------------------------

#: the default name of an evaluator's set of runs in the worker state
RUNS = "runs"

_W: dict = {}


def _init_worker(sets, base_params, names, solver, state: dict | None = None):
    """Worker state (``state``, default the worker process's ``_W``): ``sets`` maps a set
    name to its runs (a list or dict of RunFitData)."""
    state = _W if state is None else state
    state.clear()
    state.update(sets=sets, base=base_params, names=names, solver=solver, sims={})


def _simulate_one(
    run_index: int, vector, tag: str = RUNS, state: dict | None = None
) -> np.ndarray | str:
    """Simulate run ``run_index`` of set ``tag`` with free values ``vector``: the signals
    at the run's residual samples (``item.valid`` rows) [SI], or an error message on a
    failure. ``state`` as for :func:`_init_worker`."""
    state = _W if state is None else state
    item = state["sets"][tag][run_index]
    sims = state["sims"]
    key = (tag, run_index)
    try:
        if key not in sims:
            sims[key] = adapter.build_simulator(
                item.meta,
                item.valve_table,
                item.t,
                mode="replay",
                solver=state["solver"],
                params=state["base"],
                names=state["names"],
            )
        out = adapter.run_simulator(sims[key], vector, item.signals)
    except (ModelError, ParameterError) as exc:  # e.g. an operating point the model refuses
        return f"{item.run_id}: {exc}"
    except (ValueError, FloatingPointError, ZeroDivisionError) as exc:
        return f"{item.run_id}: {type(exc).__name__}: {exc}"
    out = np.ascontiguousarray(out[item.valid])  # only the residual samples travel back
    if not np.all(np.isfinite(out)):
        return f"{item.run_id}: non-finite model output"
    return out


def valid_rows(sim: np.ndarray, item: RunFitData) -> np.ndarray:
    """The residual samples of a simulation: as the workers return them (only the valid
    rows), or picked from a full-length one."""
    return sim if sim.shape[0] == int(item.valid.sum()) else sim[item.valid]


def _task(args, state: dict | None = None):
    k, tag, run_index, vector = args
    return k, run_index, _simulate_one(run_index, vector, tag, state)


class EvaluatorPool:
    """One set of worker processes for several sets of runs (the fit's stages).

    Starting a worker costs about 2 s (a Python process, the package, the compiled
    model); a fit that opened a pool per stage paid that three times. Each set keeps
    its own simulators in the workers.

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
        self._args = (self.sets, base_params, list(names), dict(solver or {}))
        # serial: this pool's own state, so that two serial evaluators never share one
        self._state: dict = {}
        if self.workers == 1:
            _init_worker(*self._args, state=self._state)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Shut the worker processes down."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def run(self, tasks):
        """Results ``(k, run_index, simulation)`` of ``tasks`` ``(k, tag, run_index,
        vector)``, in order: on the process pool (started on first use) or serially."""
        if self.workers == 1:
            return (_task(t, self._state) for t in tasks)
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers,
                mp_context=get_context("spawn"),
                initializer=_init_worker,
                initargs=self._args,
            )
        return self._pool.map(_task, tasks, chunksize=1)

    def evaluator(self, tag: str) -> Evaluator:
        """An :class:`Evaluator` of set ``tag`` on these workers (closing it keeps them)."""
        return Evaluator(self.sets[tag], None, self._args[2], None, pool=self, tag=tag)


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
    """

    def __init__(self, items, base_params, names, solver, workers: int = 1, *, pool=None, tag=RUNS):
        self.items = list(items)
        self.names = list(names)
        self.n_sim = 0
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
        return out


class Residuals:
    """Scaled residuals ``weight * (simulated - measured) / scale`` over valid samples.

    ``scale`` starts as the sensor accuracy of each signal and may be raised by the model
    discrepancy (see ``FitConfig.discrepancy``).
    """

    def __init__(self, items, signals, sigma, weight):
        self.items = list(items)
        self.signals = list(signals)
        self.sigma = np.asarray(sigma, dtype=float)
        self.scale = self.sigma.copy()
        self.weight = np.asarray(weight, dtype=float)

    def layout(self, runs=None):
        """``(series, names, run_of_series)`` for the residual vector of ``runs``."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        series, names, run_of = [], [], []
        k = 0
        for j, r in enumerate(runs):
            item = self.items[r]
            nv = int(item.valid.sum())
            for s in self.signals:
                series.append(np.full(nv, k))
                names.append(f"{item.run_id}:{s}")
                run_of.append(j)
                k += 1
        return np.concatenate(series), names, np.array(run_of)

    def vector(self, sims, runs=None) -> np.ndarray:
        """Concatenated residuals (run-major, then signal); raises ModelError on a failure."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        parts = []
        for j, r in enumerate(runs):
            sim = sims[j]
            if isinstance(sim, str):
                raise ModelError(sim)
            item = self.items[r]
            d = (valid_rows(sim, item) - item.measured[item.valid]) * (self.weight / self.scale)
            if item.present is not None:
                d[:, ~item.present] = 0.0
            if item.mask is not None:
                d *= item.mask
            parts.append(d.T.ravel())
        return np.concatenate(parts)

    def gain_column(self, sims, runs, signal: str, gain: float) -> np.ndarray:
        """Exact Jacobian column of a sensor gain g of ``signal`` at the simulated ``sims``.

        The reading is p_amb + (1 + g) (p - p_amb), so d(reading)/dg = (reading - p_amb) /
        (1 + g); scaled and laid out like :meth:`vector` [1/-].
        """
        runs = list(range(len(self.items))) if runs is None else list(runs)
        j = self.signals.index(signal)
        parts = []
        for k, r in enumerate(runs):
            item = self.items[r]
            sim = valid_rows(sims[k], item)
            d = np.zeros_like(sim)
            d[:, j] = (sim[:, j] - float(item.meta.ambient_pressure_pa)) / (1.0 + gain)
            parts.append((d * (self.weight / self.scale)).T.ravel())
        return np.concatenate(parts)

    def rms_by_signal(self, sims, runs=None) -> np.ndarray:
        """RMS of the raw residuals per signal over the given runs [signal units]."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        ss = np.zeros(len(self.signals))
        n = np.zeros(len(self.signals))
        for j, r in enumerate(runs):
            item = self.items[r]
            d = valid_rows(sims[j], item) - item.measured[item.valid]
            w = np.ones_like(d) if item.mask is None else item.mask
            if item.present is not None:
                w = w * item.present
            ss += np.sum(w * d * d, axis=0)
            n += np.sum(w, axis=0)
        return np.sqrt(ss / np.maximum(n, 1))


class RunSubset:
    """An evaluator restricted to some of its runs (a fit that left failed runs out).

    ``simulate(vectors, runs)`` takes positions in ``indices``; entries are as the
    wrapped evaluator's.
    """

    def __init__(self, evaluator, indices):
        self.ev = evaluator
        self.indices = list(indices)
        self.items = [evaluator.items[i] for i in self.indices]

    @property
    def n_sim(self) -> int:
        """Simulations run by the wrapped evaluator."""
        return self.ev.n_sim

    def simulate(self, vectors, runs=None) -> list[list]:
        """As the wrapped evaluator's ``simulate``, with ``runs`` positions in ``indices``."""
        runs = range(len(self.indices)) if runs is None else runs
        return self.ev.simulate(vectors, [self.indices[r] for r in runs])
