"""Energy of every run of an ingested campaign (``data/runs``): the I/O edge of the step.

Reads ``runs.csv`` for the list of runs (and the ones that failed to
ingest), loads each run's Parquet table, and returns the rows of
``energy_cycles.csv`` and ``energy_runs.csv`` with one message per defect.
A run that cannot be used gets a row of NaN energies and a message; nothing
here raises for one bad run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pipeline.energy.run_tables import CYCLE_COLUMNS, RUN_COLUMNS, energy_of_run, failed_run_row
from pipeline.errors import EERError, InputError
from pipeline.progress import track


@dataclass
class CampaignEnergy:
    """Energy tables of a campaign and the messages for stderr (``FILE: defect``)."""

    cycles: pd.DataFrame
    runs: pd.DataFrame
    messages: list[str] = field(default_factory=list)


def run_list(runs_dir: str | Path) -> tuple[pd.DataFrame, list[str]]:
    """The runs of an ingest folder: ``runs.csv``, or the Parquet files when it is absent.

    Returns
    -------
    runs : DataFrame
        At least ``run_id``, ``status`` (``ok``/``failed``), ``error``.
    messages : list of str
    """
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        raise InputError(runs_dir, "no such folder (run `eer ingest` first)")
    csv = runs_dir / "runs.csv"
    if csv.exists():
        try:
            runs = pd.read_csv(csv, dtype={"run_id": str, "error": str})
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise InputError(csv, f"not a readable runs table ({exc})") from None
        if "run_id" not in runs.columns:
            raise InputError(csv, "no run_id column")
        if "status" not in runs.columns:
            runs["status"] = "ok"
        runs["status"] = runs["status"].fillna("ok")
        runs["error"] = runs.get("error", pd.Series("", index=runs.index)).fillna("")
        return runs.reset_index(drop=True), []
    files = sorted(runs_dir.glob("*.parquet"))
    if not files:
        raise InputError(runs_dir, "neither runs.csv nor any .parquet run table")
    msg = f"{csv}: missing; using the {len(files)} Parquet file(s) in the folder"
    return pd.DataFrame({"run_id": [f.stem for f in files], "status": "ok", "error": ""}), [msg]


def campaign_energy(runs_dir: str | Path, *, quiet: bool = False) -> CampaignEnergy:
    """Energy and efficiency of every run listed in ``runs_dir``.

    Parameters
    ----------
    runs_dir : str or Path
        Output folder of ``eer ingest`` (``runs.csv`` and ``<run_id>.parquet``).
    quiet : bool
        No progress bar.

    Returns
    -------
    CampaignEnergy
    """
    from pipeline.ingest import load_table

    runs_dir = Path(runs_dir)
    listed, messages = run_list(runs_dir)
    cycle_frames, run_rows = [], []
    for rec in track(listed.to_dict("records"), "energy", quiet=quiet):
        rid = str(rec["run_id"])
        path = runs_dir / f"{rid}.parquet"
        if rec.get("status") != "ok":
            why = str(rec.get("error") or "failed to ingest")
            messages.append(f"{path}: run {rid} failed to ingest ({why}); energies are NaN")
            run_rows.append(failed_run_row(rec, f"failed to ingest: {why}"))
            continue
        try:
            run = load_table(path)
            res = energy_of_run(run)
        except EERError as exc:
            messages.append(f"{exc}; energies of run {rid} are NaN")
            run_rows.append(failed_run_row(rec, str(exc)))
            continue
        except (KeyError, ValueError, IndexError, TypeError) as exc:  # one bad run, not the batch
            why = f"unexpected {type(exc).__name__}: {exc}"
            messages.append(f"{path}: {why}; energies of run {rid} are NaN")
            run_rows.append(failed_run_row(rec, why))
            continue
        messages.extend(f"{path}: {note}" for note in res.notes)
        cycle_frames.append(res.cycles)
        run_rows.append(res.run)
    frames = [c for c in cycle_frames if not c.empty]
    cycles = (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=list(CYCLE_COLUMNS))
    )
    runs = pd.DataFrame(run_rows, columns=list(RUN_COLUMNS))
    return CampaignEnergy(cycles, runs, messages)
