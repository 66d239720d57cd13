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

from pipeline.lazy import exports

#: public names -> their modules, imported on first use (pipeline.lazy): the light
#: modules of this package (an eer command's options) load without numpy
_LAZY = {
    "ControllerSettings": "pipeline.model.control",
    "ValveSchedule": "pipeline.model.control",
    "controller_commands": "pipeline.model.control",
    "PARAM_NAMES": "pipeline.model.layout",
    "SIGNAL_NAMES": "pipeline.model.layout",
    "STATE_NAMES": "pipeline.model.layout",
    "Experiment": "pipeline.model.experiment",
    "OperatingPoint": "pipeline.model.operating",
    "NAMED_SETS": "pipeline.model.params",
    "Parameter": "pipeline.model.params",
    "ParameterSet": "pipeline.model.params",
    "SolverOptions": "pipeline.model.options",
    "Result": "pipeline.model.simulator",
    "Simulator": "pipeline.model.simulator",
    "simulate": "pipeline.model.simulator",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = exports(__name__, _LAZY)
