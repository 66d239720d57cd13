"""Simulation model of the EER rig (Yu et al. 2021, Eqs. 1-11), compiled with numba.

Public API
----------
``ParameterSet``
    Values with unit and provenance; ``ParameterSet.named("yu2021-table1")``,
    ``.load(path)``, ``.save(path)``, ``.names``, ``.values()``,
    ``.with_values({...})``, ``.vector(names)``, ``.vary_names``.
``OperatingPoint``
    Settings of a run; ``OperatingPoint.from_meta(run.meta)``.
``ControllerSettings``
    Thresholds of the bench controller (PREDICT mode).
``ValveSchedule``
    ``ValveSchedule.from_table(run.data)``: logged valve events (REPLAY mode).
``controller_commands(run.data, op)``
    The bench controller run on measured signals (reproduces the logged valves).
``Experiment``
    The operating point and how the rig is driven (valves, time grid, supply, cycles,
    controller); ``Simulator.of(experiment, params, solver=...)``.
``SolverOptions``
    The numerical options of a simulation (tolerances, step methods, ...), apart
    from the experiment (operating point, valves, time grid, supply boundary).
``simulate(op, params, *, valves=None, cycles=None, controller=None, t=None, supply=None, solver=None)``
    The run table (columns of docs/contracts.md) as a DataFrame.
``Simulator``
    The fast path for calibration: build once, run many times, no pandas::

        sim = Simulator(op, params, valves=ValveSchedule.from_table(run.data),
                        t=run.data["t"].to_numpy(), names=["A_ae", "f_c"])
        y = sim.run([2e-5, 60.0])          # (n_t, 11) ndarray, SIGNAL_NAMES order
        y = sim.run({"A_ae": 2e-5})        # or a dict; the others keep the base set

    ``sim.param_names`` (order of a vector), ``sim.signal_names``
    (columns of the result), ``sim.t``; ``sim.run_result()`` also gives the
    solver status, step counts and (``record_states=True``) the full state.

The first call in a fresh environment compiles the kernel (about a minute);
the compiled code is cached on disk for later processes, in a folder keyed on the
hash of the model's sources (``pipeline.model.jit_cache``).
Equations, units and deviations from the paper: ``docs/model.md``.
"""

from __future__ import annotations

from pipeline.model.control import ControllerSettings, ValveSchedule, controller_commands
from pipeline.model.experiment import Experiment
from pipeline.model.layout import PARAM_NAMES, SIGNAL_NAMES, STATE_NAMES
from pipeline.model.operating import OperatingPoint
from pipeline.model.options import SolverOptions
from pipeline.model.params import NAMED_SETS, Parameter, ParameterSet
from pipeline.model.simulator import Result, Simulator, simulate

__all__ = [
    "NAMED_SETS",
    "PARAM_NAMES",
    "SIGNAL_NAMES",
    "STATE_NAMES",
    "ControllerSettings",
    "Experiment",
    "OperatingPoint",
    "Parameter",
    "ParameterSet",
    "Result",
    "Simulator",
    "SolverOptions",
    "ValveSchedule",
    "controller_commands",
    "simulate",
]
