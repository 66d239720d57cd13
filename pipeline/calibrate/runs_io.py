"""Loading a campaign's runs for the fit and the validation."""

from __future__ import annotations

from pathlib import Path

from pipeline.errors import InputError


def load_runs(folder: str | Path, quiet: bool = True) -> list:
    """Return the campaign's ``Run`` objects, sorted by run id.

    ``folder`` holds the ingest's Parquet files (``<run_id>.parquet``, preferred) or
    raw bench logs (MCAP / CSV + JSON, read with ``pipeline.read_campaign``).
    Runs whose ``runs.csv`` status is not ``ok`` are skipped.
    """
    from pipeline.progress import track

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "runs folder not found (run `eer ingest` first)")
    files = sorted(folder.glob("*.parquet"))
    if files:
        from pipeline.ingest import load_table

        runs = [load_table(f) for f in track(files, "loading runs", quiet=quiet)]
    else:
        from pipeline import read_campaign

        runs = list(read_campaign(folder))
    if not runs:
        raise InputError(folder, "no run found (no .parquet, .mcap or .csv file)")
    return sorted(runs, key=lambda r: r.meta.run_id)
