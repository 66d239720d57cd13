"""Deprecated: the model's own API replaces this adapter (issue 17).

Use :meth:`pipeline.model.Simulator.for_run` (build), ``Simulator.run(vector,
signals)`` (run), ``Simulator.frame()`` (run table) and
:meth:`pipeline.model.ParameterSet.from_file_or_name`, ``.names``, ``.values()``,
``.with_values()``, ``.to_dict()``. These thin wrappers call exactly those, so
their results are unchanged; the module goes once its last callers have moved.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: signals the fit and the validation compare, in run-table column names
SIGNALS = ("x", "p_a", "p_b", "p_t", "p_s", "force")


def load_parameter_set(spec: str):
    """Deprecated: ``ParameterSet.from_file_or_name(spec)``."""
    from pipeline.model import ParameterSet

    return ParameterSet.from_file_or_name(spec)


def parameter_names(pset) -> list[str]:
    """Deprecated: ``list(pset.names)``."""
    return list(pset.names)


def parameter_values(pset) -> dict[str, float]:
    """Deprecated: ``pset.values()``."""
    return dict(pset.values())


def with_values(pset, values: dict[str, float]):
    """Deprecated: ``pset.with_values(values)``."""
    return pset.with_values(values)


def parameter_set_dict(pset) -> dict[str, Any]:
    """Deprecated: ``pset.to_dict()``."""
    return pset.to_dict()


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
    """Deprecated: ``Simulator.for_run(meta, valve_table, mode, t=t, ...)``."""
    from pipeline.model import Simulator

    return Simulator.for_run(
        meta,
        valve_table,
        mode,
        solver=solver,
        controller=controller,
        params=params,
        names=names,
        t=t,
    )


def run_simulator(sim, vector, signals=SIGNALS) -> np.ndarray:
    """Deprecated: ``sim.run(vector, signals)``."""
    return sim.run(np.asarray(vector, dtype=float), signals)


def simulate_table(meta, params, valve_table=None, mode="replay", controller=None, **kwargs):
    """Deprecated: ``Simulator.for_run(meta, valve_table, mode, ...).frame()``.

    ``kwargs``: solver tolerances (``rtol``, ``atol``) and ``t``.
    """
    from pipeline.model import Simulator

    t = kwargs.pop("t", None)
    return Simulator.for_run(
        meta, valve_table, mode, solver=kwargs, controller=controller, params=params, t=t
    ).frame()
