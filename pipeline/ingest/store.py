"""The ingest's Parquet files: one per run, metadata in the key-value metadata."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.atomic import atomic_path
from pipeline.errors import InputError
from pipeline.ingest.meta import MetaError, parse_meta
from pipeline.ingest.run import COLUMNS, Gap, Run


def write_table(run: Run, path: str | Path) -> Path:
    """Write ``run`` to ``path`` (Parquet, zstd) atomically.

    The ``eer.run`` strings go to the key-value metadata under ``eer.run``,
    the geometry under ``eer.rig`` and the reader's notes under ``eer.ingest``.
    """
    table = pa.Table.from_pandas(run.data[list(COLUMNS)], preserve_index=False)
    extra = {
        b"eer.run": json.dumps(run.meta.to_strings(), sort_keys=True).encode(),
        b"eer.rig": json.dumps(run.meta.rig_strings(), sort_keys=True).encode(),
        b"eer.ingest": json.dumps(
            {
                "source": run.source,
                "gaps": [g.__dict__ for g in run.gaps],
                "warnings": run.warnings,
                "profile": run.profile,
            }
        ).encode(),
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **extra})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return Path(path)


def load_table(path: str | Path) -> Run:
    """Read a run back from the ingest's Parquet file."""
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(path, f"not a readable Parquet run table ({exc})") from None
    kv = table.schema.metadata or {}
    if b"eer.run" not in kv:
        raise InputError(path, "Parquet file has no eer.run metadata (not written by eer ingest)")
    try:
        meta, _ = parse_meta(json.loads(kv[b"eer.run"]), json.loads(kv.get(b"eer.rig", b"{}")))
    except MetaError as exc:
        raise InputError(path, str(exc)) from None
    info = json.loads(kv.get(b"eer.ingest", b"{}"))
    data = table.to_pandas()
    missing = [c for c in COLUMNS if c not in data.columns]
    if missing:
        raise InputError(path, f"run table lacks column(s) {', '.join(missing)}")
    return Run(
        data=data,
        meta=meta,
        source=info.get("source", str(path)),
        gaps=[Gap(**g) for g in info.get("gaps", [])],
        warnings=list(info.get("warnings", [])),
        profile=str(info.get("profile", "")),
    )
