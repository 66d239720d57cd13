"""Write a run table as a bench-format MCAP file (bench-log-format.md).

Used by ``eer simulate --out x.mcap`` (so simulations open in the same tools
as experiments) and by the tests, which build good and broken files with it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import orjson
import pandas as pd

from pipeline.atomic import atomic_path
from pipeline.ingest.mcap_reader import TOPICS
from pipeline.ingest.units import FLOW_UNITS, LENGTH_UNITS, PRESSURE_UNITS

_FIELDS = {
    "/bench/pressure": ("p_a", "p_b", "p_t", "p_s"),
    "/bench/displacement": ("x",),
    "/bench/force": ("force",),
    "/bench/flow": ("q_supply", "q_tank"),
}


def _schema(name: str, fields: tuple[str, ...], kind: str) -> bytes:
    props = {f: {"type": kind} for f in fields}
    return orjson.dumps(
        {"title": name, "type": "object", "properties": props, "required": list(fields)}
    )


def write_run_mcap(
    path: str | Path,
    data: pd.DataFrame,
    run_meta: Mapping[str, str],
    *,
    rig_meta: Mapping[str, str] | None = None,
    t0_ns: int = 1_600_000_000_000_000_000,
    pressure_unit: str = "bar",
    pressure_reference: str = "gauge",
    length_unit: str = "mm",
    compression: str = "zstd",
    decimals: int | None = 6,
    topics: tuple[str, ...] | None = None,
) -> Path:
    """Write ``data`` (a run table, SI) to ``path`` in the bench's MCAP format.

    Parameters
    ----------
    path : str or Path
    data : pandas.DataFrame
        Run table (``t`` [s], pressures absolute [Pa], ``x`` [m], ``force`` [N],
        flows [kg/s], valves bool). NaN sensor rows are not written (dropped samples).
    run_meta : mapping of str to str
        The ``eer.run`` keys (``ambient_pressure_pa`` converts gauge readings).
    rig_meta : mapping, optional
        ``eer.rig`` keys, written when given.
    t0_ns : int
        Time of the first sample [ns since the UNIX epoch].
    pressure_unit, pressure_reference, length_unit : str
        Units the channels are written in (any the reader knows).
    compression : str
        ``zstd``, ``lz4`` or ``none``.
    decimals : int or None
        Round written values to this many decimals (None: full precision).
    topics : tuple of str, optional
        Subset of the topics to write (tests leave channels out with it).
    """
    from mcap.writer import CompressionType, Writer

    from pipeline.constants import RHO_ANR

    topics = topics or tuple(TOPICS)
    p_amb = float(run_meta["ambient_pressure_pa"])
    p_scale = 1.0 / PRESSURE_UNITS[pressure_unit]
    p_off = p_amb if pressure_reference == "gauge" else 0.0
    scales = {
        "/bench/pressure": (p_scale, p_off),
        "/bench/displacement": (1.0 / LENGTH_UNITS[length_unit], 0.0),
        "/bench/force": (1.0, 0.0),
        "/bench/flow": (1.0 / (FLOW_UNITS["L/min"] * RHO_ANR), 0.0),
    }
    chan_meta = {
        "/bench/pressure": {"unit": pressure_unit, "reference": pressure_reference},
        "/bench/displacement": {"unit": length_unit},
        "/bench/force": {"unit": "N"},
        "/bench/flow": {"unit": "L/min", "reference": "ANR"},
        "/bench/valves": {},
    }
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
        compression
    ]
    times = t0_ns + np.rint(data["t"].to_numpy() * 1e9).astype(np.int64)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh, compression=comp, enable_data_crcs=True)
        writer.start(profile="", library="eer-pipeline")
        ids = {}
        for topic in topics:
            name, fields, _ = TOPICS[topic]
            kind = "boolean" if topic == "/bench/valves" else "number"
            sid = writer.register_schema(
                name=name, encoding="jsonschema", data=_schema(name, fields, kind)
            )
            ids[topic] = writer.register_channel(
                topic=topic, message_encoding="json", schema_id=sid, metadata=chan_meta[topic]
            )
        writer.add_metadata("eer.run", dict(run_meta))
        if rig_meta:
            writer.add_metadata("eer.rig", dict(rig_meta))
        columns = {}
        for topic, cols in _FIELDS.items():
            if topic not in ids:
                continue
            scale, off = scales[topic]
            vals = np.column_stack([(data[c].to_numpy() - off) * scale for c in cols])
            if decimals is not None:
                vals = np.round(vals, decimals)
            columns[topic] = vals
        valves = data[["val1", "val2", "val3"]].to_numpy(dtype=bool)
        change = np.concatenate(
            ([True], (np.diff(valves.astype(np.int8), axis=0) != 0).any(axis=1))
        )
        for i, t in enumerate(times.tolist()):
            if "/bench/valves" in ids and change[i]:
                v = valves[i]
                writer.add_message(
                    ids["/bench/valves"],
                    log_time=t,
                    publish_time=t,
                    data=orjson.dumps({"val1": bool(v[0]), "val2": bool(v[1]), "val3": bool(v[2])}),
                )
            for topic, vals in columns.items():
                row = vals[i]
                if np.isnan(row).any():
                    continue
                fields = TOPICS[topic][1]
                writer.add_message(
                    ids[topic],
                    log_time=t,
                    publish_time=t,
                    data=orjson.dumps(dict(zip(fields, row.tolist(), strict=True))),
                )
        writer.finish()
    return Path(path)
