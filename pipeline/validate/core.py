"""Validation of a parameter set on a campaign: simulate every run in both modes, score it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.cycles import find_cycles
from pipeline.errors import EERError
from pipeline.schema import RUN_FAILED, RUN_OK
from pipeline.validate.metrics import run_metrics

#: metrics.csv columns, in this order (frozen contract); extra columns follow
COLUMNS = (
    "run_id",
    "mode",
    "split",
    "nrmse_x",
    "nrmse_p_a",
    "nrmse_p_b",
    "nrmse_p_t",
    "nrmse_cyc_x",
    "nrmse_cyc_p_a",
    "nrmse_cyc_p_b",
    "nrmse_cyc_p_t",
    "t_3cycles_err_pct",
    "cycles_to_setting_sim",
    "cycles_to_setting_exp",
    "p_t_end_err_bar",
    "efficiency_exp",
    "efficiency_sim",
)
EXTRA = (
    "t_3cycles_exp_s",
    "t_3cycles_sim_s",
    "n_cycles_exp",
    "n_cycles_sim",
    "supply_pressure_bar",
    "critical_pressure_bar",
    "tank_volume_l",
    "status",
    "error",
)


def run_efficiency(data: pd.DataFrame, cycles: pd.DataFrame, meta) -> float:
    """Efficiency E_rec / E_W at the end of the run [-] (``pipeline.energy``'s balance)."""
    from pipeline.energy.balance import run_balance

    bal = run_balance(
        data,
        cycles,
        p_amb=float(meta.ambient_pressure_pa),
        t_amb=float(meta.ambient_temperature_k),
        v_t=float(meta.tank_volume_m3),
    )
    if bal.cycles.empty:
        return np.nan
    return float(bal.cycles["efficiency"].iloc[-1])


def simulate_run(
    run, params, mode: str, solver=None, controller=None, supply: str = "measured"
) -> pd.DataFrame:
    """Simulate ``run``'s operating point in ``mode``.

    Replay: its logged valve events, and with ``supply="measured"`` its logged supply
    pressure as the supply line's boundary. Predict: the model's controller and
    supply line from the operating point alone.
    """
    from pipeline.model import Simulator

    cols = ["t", "val1", "val2", "val3"] + (["p_s"] if supply == "measured" else [])
    valves = run.data[cols] if mode == "replay" else None
    sim = Simulator.for_run(
        run.meta, valves, mode, solver=solver, controller=controller, params=params
    )
    return sim.frame()


def store_trace(sim: pd.DataFrame, path: Path) -> None:
    """Write a simulated run table to ``path`` (Parquet, zstd) atomically."""
    from pipeline.atomic import atomic_path

    # float32 keeps 7 digits (0.1 Pa at 7 bar, 0.02 um at 0.2 m): ample for plots, half the size
    sim = sim.astype({c: "float32" for c in sim.columns if c != "t" and sim[c].dtype == float})
    with atomic_path(path) as tmp:
        sim.to_parquet(tmp, compression="zstd", index=False)


def validate_run(task) -> list[dict]:
    """Metrics rows of one run (a picklable task for ``pipeline.parallel.map_runs``).

    ``task`` = ``(run, params_spec, split, modes, solver, controller[, sim_dir[, supply]])``; errors
    become a row with ``status = 'failed'`` and the message, never an exception. With a
    ``sim_dir`` the simulated run table of each mode is stored as
    ``<sim_dir>/<run_id>.<mode>.parquet`` (run-table columns, SI), so the report draws
    the very traces the metrics were scored on without simulating again.
    """
    run, params_spec, split, modes, solver, controller, *rest = task
    sim_dir = rest[0] if rest else None
    supply = rest[1] if len(rest) > 1 else "measured"
    meta = run.meta
    base = {
        "run_id": meta.run_id,
        "split": split,
        "supply_pressure_bar": float(meta.supply_pressure_bar),
        "critical_pressure_bar": float(meta.critical_pressure_bar),
        "tank_volume_l": float(meta.tank_volume_l),
    }
    try:
        from pipeline.model import ParameterSet

        params = ParameterSet.from_file_or_name(params_spec)
        cyc_exp = find_cycles(run.data)
        eff_exp = run_efficiency(run.data, cyc_exp, meta)
    except EERError as exc:
        return [{**base, "mode": m, "status": RUN_FAILED, "error": str(exc)} for m in modes]
    rows = []
    for mode in modes:
        row = {**base, "mode": mode}
        try:
            sim = simulate_run(run, params, mode, solver, controller, supply)
            if sim_dir:
                store_trace(sim, Path(sim_dir) / f"{meta.run_id}.{mode}.parquet")
            cyc_sim = find_cycles(sim)
            row.update(run_metrics(run.data, sim, cyc_exp, cyc_sim))
            row["efficiency_exp"] = eff_exp
            row["efficiency_sim"] = run_efficiency(sim, cyc_sim, meta)
            row["status"] = RUN_OK
            row["error"] = ""
        except EERError as exc:
            row.update(status=RUN_FAILED, error=f"{meta.run_id}: {exc}")
        rows.append(row)
    return rows


def metrics_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows to the metrics.csv table: contract columns first, then the extras."""
    frame = pd.DataFrame(rows)
    for c in (*COLUMNS, *EXTRA):
        if c not in frame:
            frame[c] = np.nan
    cols = [*COLUMNS, *EXTRA]
    frame = frame[cols + [c for c in frame.columns if c not in cols]]
    return frame.sort_values(["mode", "split", "run_id"], kind="stable").reset_index(drop=True)


SUMMARY_METRICS = (*COLUMNS[3:11], "t_3cycles_err_pct", "p_t_end_err_bar")


def summary(frame: pd.DataFrame) -> dict:
    """Mean, median and max per metric, per mode and split; cycle-count hit rate.

    Structure: ``{mode: {split: {metric: {mean, median, max}, cycles_right, n_runs}}}``
    (absolute values for the signed metrics' mean/median/max).
    """
    out: dict = {}
    for (mode, split), g in frame.groupby(["mode", "split"], sort=True):
        d: dict = {"n_runs": len(g), "n_failed": int((g["status"] != RUN_OK).sum())}
        for m in SUMMARY_METRICS:
            v = pd.to_numeric(g[m], errors="coerce")
            if m in ("t_3cycles_err_pct", "p_t_end_err_bar"):
                v = v.abs()
            v = v.dropna()
            d[m] = {
                "mean": float(v.mean()) if len(v) else None,
                "median": float(v.median()) if len(v) else None,
                "max": float(v.max()) if len(v) else None,
            }
        sim = pd.to_numeric(g["cycles_to_setting_sim"], errors="coerce")
        exp = pd.to_numeric(g["cycles_to_setting_exp"], errors="coerce")
        right = (sim == exp) | (sim.isna() & exp.isna())
        d["cycles_right"] = int(right.sum())
        out.setdefault(str(mode), {})[str(split)] = d
    return out
