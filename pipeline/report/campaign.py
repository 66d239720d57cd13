"""The campaign behind a report: operating points, run metadata, fit/holdout split.

Small helpers the report's sections share; they read the tables of
:class:`~pipeline.report.inputs.ReportInputs` and never fail on a missing one.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from pipeline.fit_record import fit_record
from pipeline.formatting import MISSING, is_missing, is_number
from pipeline.report.inputs import ReportInputs
from pipeline.report.traces import read_run_meta
from pipeline.schema import CAMPAIGN_FACTORS as FACTORS


def anchor(run_id: str) -> str:
    """HTML id of a run's section (letters, digits, ``_`` and ``-`` only)."""
    return "run-" + re.sub(r"[^A-Za-z0-9_-]", "-", run_id)


def records(frame: pd.DataFrame | None, run_id: str) -> list[dict]:
    """The rows of ``frame`` (a per-run table, or None) for ``run_id``, as dicts."""
    if frame is None:
        return []
    return frame[frame["run_id"] == run_id].to_dict("records")


def truthy(value) -> bool:
    """A CSV/JSON boolean (``True``, ``"true"``, ``1``, ...) as bool; missing is False."""
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    return bool(value) if not is_missing(value) else False


def operating_points(inputs: ReportInputs, metas: dict[str, dict]) -> pd.DataFrame:
    """Return ``run_id`` with the factorial's factors and ``recovery``, one row per run.

    From ``runs.csv``, else ``energy_runs.csv``, else the run files' metadata.
    """
    cols = [*FACTORS, "load_mass_kg", "recovery"]
    rows = []
    for run_id in inputs.run_ids():
        row = {"run_id": run_id}
        sources = [
            *records(inputs.runs, run_id),
            *records(inputs.energy_runs, run_id),
            metas.get(run_id, {}),
        ]
        for col in cols:
            for src in sources:
                if col in src and not is_missing(src[col]) and src[col] != "":
                    row[col] = src[col]
                    break
        rows.append(row)
    op = pd.DataFrame(rows, columns=["run_id", *cols])
    for col in cols[:-1]:
        op[col] = pd.to_numeric(op[col], errors="coerce")
    op["recovery"] = op["recovery"].map(lambda v: truthy(v) if not is_missing(v) else True)
    return op


def run_metas(inputs: ReportInputs) -> dict[str, dict]:
    """``eer.run`` metadata of every stored run file (footers only), by run id."""
    metas = {}
    for path in sorted(inputs.runs_dir.glob("*.parquet")):
        try:
            meta, ingest = read_run_meta(path)
        except (OSError, ValueError):
            continue
        meta = dict(meta)
        meta["_ingest"] = ingest
        metas[str(meta.get("run_id") or path.stem)] = meta
    return metas


def splits(inputs: ReportInputs) -> dict[str, str]:
    """``fit`` or ``holdout`` per run id (metrics.csv first, then params.json)."""
    out: dict[str, str] = {}
    fit_runs, holdout_runs = params_runs(inputs.params)
    for r in fit_runs:
        out[r] = "fit"
    for r in holdout_runs:
        out[r] = "holdout"
    if inputs.metrics is not None and "split" in inputs.metrics:
        for r, s in zip(inputs.metrics["run_id"], inputs.metrics["split"], strict=True):
            if isinstance(s, str):
                out[r] = s
    return out


def params_runs(params: dict | None) -> tuple[list[str], list[str]]:
    """Runs used by the fit and runs held out, from ``params.json`` (either may be empty)."""
    if not params:
        return [], []
    record = fit_record(params)
    return list(record.runs_fit), list(record.runs_holdout)


def levels_text(values) -> str:
    """The distinct numeric values, sorted, as ``"5, 6, 7"``."""
    vals = sorted({float(v) for v in values if is_number(v)})
    return ", ".join(f"{v:g}" for v in vals) or MISSING


def date_range(metas: dict[str, dict]) -> tuple[str, str]:
    """``("first to last day", last ISO date)`` of the runs' ``date`` metadata."""
    dates = sorted(str(m["date"]) for m in metas.values() if m.get("date"))
    if not dates:
        return MISSING, MISSING
    first, last = dates[0][:10], dates[-1][:10]
    return (first if first == last else f"{first} to {last}"), dates[-1]


def factorial_grid(op: pd.DataFrame, values: pd.Series, split: dict[str, str]):
    """Arrange per-run values over the factorial: rows ``p_s / p_b``, columns ``V_t``.

    Returns
    -------
    (DataFrame, DataFrame)
        Values and a holdout mask of the same shape.
    """
    o = op.dropna(subset=list(FACTORS))
    rows = sorted(
        {(a, b) for a, b in zip(o["supply_pressure_bar"], o["critical_pressure_bar"], strict=True)}
    )
    cols = sorted(o["tank_volume_l"].unique())
    index = [f"{a:g} / {b:g}" for a, b in rows]
    grid = pd.DataFrame(np.nan, index=index, columns=[f"{c:g}" for c in cols])
    mask = pd.DataFrame(False, index=index, columns=grid.columns)
    for r in o.to_dict("records"):
        i = rows.index((r["supply_pressure_bar"], r["critical_pressure_bar"]))
        j = cols.index(r["tank_volume_l"])
        if r["run_id"] in values.index:
            grid.iat[i, j] = values[r["run_id"]]
        mask.iat[i, j] = split.get(r["run_id"]) == "holdout"
    return grid, mask


def factorial_runs(op: pd.DataFrame, split: dict[str, str]):
    """The run id and split of each cell of :func:`factorial_grid` ("" where no run).

    Returns
    -------
    (DataFrame, DataFrame)
        Run ids and splits, shaped and labelled as ``factorial_grid``'s values.
    """
    grid, _ = factorial_grid(op, pd.Series(dtype=float), split)
    ids = pd.DataFrame("", index=grid.index, columns=grid.columns)
    where = ids.copy()
    for r in op.dropna(subset=list(FACTORS)).to_dict("records"):
        i = f"{r['supply_pressure_bar']:g} / {r['critical_pressure_bar']:g}"
        j = f"{r['tank_volume_l']:g}"
        ids.loc[i, j] = r["run_id"]
        where.loc[i, j] = split.get(r["run_id"], "")
    return ids, where
