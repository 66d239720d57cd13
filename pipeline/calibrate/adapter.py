"""Thin adapter between calibration/validation and the model (``pipeline.model``).

Everything the fit needs from the model goes through these few functions, so a
change of the model's API is fixed in one place.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: signals the fit and the validation compare, in run-table column names
SIGNALS = ("x", "p_a", "p_b", "p_t", "p_s", "force")


def load_parameter_set(spec: str):
    """Return a model ``ParameterSet`` from a named set or a JSON/YAML file path."""
    from pathlib import Path

    from pipeline.model import ParameterSet

    if Path(spec).suffix.lower() in (".json", ".yaml", ".yml") or Path(spec).exists():
        return ParameterSet.load(spec)
    return ParameterSet.named(spec)


def parameter_names(pset) -> list[str]:
    """Names of every parameter of a set."""
    return list(pset.names)


def parameter_values(pset) -> dict[str, float]:
    """Values of every parameter of a set [their units]."""
    return dict(pset.values())


def with_values(pset, values: dict[str, float]):
    """A copy of ``pset`` with ``values`` replaced."""
    return pset.with_values(values)


def parameter_set_dict(pset) -> dict[str, Any]:
    """The set as the JSON structure of docs/contracts.md (``schema``, ``name``, ``parameters``)."""
    if hasattr(pset, "to_dict"):
        return pset.to_dict()
    import json
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "set.json"
        pset.save(path)
        return json.loads(path.read_text("utf-8"))


def build_simulator(
    meta,
    valve_table,
    t: np.ndarray,
    mode: str = "replay",
    solver=None,
    controller=None,
    params=None,
    names=None,
):
    """Build the model's compiled simulator for one run, once.

    Parameters
    ----------
    meta : RunMeta
        The run's metadata (operating point).
    valve_table : DataFrame or None
        Columns ``t, val1, val2, val3`` of the measured run (replay mode); with a
        ``p_s`` column [Pa abs] the measured supply pressure drives the supply line
        (``t`` must then be the table's own time base).
    t : ndarray
        Output times [s].
    mode : str
        ``replay`` (logged valve events) or ``predict`` (the model's controller).
    solver : dict or None
        Solver tolerances (``rtol``, ``atol``) passed to the model.
    controller : dict or None
        Controller threshold overrides (predict mode).
    params : ParameterSet or None
        Base set (values of everything not in ``names``).
    names : list of str or None
        Parameters a vector given to ``run_simulator`` holds, in order.
    """
    from pipeline import model

    op = model.OperatingPoint.from_meta(meta)
    kwargs: dict[str, Any] = dict(solver or {})
    kwargs.update(mode_inputs(mode, valve_table, controller))
    return model.Simulator(op, params, t=np.asarray(t, dtype=float), names=names, **kwargs)


def mode_inputs(mode: str, valve_table=None, controller=None) -> dict[str, Any]:
    """Model inputs of a mode: replay gets the logged valve events (and, with a ``p_s``
    column [Pa abs], the logged supply pressure as boundary); predict the controller."""
    from pipeline import model

    if mode == "replay":
        out: dict[str, Any] = {"valves": model.ValveSchedule.from_table(valve_table)}
        if "p_s" in valve_table.columns:
            out["supply"] = valve_table["p_s"].to_numpy(dtype=float)
        return out
    return {"controller": model.ControllerSettings(**controller)} if controller else {}


def run_simulator(sim, vector, signals=SIGNALS) -> np.ndarray:
    """Run a built simulator with free values ``vector``; (n_t, len(signals)) [SI].

    Failures give non-finite rows (the model's replay contract) or raise ``ModelError``.
    """
    out = np.asarray(sim.run(np.asarray(vector, dtype=float)), dtype=float)
    cols = list(sim.signal_names)
    return out[:, [cols.index(s) for s in signals]]


def simulate_table(meta, params, valve_table=None, mode="replay", controller=None, **kwargs):
    """Full run table of a simulation (run-table columns), for validation."""
    from pipeline import model

    op = model.OperatingPoint.from_meta(meta)
    kwargs.update(mode_inputs(mode, valve_table, controller))
    return model.simulate(op, params, **kwargs)
