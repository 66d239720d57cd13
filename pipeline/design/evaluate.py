"""One design point: predict it exactly as ``eer validate`` does, then treat it as a run.

The point becomes the metadata of a run (``RunMeta``: its settings, the campaign's
ambient conditions, load and geometry), is simulated by
``pipeline.validate.core.simulate_run`` in predict mode (the bench's controller
model, the fitted regulator), and the simulated run table goes through the same
path as a measured one: ``pipeline.cycles.find_cycles``, then ``eer energy``'s
``energy_of_run``. The definitions of the columns are therefore those of
``energy_runs.csv`` (docs/energy.md), and cannot drift from them. The outcomes are
nominal values, so ``energy_of_run`` skips its sensor-uncertainty propagation
(``uncertainty=False``), which changes none of them.
"""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd

from pipeline.constants import RHO_ANR
from pipeline.design.campaign import FACTORS
from pipeline.errors import EERError

#: predicted columns of design.csv, in this order (each gets _lo/_hi), with units
OUTCOMES = {
    "n_cycles": "cycles the bench controller runs [-]",
    "cycles_to_setting": "retractions that exhausted into the tank (energy_runs.csv) [-]",
    "setting_cycle": "cycle in which the tank reached its setting (paper's count) [-]",
    "t_3cycles_s": "start of cycle 1 to the end of cycle 3 [s]",
    "t_cycles_s": "start of cycle 1 to the end of the last cycle [s]",
    "p_t_end_bar": "tank pressure at the end of the last cycle, gauge [bar]",
    "E_rec_J": "recovered energy at the end of the run [J]",
    "E_stored_J": "stored (closed-tank) energy at the end of the run [J]",
    "E_W_J": "supply air energy over the run [J]",
    "efficiency": "E_rec / E_W at the end of the run [-]",
    "air_kg_per_cycle": "supply air mass per cycle [kg]",
    "air_nl_per_cycle": "supply air per cycle, normal litres at ANR (ISO 8778) [NL]",
}
#: taken as they are from ``energy_of_run``'s run row
ENERGY_OUTCOMES = (
    "n_cycles",
    "cycles_to_setting",
    "setting_cycle",
    "t_3cycles_s",
    "p_t_end_bar",
    "E_rec_J",
    "E_stored_J",
    "E_W_J",
    "efficiency",
)


def point_meta(point: dict, base: dict, run_id: str):
    """The ``RunMeta`` of a design point.

    Parameters
    ----------
    point : dict
        ``FACTORS`` values [bar gauge, bar, L, kg].
    base : dict
        ``Campaign.base()``: ambient pressure [Pa abs] and temperature [K],
        geometry [mm], rig name.
    run_id : str
        Name of the point (messages).
    """
    from pipeline.ingest.meta import RunMeta

    return RunMeta(
        run_id=run_id,
        supply_pressure_bar=float(point["supply_pressure_bar"]),
        critical_pressure_bar=float(point["critical_pressure_bar"]),
        tank_volume_l=float(point["tank_volume_l"]),
        load_mass_kg=float(point["load_mass_kg"]),
        ambient_pressure_pa=float(base["ambient_pressure_pa"]),
        ambient_temperature_k=float(base["ambient_temperature_k"]),
        recovery=True,
        date="",
        rig=str(base.get("rig", "")),
        notes="eer design point",
        bore_mm=float(base["bore_mm"]),
        rod_mm=float(base["rod_mm"]),
        stroke_mm=float(base["stroke_mm"]),
    )


def point_id(point: dict) -> str:
    """A readable name of a point, in the campaign's run-id style (``ps6_pb1_vt4_m30``)."""
    return "ps{:g}_pb{:g}_vt{:g}_m{:g}".format(*(float(point[f]) for f in FACTORS))


def outcomes(sim: pd.DataFrame, meta) -> dict[str, float]:
    """The predicted columns of a simulated run table (see :data:`OUTCOMES`).

    Parameters
    ----------
    sim : DataFrame
        A run table (docs/contracts.md; ``t`` [s], ``q_supply`` [kg/s], ...).
    meta : RunMeta
        Its metadata.
    """
    from pipeline.cycles import find_cycles
    from pipeline.energy.formulas import window_integral
    from pipeline.energy.run_tables import energy_of_run
    from pipeline.ingest.run import Run

    cycles = find_cycles(sim)
    run = Run(data=sim, meta=meta, source="eer design")
    row = energy_of_run(run, cycles, uncertainty=False).run
    out = {c: float(row[c]) for c in ENERGY_OUTCOMES}
    n = len(cycles)
    if n:
        t0, t1 = float(cycles["t_start"].to_numpy()[0]), float(cycles["t_end"].to_numpy()[-1])
        mass, _ = window_integral(
            sim["t"].to_numpy(dtype=float), sim["q_supply"].to_numpy(dtype=float), t0, t1
        )
        out["t_cycles_s"] = t1 - t0
        out["air_kg_per_cycle"] = mass / n
        out["air_nl_per_cycle"] = mass / n / RHO_ANR * 1e3
    else:
        out.update(t_cycles_s=np.nan, air_kg_per_cycle=np.nan, air_nl_per_cycle=np.nan)
    return {c: out[c] for c in OUTCOMES}


@functools.lru_cache(maxsize=4)
def _parameter_set(spec: str):
    from pipeline.model import ParameterSet

    return ParameterSet.from_file_or_name(spec)


def predict(meta, params, solver=None, controller=None) -> dict[str, float]:
    """Predict mode of ``eer validate`` at ``meta``'s operating point, then its outcomes.

    Raises
    ------
    EERError
        The model cannot simulate the point (``ModelError``) or a value is invalid.
    """
    from pipeline.ingest.run import Run
    from pipeline.validate.core import simulate_run

    run = Run(data=pd.DataFrame(), meta=meta, source="eer design")
    sim = simulate_run(run, params, "predict", solver, controller)
    return outcomes(sim, meta)


def evaluate_point(task) -> dict:
    """Nominal prediction and the draws' predictions of one point (a ``map_runs`` task).

    ``task`` = ``(point, base, params_spec, draws, solver, controller, draw_solver)``:
    ``point`` a ``FACTORS`` dict, ``draws`` a list of ``{name: value}`` parameter sets,
    simulated with the tolerances ``draw_solver`` (the nominal point with ``solver``). Errors
    become data, never an exception: ``{"status": "failed", "error": ...}`` for the
    nominal point, NaN outcomes and a message for a draw that fails.

    Returns
    -------
    dict
        ``nominal`` (outcomes dict or None), ``status``, ``error``, ``draws``
        (list of outcome dicts, NaN where the draw failed), ``draw_errors``.
    """
    point, base, params_spec, draws, solver, controller, draw_solver = task
    rid = point_id(point)
    out = {"nominal": None, "status": "ok", "error": "", "draws": [], "draw_errors": []}
    try:
        meta = point_meta(point, base, rid)
        params = _parameter_set(str(params_spec))
        out["nominal"] = predict(meta, params, solver, controller)
    except EERError as exc:
        out.update(status="failed", error=f"{rid}: {exc}")
        return out
    nan = dict.fromkeys(OUTCOMES, np.nan)
    for values in draws:
        try:
            out["draws"].append(predict(meta, params.with_values(values), draw_solver, controller))
        except EERError as exc:
            out["draws"].append(nan)
            out["draw_errors"].append(str(exc))
    return out
