"""Shared fixtures: the sample campaign in raw_data/, read once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
#: A run used by many tests: 6 bar supply, 1 bar critical pressure, 4 L tank.
REFERENCE_RUN = RAW / "ps6_pb1.0_vt4.mcap"


@pytest.fixture(scope="session")
def raw_dir() -> Path:
    """The committed sample campaign (36 MCAP files, csv/ with three exports)."""
    return RAW


@pytest.fixture(scope="session")
def reference_run():
    """``ps6_pb1.0_vt4`` read from its MCAP file."""
    from pipeline import read_run

    return read_run(REFERENCE_RUN)


@pytest.fixture(scope="session")
def ingested_campaign(tmp_path_factory):
    """The whole sample campaign through ``eer ingest`` (Parquet + runs.csv), once per session."""
    from pipeline.ingest import ingest

    out = tmp_path_factory.mktemp("runs")
    _runs, results = ingest([RAW], out, workers=2, quiet=True)
    assert all(r.ok for r in results), [r.error for r in results if not r.ok]
    return out
