"""Measured and simulated time series of one run, read from stored results.

Measured: the ingest's ``<runs_dir>/<run_id>.parquet`` (run table of
docs/contracts.md, with its ``eer.run`` / ``eer.ingest`` metadata).
Simulated: the traces ``eer validate`` stores beside ``metrics.csv`` in
``sim/`` (one Parquet file per run and mode); see docs/report.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from pipeline.schema import MODES


@dataclass
class MeasuredRun:
    """A run table with the metadata the report prints.

    Attributes
    ----------
    run_id : str
        Run id.
    data : DataFrame
        Run table (``t`` [s], pressures absolute [Pa], ``x`` [m], ...).
    meta : dict of str to str
        The ``eer.run`` keys (all strings, as in the bench log).
    ingest : dict
        The ``eer.ingest`` record: ``source``, ``gaps``, ``warnings``.
    """

    run_id: str
    data: pd.DataFrame
    meta: dict = field(default_factory=dict)
    ingest: dict = field(default_factory=dict)

    @property
    def ambient_pressure_pa(self) -> float:
        """Ambient pressure, absolute [Pa] (standard atmosphere when not logged)."""
        from pipeline.constants import P_STD

        try:
            return float(self.meta.get("ambient_pressure_pa", P_STD))
        except (TypeError, ValueError):
            return P_STD


def _json_meta(metadata: dict | None, key: bytes) -> dict:
    if not metadata or key not in metadata:
        return {}
    try:
        value = json.loads(metadata[key])
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}


def read_run_meta(path: str | Path) -> tuple[dict, dict]:
    """Return the ``eer.run`` and ``eer.ingest`` records of a run Parquet file.

    Reads only the file's footer (cheap).
    """
    metadata = pq.read_schema(path).metadata
    return _json_meta(metadata, b"eer.run"), _json_meta(metadata, b"eer.ingest")


def read_measured(path: str | Path, run_id: str | None = None) -> MeasuredRun:
    """Read a run Parquet file written by ``eer ingest``.

    Parameters
    ----------
    path : str or Path
        ``<runs_dir>/<run_id>.parquet``.
    run_id : str, optional
        Defaults to the file's ``eer.run`` run_id, else its stem.
    """
    table = pq.read_table(path)
    meta = _json_meta(table.schema.metadata, b"eer.run")
    ingest = _json_meta(table.schema.metadata, b"eer.ingest")
    rid = run_id or str(meta.get("run_id") or Path(path).stem)
    return MeasuredRun(rid, table.to_pandas(), meta, ingest)


def sim_paths(sim_dir: str | Path, run_id: str) -> dict[str, Path]:
    """Return the stored simulated traces of a run, by mode.

    Looks for ``<sim_dir>/<run_id>.<mode>.parquet`` and
    ``<sim_dir>/<mode>/<run_id>.parquet``; a bare ``<sim_dir>/<run_id>.parquet``
    counts as ``replay``.
    """
    sim_dir = Path(sim_dir)
    found: dict[str, Path] = {}
    for mode in MODES:
        for cand in (sim_dir / f"{run_id}.{mode}.parquet", sim_dir / mode / f"{run_id}.parquet"):
            if cand.is_file():
                found[mode] = cand
                break
    bare = sim_dir / f"{run_id}.parquet"
    if "replay" not in found and bare.is_file():
        found["replay"] = bare
    return found


def read_simulated_file(path: str | Path) -> pd.DataFrame:
    """Read one stored simulated run table (``t`` [s], ``x`` [m], pressures absolute [Pa]).

    Raises ValueError naming the file when it lacks the time column.
    """
    table = pd.read_parquet(path)
    if "t" not in table:
        raise ValueError(f"{path}: no column 't' (columns: {', '.join(map(str, table.columns))})")
    return table


def read_simulated(sim_dir: str | Path, run_id: str) -> dict[str, pd.DataFrame]:
    """Return the stored simulated run tables of a run, by mode (may be empty)."""
    return {mode: read_simulated_file(p) for mode, p in sim_paths(sim_dir, run_id).items()}
