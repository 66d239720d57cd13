"""One run's rows of ``energy_cycles.csv`` and ``energy_runs.csv`` (pure: Run in, rows out)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline.bench_units import PA_PER_BAR
from pipeline.constants import R_AIR
from pipeline.energy.balance import run_balance, setting_cycle
from pipeline.energy.uncertainty import dominant_source, noise_sigmas, propagate, std_dev
from pipeline.schema import RUN_FAILED, RUN_OK

#: energy_cycles.csv: the issue's columns, then ours
CYCLE_COLUMNS = (
    "run_id",
    "cycle",
    "t_start_s",
    "t_end_s",
    "extend_s",
    "retract_s",
    "exhaust",
    "p_t_end_bar",
    "E_rec_J",
    "E_stored_J",
    "E_W_J",
    "efficiency",
    "E_rec_J_u",
    "E_stored_J_u",
    "E_W_J_u",
    "efficiency_u",
    "dE_W_J",
    "E_W_missing_s",
    "E_eq12_J",
)

#: energy_runs.csv: the issue's columns, then ours
RUN_COLUMNS = (
    "run_id",
    "supply_pressure_bar",
    "critical_pressure_bar",
    "tank_volume_l",
    "load_mass_kg",
    "recovery",
    "n_cycles",
    "t_3cycles_s",
    "cycles_to_setting",
    "p_t_end_bar",
    "E_rec_J",
    "E_stored_J",
    "E_W_J",
    "efficiency",
    "E_rec_J_u",
    "E_stored_J_u",
    "E_W_J_u",
    "efficiency_u",
    "setting_cycle",
    "p_t0_bar",
    "efficiency_stored",
    "efficiency_stored_u",
    "efficiency_u_main",
    "E_eq12_J",
    "E_eq12_J_u",
    "efficiency_eq12",
    "efficiency_eq12_u",
    "tank_mass_ratio",
    "E_W_missing_s",
    "E_W_gap_J",
    "status",
    "message",
)

_META_COLUMNS = RUN_COLUMNS[1:6]


@dataclass
class RunEnergy:
    """The energy rows of one run and what was wrong with it."""

    cycles: pd.DataFrame
    run: dict
    notes: list[str] = field(default_factory=list)


def energy_of_run(run, cycles: pd.DataFrame | None = None) -> RunEnergy:
    """Energy and efficiency of one run, per cycle (cumulative) and in total.

    Parameters
    ----------
    run : pipeline.ingest.Run
        ``run.data`` the run table, ``run.meta`` its metadata.
    cycles : DataFrame, optional
        ``pipeline.cycles.find_cycles(run.data)``; computed when not given.

    Returns
    -------
    RunEnergy
        ``cycles`` with :data:`CYCLE_COLUMNS`, ``run`` a dict with
        :data:`RUN_COLUMNS`, ``notes`` the defects found (for stderr).
    """
    if cycles is None:
        from pipeline.cycles import find_cycles

        cycles = find_cycles(run.data)
    m = run.meta
    p_amb = float(m.ambient_pressure_pa)
    t_amb = float(m.ambient_temperature_k)
    v_t = float(m.tank_volume_m3)
    bal = run_balance(run.data, cycles, p_amb=p_amb, t_amb=t_amb, v_t=v_t)
    unc = propagate(bal, noise_sigmas(run.data), p_amb=p_amb, t_amb=t_amb, v_t=v_t)
    c = bal.cycles
    rows = pd.DataFrame(
        {
            "run_id": m.run_id,
            "cycle": c["cycle"].astype(int),
            "t_start_s": c["t_start"],
            "t_end_s": c["t_end"],
            "extend_s": c["extend_s"],
            "retract_s": c["retract_s"],
            "exhaust": c["exhaust"],
            "p_t_end_bar": (c["p_t_end"] - p_amb) / PA_PER_BAR,
            "E_rec_J": c["E_rec_J"],
            "E_stored_J": c["E_stored_J"],
            "E_W_J": c["E_W_J"],
            "efficiency": c["efficiency"],
            "E_rec_J_u": unc["E_rec"].map(std_dev),
            "E_stored_J_u": unc["E_stored"].map(std_dev),
            "E_W_J_u": unc["E_W"].map(std_dev),
            "efficiency_u": unc["efficiency"].map(std_dev),
            "dE_W_J": c["dE_W_J"],
            "E_W_missing_s": c["E_W_missing_s"],
            "E_eq12_J": unc["E_eq12"].map(_nominal),
        },
        columns=list(CYCLE_COLUMNS),
    )
    row = {k: getattr(m, k) for k in _META_COLUMNS}
    row.update(run_id=m.run_id, n_cycles=len(c), status=RUN_OK, message="; ".join(bal.notes))
    row["t_3cycles_s"] = (
        float(c["t_end"].iloc[2] - c["t_start"].iloc[0]) if len(c) >= 3 else float("nan")
    )
    row["cycles_to_setting"] = int((c["exhaust"] == "tank").sum())
    row["setting_cycle"] = setting_cycle(run.data, c)
    row["p_t0_bar"] = (bal.p_t0 - p_amb) / PA_PER_BAR
    row["E_W_missing_s"] = float(c["E_W_missing_s"].sum()) if len(c) else float("nan")
    row["E_W_gap_J"] = float(c["E_W_gap_J"].sum()) if len(c) else float("nan")
    if len(c):
        last, ulast = rows.iloc[-1], unc.iloc[-1]
        row["p_t_end_bar"] = float(last["p_t_end_bar"])
        for col in ("E_rec_J", "E_stored_J", "E_W_J", "efficiency"):
            row[col], row[f"{col}_u"] = float(last[col]), float(last[f"{col}_u"])
        eta_s = _ratio(ulast["E_stored"], ulast["E_W"])
        row["efficiency_stored"] = _nominal(eta_s)
        row["efficiency_stored_u"] = std_dev(eta_s)
        row["efficiency_u_main"] = dominant_source(ulast["efficiency"])
        row["E_eq12_J"] = _nominal(ulast["E_eq12"])
        row["E_eq12_J_u"] = std_dev(ulast["E_eq12"])
        eta_12 = _ratio(ulast["E_eq12"], ulast["E_W"])
        row["efficiency_eq12"] = _nominal(eta_12)
        row["efficiency_eq12_u"] = std_dev(eta_12)
        # flow meter's mass into the tank / the mass its pressure rise implies at T_amb
        m_pv = (c["p_t_end"].iloc[-1] - bal.p_t0) * v_t / (R_AIR * t_amb)
        row["tank_mass_ratio"] = float(c["m_tank_kg"].iloc[-1] / m_pv) if m_pv > 0 else np.nan
    return RunEnergy(rows, _complete(row), list(bal.notes))


def failed_run_row(meta: dict, message: str) -> dict:
    """A run that could not be used: its known metadata, NaN energies, the reason."""
    row = {k: meta.get(k, np.nan) for k in ("run_id", *_META_COLUMNS)}
    row.update(status=RUN_FAILED, message=message)
    return _complete(row)


def _complete(row: dict) -> dict:
    return {k: row.get(k, np.nan) for k in RUN_COLUMNS}


def _ratio(a, b):
    if _isnan(a) or _isnan(b) or b.nominal_value <= 0:
        return float("nan")
    return a / b


def _nominal(v) -> float:
    return float("nan") if _isnan(v) else float(v.nominal_value)


def _isnan(v) -> bool:
    return isinstance(v, float) and math.isnan(v)
