"""Bench logs (MCAP, CSV export) to canonical run tables (SI, absolute pressures).

>>> run = read_run("raw_data/ps6_pb1.0_vt4.mcap")   # doctest: +SKIP
>>> run.data.columns  # t, p_a, p_b, p_t, p_s, x, force, q_supply, q_tank, val1..3
"""

from pipeline.lazy import exports

#: public names -> their modules, imported on first use (pipeline.lazy): the light
#: modules of this package (an eer command's options) load without numpy
_LAZY = {
    "ingest": "pipeline.ingest.batch",
    "ingest_file": "pipeline.ingest.batch",
    "RunMeta": "pipeline.ingest.meta",
    "parse_meta": "pipeline.ingest.meta",
    "read_campaign": "pipeline.ingest.reader",
    "read_run": "pipeline.ingest.reader",
    "run_files": "pipeline.ingest.reader",
    "COLUMNS": "pipeline.ingest.run",
    "Gap": "pipeline.ingest.run",
    "Run": "pipeline.ingest.run",
    "load_table": "pipeline.ingest.store",
    "write_table": "pipeline.ingest.store",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = exports(__name__, _LAZY)
