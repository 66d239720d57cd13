"""Bench logs (MCAP, CSV export) to canonical run tables (SI, absolute pressures).

>>> run = read_run("raw_data/ps6_pb1.0_vt4.mcap")   # doctest: +SKIP
>>> run.data.columns  # t, p_a, p_b, p_t, p_s, x, force, q_supply, q_tank, val1..3
"""

from pipeline.ingest.batch import ingest, ingest_file
from pipeline.ingest.meta import RunMeta, parse_meta
from pipeline.ingest.reader import read_campaign, read_run, run_files
from pipeline.ingest.run import COLUMNS, Gap, Run
from pipeline.ingest.store import load_table, write_table

__all__ = [
    "COLUMNS",
    "Gap",
    "Run",
    "RunMeta",
    "ingest",
    "ingest_file",
    "load_table",
    "parse_meta",
    "read_campaign",
    "read_run",
    "run_files",
    "write_table",
]
