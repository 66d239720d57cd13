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


def energy_of_run(
    run, cycles: pd.DataFrame | None = None, *, uncertainty: bool = True
) -> RunEnergy:
    """Energy and efficiency of one run, per cycle (cumulative) and in total.

    Parameters
    ----------
    run : pipeline.ingest.Run
        ``run.data`` the run table, ``run.meta`` its metadata.
    cycles : DataFrame, optional
        ``pipeline.cycles.find_cycles(run.data)``; computed when not given.
    uncertainty : bool
        Propagate the sensor uncertainties (``pipeline.energy.uncertainty``),
        the default and what ``eer energy`` writes. ``False`` skips the
        propagation, the costliest part, for callers that need the nominal
        values only (``eer design``): every column it produces is then NaN,
        i.e. the ``*_u`` columns, ``efficiency_u_main``, ``E_eq12_J``,
        ``efficiency_stored`` and ``efficiency_eq12``. All other columns are
        the same either way.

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
    bal = run_balance(
        run.data, cycles, p_amb=p_amb, t_amb=t_amb, v_t=v_t, sensitivities=uncertainty
    )
    n = len(bal.found)
    # columns as arrays: the cycles' own, then the balance's (bal.cycles, a table, is not needed)
    a = {k: bal.found[k].array for k in ("t_start", "t_end", "extend_s", "retract_s", "exhaust")}
    a.update(bal.columns)
    p_t_end_bar = (a["p_t_end"] - p_amb) / PA_PER_BAR
    if uncertainty:
        unc = propagate(bal, noise_sigmas(run.data), p_amb=p_amb, t_amb=t_amb, v_t=v_t)
        u = {k: unc[k] for k in unc.columns}
        std = {k: u[k].map(std_dev).array for k in ("E_rec", "E_stored", "E_W", "efficiency")}
        e_eq12 = u["E_eq12"].map(_nominal).array
    else:
        std = dict.fromkeys(("E_rec", "E_stored", "E_W", "efficiency"), np.full(n, np.nan))
        e_eq12 = np.full(n, np.nan)
    values = {
        "run_id": m.run_id,
        "cycle": bal.found["cycle"].to_numpy().astype(int),
        "t_start_s": a["t_start"],
        "t_end_s": a["t_end"],
        "extend_s": a["extend_s"],
        "retract_s": a["retract_s"],
        "exhaust": a["exhaust"],
        "p_t_end_bar": p_t_end_bar,
        "E_rec_J": a["E_rec_J"],
        "E_stored_J": a["E_stored_J"],
        "E_W_J": a["E_W_J"],
        "efficiency": a["efficiency"],
        "E_rec_J_u": std["E_rec"],
        "E_stored_J_u": std["E_stored"],
        "E_W_J_u": std["E_W"],
        "efficiency_u": std["efficiency"],
        "dE_W_J": a["dE_W_J"],
        "E_W_missing_s": a["E_W_missing_s"],
        "E_eq12_J": e_eq12,
    }
    # in CYCLE_COLUMNS order (a frame from a dict is much faster to build without columns=)
    rows = pd.DataFrame({k: values[k] for k in CYCLE_COLUMNS})
    row = {k: getattr(m, k) for k in _META_COLUMNS}
    row.update(run_id=m.run_id, n_cycles=n, status=RUN_OK, message="; ".join(bal.notes))
    row["t_3cycles_s"] = float(a["t_end"][2] - a["t_start"][0]) if n >= 3 else float("nan")
    row["cycles_to_setting"] = int((np.asarray(a["exhaust"]) == "tank").sum())
    row["setting_cycle"] = setting_cycle(run.data, bal.found)
    row["p_t0_bar"] = (bal.p_t0 - p_amb) / PA_PER_BAR
    row["E_W_missing_s"] = float(np.nansum(a["E_W_missing_s"])) if n else float("nan")
    row["E_W_gap_J"] = float(np.nansum(a["E_W_gap_J"])) if n else float("nan")
    if n:
        row["p_t_end_bar"] = float(p_t_end_bar[-1])
        for col, key in (
            ("E_rec_J", "E_rec"),
            ("E_stored_J", "E_stored"),
            ("E_W_J", "E_W"),
            ("efficiency", "efficiency"),
        ):
            row[col], row[f"{col}_u"] = float(a[col][-1]), float(std[key][-1])
        if uncertainty:
            ulast = {k: v.iloc[-1] for k, v in u.items()}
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
        m_pv = (a["p_t_end"][-1] - bal.p_t0) * v_t / (R_AIR * t_amb)
        row["tank_mass_ratio"] = float(a["m_tank_kg"][-1] / m_pv) if m_pv > 0 else np.nan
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
