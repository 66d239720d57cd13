"""Build-once, run-many front end of the compiled model, and ``simulate``."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.errors import ModelError, ParameterError
from pipeline.model import jit_cache
from pipeline.model.boundary import knotted_supply
from pipeline.model.control import ControllerSettings, ValveSchedule
from pipeline.model.experiment import Experiment
from pipeline.model.kernel_args import Drive, KernelOptions
from pipeline.model.layout import (
    PARAM_NAMES,
    SIGNAL_NAMES,
    STATE_NAMES,
    STATUS_OK,
    STATUS_TEXT,
)
from pipeline.model.operating import OperatingPoint
from pipeline.model.options import SolverOptions
from pipeline.model.params import ParameterSet
from pipeline.model.solver import run_kernel
from pipeline.schema import VALVES

RUN_COLUMNS = ("t", *SIGNAL_NAMES)
_PARAM_INDEX = {n: i for i, n in enumerate(PARAM_NAMES)}


@dataclass
class Result:
    """Raw result of one kernel call.

    Attributes
    ----------
    t : ndarray
        Output times [s].
    signals : ndarray
        (n_t, 11) in ``SIGNAL_NAMES`` order [SI].
    states : ndarray or None
        (n_t, n_state) in ``STATE_NAMES`` order, if recorded.
    status : int
        0 ok, else see layout.STATUS_TEXT.
    stats : ndarray
        Accepted steps, rejected steps, right-hand-side calls (Jacobian columns
        included), implicit steps at the end stops, Jacobians.
    """

    t: np.ndarray
    signals: np.ndarray
    states: np.ndarray | None
    status: int
    stats: np.ndarray

    def frame(self):
        """The run table (docs/contracts.md) as a pandas DataFrame."""
        import pandas as pd

        # from a dict of columns: a third of the time of a frame from the array whose
        # valve columns are then replaced (a design evaluates thousands of these)
        cols = {"t": self.t}
        for j, c in enumerate(SIGNAL_NAMES):
            col = self.signals[:, j]
            cols[c] = col > 0.5 if c in VALVES else col
        return pd.DataFrame(cols)

    def state_frame(self):
        """The full state (incl. temperatures and bookkeeping integrals) as a DataFrame."""
        import pandas as pd

        if self.states is None:
            raise ModelError("states were not recorded (record_states=False)")
        df = pd.DataFrame(self.states, columns=list(STATE_NAMES))
        df.insert(0, "t", self.t)
        return df


class Simulator:
    """The rig model prepared for many evaluations (the calibration fast path).

    An experiment (the operating point and the keywords ``valves``, ``t``, ``cycles``,
    ``controller``, ``supply``; :attr:`experiment`, :meth:`of`), a parameter set and
    the solver options, kept apart.

    Parameters
    ----------
    op : OperatingPoint
        Settings and geometry of the run.
    params : ParameterSet, optional
        Base values (default ``yu2021-table1``); :meth:`run` overrides some.
    valves : ValveSchedule, optional
        Replay these valve events (REPLAY); None runs the bench controller (PREDICT).
    t : array_like, optional
        Output (= controller tick) times [s], increasing. Default: 1 kHz from 0,
        up to the schedule's last event + 0.2 s (REPLAY) or ``max_duration_s``
        (PREDICT, trimmed to where the controlled run ends). A given ``t`` is
        always filled completely (PREDICT: valves off after the run's end), so
        :meth:`run` returns ``len(t)`` rows.
    names : iterable of str, optional
        Parameters a vector passed to :meth:`run` holds, in order (default: all).
    cycles : int, optional
        PREDICT: run exactly this many cycles instead of the bench's stop rules.
    controller : ControllerSettings, optional
        Bench controller thresholds.
    record_states : bool
        Keep the full state at every output time.
    supply : array_like, optional
        REPLAY only: the measured supply pressure p_s on ``t`` [Pa abs]. The
        supply line then follows it instead of the regulator model (the
        measured boundary condition; docs/model.md). NaN samples (logger gaps)
        are filled by linear interpolation.
    solver : SolverOptions or mapping, optional
        The numerical options (:class:`~pipeline.model.options.SolverOptions`;
        a mapping overrides its defaults by name). Default: ``SolverOptions()``.
    """

    def __init__(
        self,
        op: OperatingPoint,
        params: ParameterSet | None = None,
        *,
        valves: ValveSchedule | None = None,
        t=None,
        names: Iterable[str] | None = None,
        cycles: int | None = None,
        controller: ControllerSettings | None = None,
        record_states: bool = False,
        supply=None,
        solver: SolverOptions | Mapping | None = None,
    ):
        self.op = op
        self.experiment = Experiment(
            op, valves=valves, t=t, cycles=cycles, controller=controller, supply=supply
        )
        self.solver = SolverOptions.of(solver)
        self.params = params if params is not None else ParameterSet.named()
        self.controller = controller or ControllerSettings()
        self.valves = valves
        self.param_names = tuple(PARAM_NAMES if names is None else names)
        unknown = [n for n in self.param_names if n not in _PARAM_INDEX]
        if unknown:
            raise ParameterError(
                f"unknown parameter names {unknown}; valid: {', '.join(PARAM_NAMES)}"
            )
        self._index = np.array([_PARAM_INDEX[n] for n in self.param_names], dtype=np.int64)
        self._base = self.params.vector()
        self._g = op.vector()
        self._k = self.controller.vector(op.stroke_m)
        dt = self.controller.tick_s
        self.stop_at_end = t is None and valves is None
        if t is None:
            t_end = (
                valves.t_end + self.controller.tail_s
                if valves is not None
                else self.controller.max_duration_s
            )
            n = round(t_end / dt) + 1
            t = np.arange(n) * dt
        t = kernel_array(t)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise ModelError("simulation times t must be finite and increasing (at least 2)")
        self.t = t
        self.mode = 0 if valves is None else 1
        if valves is not None:
            self._st, self._sv = kernel_array(valves.t), kernel_array(valves.states)
        else:
            self._st, self._sv = np.zeros(0), np.zeros((0, 3))
        self._ps = supply_boundary(supply, t) if supply is not None else np.zeros(0)
        if self._ps.size and valves is None:
            raise ModelError("a measured supply pressure can only be replayed with valve events")
        self._knot = np.zeros(0, dtype=np.int64)
        if self._ps.size and self.solver.supply_spacing > 1:
            self._ps, self._knot = knotted_supply(t, self._ps, self.solver.supply_spacing)
        self.cycles = int(cycles or 0)
        self.record_states = bool(record_states)
        self.signal_names = SIGNAL_NAMES

    @classmethod
    def for_run(
        cls,
        meta,
        table,
        mode: str,
        *,
        solver: SolverOptions | Mapping | None = None,
        controller: ControllerSettings | Mapping[str, float] | None = None,
        params: ParameterSet | None = None,
        names: Iterable[str] | None = None,
        t=None,
    ) -> Simulator:
        """The simulator of one recorded run in ``mode``, built once.

        Parameters
        ----------
        meta, table, mode
            The run's metadata, its run table (REPLAY: the logged valve events and, with
            a ``p_s`` column, the supply boundary; PREDICT: may be None) and
            ``"replay"`` or ``"predict"``, as :meth:`Experiment.for_run` takes them.
        solver : SolverOptions or mapping, optional
            The numerical options, or overrides of the defaults by name (a
            configuration's ``solver:`` section; default ``SolverOptions()``).
        controller : ControllerSettings or mapping, optional
            PREDICT: controller thresholds or overrides by name (:meth:`Experiment.for_run`).
        params : ParameterSet, optional
            Base set (default ``yu2021-table1``): the values of everything not in
            ``names``.
        names : iterable of str, optional
            Parameters a vector given to :meth:`run` holds, in order (default: all).
        t : array_like, optional
            Output times [s]. Default: REPLAY the table's ``t`` column, PREDICT
            1 kHz up to where the controlled run ends.

        Returns
        -------
        Simulator

        Raises
        ------
        ModelError
            Unknown ``mode``, a table without the valve columns, bad times.
        ParameterError
            An unknown controller setting or parameter name.
        """
        experiment = Experiment.for_run(meta, table, mode, controller=controller, t=t)
        return cls.of(experiment, params, names=names, solver=solver)

    @classmethod
    def of(
        cls,
        experiment: Experiment,
        params: ParameterSet | None = None,
        *,
        names: Iterable[str] | None = None,
        record_states: bool = False,
        solver: SolverOptions | Mapping | None = None,
    ) -> Simulator:
        """The simulator of ``experiment`` with the base set ``params`` and the options
        ``solver`` (the keyword form of :class:`Simulator` otherwise; the same
        simulator)."""
        return cls(
            experiment.op,
            params,
            valves=experiment.valves,
            t=experiment.t,
            names=names,
            cycles=experiment.cycles,
            controller=experiment.controller,
            record_states=record_states,
            supply=experiment.supply,
            solver=solver,
        )

    def parameter_vector(self, values=None) -> np.ndarray:
        """The kernel's full parameter vector with ``values`` applied (vector or dict)."""
        p = self._base.copy()
        if values is None:
            return p
        if isinstance(values, Mapping):
            for n, v in values.items():
                if n not in _PARAM_INDEX:
                    raise ParameterError(f"unknown parameter {n!r}")
                p[_PARAM_INDEX[n]] = float(v)
            return p
        vec = np.asarray(values, dtype=np.float64)
        if vec.shape != (len(self.param_names),):
            raise ParameterError(
                f"parameter vector of length {vec.size}, expected {len(self.param_names)} ({self.param_names})"
            )
        p[self._index] = vec
        return p

    def run_result(self, values=None) -> Result:
        """Run once and return a :class:`Result` (signals, optional states, status)."""
        p = self.parameter_vector(values)
        jit_cache.announce_compile()
        drive = Drive(
            tk=self.t,
            mode=self.mode,
            sched_t=self._st,
            sched_v=self._sv,
            n_cycles=self.cycles,
            ps_in=self._ps,
            ps_knot=self._knot,
        )
        so = self.solver
        opts = KernelOptions(
            rtol=so.rtol,
            atol=so.atol,
            h0=so.h0,
            record_states=self.record_states,
            stop_at_end=self.stop_at_end,
            span_ticks=so.span_ticks,
            settle_line=so.settle_line,
            order3=so.explicit == "bs23",
            implicit_at_rest=so.at_rest == "rosenbrock-w",
        )
        out, states, n_used, status, stats = run_kernel(p, self._g, self._k, drive, opts)
        jit_cache.mark_warm()
        return Result(
            self.t[:n_used], out, states if self.record_states else None, int(status), stats
        )

    def run(self, values=None, signals: Iterable[str] | None = None) -> np.ndarray:
        """Run once; returns the (n_t, n_signals) signal array [SI].

        ``values`` is a vector in ``param_names`` order or a ``{name: value}``
        dict; unlisted parameters keep the base set's values. ``signals``
        names the columns, in order (default: all 11, ``signal_names``). On a
        solver failure the rows from the failure on are NaN (REPLAY keeps the
        shape).
        """
        res = self.run_result(values)
        out = res.signals
        if not self.stop_at_end and res.signals.shape[0] < self.t.size:
            out = np.full((self.t.size, len(SIGNAL_NAMES)), np.nan)
            out[: res.signals.shape[0]] = res.signals
            out[res.signals.shape[0] - 1 :] = np.nan
        if signals is None:
            return out
        return out[:, signal_columns(signals)]

    def frame(self, values=None):
        """Run once and return the run table (docs/contracts.md) as a DataFrame.

        Raises
        ------
        ModelError
            The solver stalled, or a predicted run did not end within
            ``controller.max_duration_s``.
        """
        res = self.run_result(values)
        if res.status != STATUS_OK:
            raise ModelError(
                f"simulation of {self.op} with {self.params.name!r} failed at "
                f"t = {res.t[-1]:.3f} s: {STATUS_TEXT[res.status]}"
            )
        return res.frame()


def signal_columns(signals: Iterable[str]) -> list[int]:
    """Column indices of ``signals`` in a simulator's output (``SIGNAL_NAMES`` order)."""
    cols = list(SIGNAL_NAMES)
    try:
        return [cols.index(s) for s in signals]
    except ValueError:
        bad = [s for s in signals if s not in cols]
        raise ModelError(f"unknown signals {bad}; valid: {', '.join(cols)}") from None


def supply_boundary(supply, t) -> np.ndarray:
    """A measured supply pressure as the kernel's boundary input [Pa abs].

    Parameters
    ----------
    supply : array_like
        p_s on the output times ``t`` [Pa abs]; NaN where the logger has a gap.
    t : ndarray
        Output times [s].

    Returns
    -------
    ndarray
        Contiguous float64, gaps filled by linear interpolation in time.

    Raises
    ------
    ModelError
        Wrong length, or fewer than two finite samples.
    """
    ps = np.asarray(supply, dtype=np.float64)
    if ps.shape != t.shape:
        raise ModelError(f"supply pressure of {ps.size} samples for {t.size} output times")
    ok = np.isfinite(ps)
    if ok.sum() < 2:
        raise ModelError("the measured supply pressure has fewer than two finite samples")
    if not ok.all():
        ps = np.interp(t, t[ok], ps[ok])
    return kernel_array(ps)


def kernel_array(a) -> np.ndarray:
    """``a`` as the kernel takes its arrays: float64, C-contiguous and writable.

    numba compiles one specialisation of the kernel per combination of array types,
    and a read-only array (a pandas column's ``to_numpy``, an array unpickled in a
    worker) is another type: three or four compiles on a fresh machine where one
    does. Copies only when ``a`` is not already such an array.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def simulate(
    op: OperatingPoint,
    params: ParameterSet | None = None,
    *,
    valves: ValveSchedule | None = None,
    cycles: int | None = None,
    controller: ControllerSettings | None = None,
    t=None,
    supply=None,
    solver: SolverOptions | Mapping | None = None,
):
    """Simulate one run of the rig; returns the run table (docs/contracts.md).

    Parameters
    ----------
    op : OperatingPoint
        Settings and geometry.
    params : ParameterSet, optional
        Default ``yu2021-table1``.
    valves : ValveSchedule, optional
        Replay logged valve events; None lets the bench controller run.
    cycles : int, optional
        Predict exactly this many cycles (default: the bench's stop rules).
    controller : ControllerSettings, optional
        Bench controller thresholds.
    t : array_like, optional
        Output times [s] (default 1 kHz).
    supply : array_like, optional
        REPLAY: measured p_s on ``t`` [Pa abs] as the supply boundary (see
        :class:`Simulator`).
    solver : SolverOptions or mapping, optional
        The numerical options (default ``SolverOptions()``).

    Returns
    -------
    pandas.DataFrame
        Columns t, p_a, p_b, p_t, p_s [Pa abs], x [m], force [N],
        q_supply, q_tank [kg/s], val1, val2, val3 [bool].

    Raises
    ------
    ModelError
        The solver stalled, or a predicted run did not end within
        ``controller.max_duration_s``.
    """
    sim = Simulator(
        op,
        params,
        valves=valves,
        t=t,
        cycles=cycles,
        controller=controller,
        supply=supply,
        solver=solver,
    )
    return sim.frame()
