"""What a pipeline run produced: ``metrics.json``, the run status table, the closing summary.

Reads only stored step outputs (``runs.csv``, ``energy_runs.csv``, ``params.json``,
``metrics.csv``), so ``eer run`` and the ``summary`` stage of ``dvc.yaml`` give the
same bytes. Every run that failed in any step is listed once per step with the
reason, in ``data/metrics.json`` (``failed``) and ``data/runs.csv`` (``status``,
``failed_step``, ``error``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pipeline.atomic import write_csv, write_text
from pipeline.fit_record import FitRecord, FitRecordError, fit_record
from pipeline.formatting import finite_or_none, fmt_num
from pipeline.paths import Layout
from pipeline.schema import (
    FIT_STATUS_NFEV,
    METRIC_SIGNALS,  # summarised: nrmse_<signal>
)

SCHEMA = "eer-metrics/1"
#: Columns of the run status table ``data/runs.csv``.
STATUS_COLUMNS = (
    "run_id",
    "source",
    "status",
    "failed_step",
    "error",
    "read",
    "energy",
    "fit",
    "validate",
)


@dataclass
class Failure:
    """One run (or the whole step, ``run_id='(all)'``) that failed in one step."""

    run_id: str
    step: str
    reason: str
    source: str = ""

    def as_dict(self) -> dict:
        return {
            "run_id": self.run_id,
            "step": self.step,
            "reason": self.reason,
            "source": self.source,
        }


@dataclass
class Outcome:
    """Everything the closing summary and metrics.json say."""

    metrics: dict
    status: pd.DataFrame
    failures: list[Failure] = field(default_factory=list)


def _read_csv(path: Path) -> pd.DataFrame | None:
    try:
        return pd.read_csv(path, dtype={"run_id": str}, keep_default_na=True)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None


def _read_json(path: Path) -> dict | None:
    try:
        doc = json.loads(Path(path).read_text("utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _read_fit_record(path: Path) -> FitRecord | None:
    """params.json typed (:mod:`pipeline.fit_record`), or None when missing or unusable."""
    doc = _read_json(path)
    try:
        return None if doc is None else fit_record(doc, str(path))
    except FitRecordError:
        return None


_num = finite_or_none  # a finite float, or None (JSON has no NaN)


def _text(x) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else str(x)


def collect(lay: Layout, step_errors: dict[str, str] | None = None) -> Outcome:
    """Gather the run's results from the stored outputs of every step.

    Parameters
    ----------
    lay : Layout
        Where the outputs are.
    step_errors : dict, optional
        ``{step: message}`` of steps that failed as a whole in this ``eer run``
        (a step that ran under DVC and failed stops ``dvc repro`` instead).
    """
    failures: list[Failure] = []
    for step, msg in (step_errors or {}).items():
        failures.append(Failure("(all)", step, msg))
    status: dict[str, dict] = {}
    n_inputs, n_read = _collect_ingest(lay, status, failures)
    eff = _collect_energy(lay, status, failures)
    fit = _collect_fit(lay, status, failures)
    nrmse, n_validated = _collect_validate(lay, status, failures)
    table = _status_table(status, failures)

    n_failed_runs = len({f.run_id for f in failures if f.run_id != "(all)"})
    doc = {
        "schema": SCHEMA,
        "runs": {
            "inputs": n_inputs,
            "read": n_read,
            "failed": n_failed_runs,
            "fitted": fit.get("n_runs_fit", 0),
            "holdout": fit.get("n_runs_holdout", 0),
            "validated": n_validated,
        },
        "efficiency": eff,
        "nrmse": nrmse,
        "fit": fit,
        "failed": [f.as_dict() for f in failures],
        "ok": not failures,
    }
    return Outcome(doc, table, failures)


def _entry(status: dict[str, dict], rid: str) -> dict:
    """The status row of run ``rid``, added empty when it is new.

    Parameters
    ----------
    status : dict
        ``{run_id: row}`` of the run status table (filled in place).
    rid : str
        Run id.

    Returns
    -------
    dict
    """
    if rid not in status:
        status[rid] = dict.fromkeys(STATUS_COLUMNS, "")
        status[rid]["run_id"] = rid
    return status[rid]


def _collect_ingest(lay: Layout, status: dict, failures: list) -> tuple[int, int]:
    """The ingest step from ``runs.csv``: a status row per input, its read failures.

    Parameters
    ----------
    lay : Layout
        Where the outputs are.
    status : dict
        ``{run_id: row}``, filled in place.
    failures : list of Failure
        Appended to in place.

    Returns
    -------
    n_inputs, n_read : int
        Input files, and those read.
    """
    runs = _read_csv(lay.runs_csv)
    n_inputs = n_read = 0
    if runs is not None and "run_id" in runs:
        for _, row in runs.iterrows():
            rid = _text(row["run_id"])
            ok = _text(row.get("status", "ok")).lower() in ("ok", "")
            n_inputs += 1
            n_read += ok
            status[rid] = dict.fromkeys(STATUS_COLUMNS, "")
            status[rid].update(
                run_id=rid, source=_text(row.get("source")), read="ok" if ok else "failed"
            )
            if not ok:
                failures.append(
                    Failure(
                        rid,
                        "ingest",
                        _text(row.get("error")) or "failed to read",
                        _text(row.get("source")),
                    )
                )
    return n_inputs, n_read


def _collect_energy(lay: Layout, status: dict, failures: list) -> dict:
    """The energy step from ``energy_runs.csv``: its failures and the efficiency range.

    Parameters
    ----------
    lay : Layout
        Where the outputs are.
    status : dict
        ``{run_id: row}``, filled in place.
    failures : list of Failure
        Appended to in place.

    Returns
    -------
    dict
        ``n_runs``, ``min``, ``max``, ``mean`` of the recovery runs' efficiency [-].
    """
    energy = _read_csv(lay.energy / "energy_runs.csv")
    eff = {"n_runs": 0, "min": None, "max": None, "mean": None}
    if energy is not None and "run_id" in energy:
        for _, row in energy.iterrows():
            ok = _text(row.get("status", "ok")).lower() in ("ok", "")
            e_row = _entry(status, _text(row["run_id"]))
            e_row["energy"] = "ok" if ok else "failed"
            if not ok and e_row["read"] != "failed":  # a failed read is listed once, as such
                failures.append(
                    Failure(_text(row["run_id"]), "energy", _text(row.get("message")) or "failed")
                )
        rec = energy[energy["recovery"].astype(str).str.lower() == "true"]
        e = pd.to_numeric(rec.get("efficiency"), errors="coerce").dropna()
        if len(e):
            eff = {
                "n_runs": len(e),
                "min": _num(e.min()),
                "max": _num(e.max()),
                "mean": _num(e.mean()),
            }
    return eff


def _collect_fit(lay: Layout, status: dict, failures: list) -> dict:
    """The fit step from ``params.json``: each run's role, its failures, the fit's statistics.

    Parameters
    ----------
    lay : Layout
        Where the outputs are.
    status : dict
        ``{run_id: row}``, filled in place.
    failures : list of Failure
        Appended to in place.

    Returns
    -------
    dict
        The ``fit`` entry of metrics.json (``{"success": False}`` without a usable record).
    """
    record = _read_fit_record(lay.params)
    fit: dict = {"success": False}
    if record is not None:
        stats = record.stats
        used, held = record.runs_fit, record.runs_holdout
        for rid in used:
            _entry(status, rid)["fit"] = "fit"
        for rid in held:
            _entry(status, rid)["fit"] = "holdout"
        for failed in record.failed_runs:
            _entry(status, failed.run_id)["fit"] = "failed"
            failures.append(Failure(failed.run_id, "fit", failed.reason))
        fit = {
            "success": bool(stats.get("success", False)),
            "status": _text(stats.get("status")),
            "n_runs_fit": len(used),
            "n_runs_holdout": len(held),
            "n_free": _num(stats.get("nvarys")),
            "chisqr": _num(stats.get("chisqr")),
            "redchi": _num(stats.get("redchi")),
            "aic": _num(stats.get("aic")),
            "bic": _num(stats.get("bic")),
            "nfev": _num(stats.get("nfev")),
            "n_effective": _num(stats.get("n_effective")),
            "message": _text(stats.get("message")),
        }
    return fit


def _collect_validate(lay: Layout, status: dict, failures: list) -> tuple[dict, int]:
    """The validate step from ``metrics.csv``: its failures and the mean NRMSE per mode.

    Parameters
    ----------
    lay : Layout
        Where the outputs are.
    status : dict
        ``{run_id: row}``, filled in place.
    failures : list of Failure
        Appended to in place.

    Returns
    -------
    nrmse : dict
        ``{mode: {signal: mean NRMSE [-], "<split>_n_runs": int}}``.
    n_validated : int
        Runs with at least one mode validated.
    """
    metrics = _read_csv(lay.metrics_csv)
    nrmse: dict = {}
    n_validated = 0
    if metrics is not None and {"run_id", "mode", "status"} <= set(metrics):
        ok_rows = metrics[metrics["status"].astype(str) == "ok"]
        n_validated = int(ok_rows["run_id"].nunique())
        for rid, g in metrics.groupby("run_id", sort=True):
            bad = g[g["status"].astype(str) != "ok"]
            _entry(status, str(rid))["validate"] = "ok" if bad.empty else "failed"
            for _, row in bad.iterrows():
                failures.append(
                    Failure(str(rid), f"validate ({row['mode']})", _text(row.get("error")))
                )
        for mode, g in ok_rows.groupby("mode", sort=True):
            nrmse[str(mode)] = {
                s: _num(pd.to_numeric(g.get(f"nrmse_{s}"), errors="coerce").mean())
                for s in METRIC_SIGNALS
            }
            for split, gs in g.groupby("split", sort=True):
                nrmse[str(mode)][f"{split}_n_runs"] = len(gs)
    return nrmse, n_validated


def _status_table(status: dict, failures: list) -> pd.DataFrame:
    """The run status table: each run's first failed step and its reason.

    Parameters
    ----------
    status : dict
        ``{run_id: row}``; rows updated in place.
    failures : list of Failure
        Their missing ``source`` filled in place from the status rows.

    Returns
    -------
    DataFrame
        Columns :data:`STATUS_COLUMNS`, sorted by run id.
    """
    for f in failures:
        if f.run_id in status and not status[f.run_id]["failed_step"]:
            status[f.run_id].update(status="failed", failed_step=f.step, error=f.reason)
            if not f.source:
                f.source = status[f.run_id]["source"]
    for s in status.values():
        s["status"] = s["status"] or "ok"
    return pd.DataFrame(
        sorted(status.values(), key=lambda s: s["run_id"]), columns=list(STATUS_COLUMNS)
    )


def write_outputs(lay: Layout, outcome: Outcome) -> None:
    """Write ``data/metrics.json`` and ``data/runs.csv`` (atomically, deterministic bytes)."""
    write_text(lay.metrics_json, json.dumps(outcome.metrics, indent=2, sort_keys=False) + "\n")
    write_csv(lay.status_csv, outcome.status)


def _pct(x) -> str:
    return fmt_num(x, ".2f", 100.0, missing="n/a", suffix=" %")


def closing_summary(lay: Layout, outcome: Outcome, steps: dict[str, str]) -> str:
    """The text ``eer run`` prints at the end: runs, failures, headline metrics, report."""
    m = outcome.metrics
    r = m["runs"]
    lines = [
        f"eer run: {r['inputs']} run(s) in, {r['read']} read, {r['failed']} failed, "
        f"{r['fitted']} fitted ({r['holdout']} held out), {r['validated']} validated"
    ]
    e = m["efficiency"]
    if e["n_runs"]:
        lines.append(
            f"  efficiency of {e['n_runs']} recovery run(s): {_pct(e['min'])} to "
            f"{_pct(e['max'])} (mean {_pct(e['mean'])})"
        )
    for mode, d in m["nrmse"].items():
        lines.append(
            f"  mean NRMSE ({mode}): " + ", ".join(f"{s} {_pct(d.get(s))}" for s in METRIC_SIGNALS)
        )
    f = m["fit"]
    if f.get("chisqr") is not None:
        lines.append(
            f"  fit: reduced chi-square {f['redchi']:.4g}, {f['nfev']:.0f} evaluations, "
            + (
                "converged"
                if f["success"]
                else f"NOT converged ({f.get('status') or 'failed'}: usable, see params.json)"
                if f.get("status") == FIT_STATUS_NFEV
                else f"FAILED ({f.get('status') or 'failed'})"
            )
        )
    if outcome.failures:
        lines.append("  failed:")
        for x in outcome.failures:
            where = x.source or x.run_id
            reason = x.reason.removeprefix(f"{where}: ")
            lines.append(f"    {where} ({x.step}): {reason}")
    lines.append("  steps: " + ", ".join(f"{k} {v}" for k, v in steps.items()))
    html, pdf = lay.reports / "index.html", lay.reports / "report.pdf"
    if html.exists():
        lines.append(f"  report: {html}" + (f" and {pdf}" if pdf.exists() else ""))
    lines.append(f"  metrics: {lay.metrics_json}, run status: {lay.status_csv}")
    return "\n".join(lines)
