"""Ingest speed and memory on the sample campaign.

Prints messages/s of ``pipeline.read_run`` over the 36 runs and, timed in the
same process, of the straightforward reader (``mcap``'s
``iter_decoded_messages`` with one ``json.loads`` per message, then the same
assembly onto the time base), the ratio (target >= 3x), and the peak memory
of reading the longest run against the size of its decoded table (target < 20x).

Run: ``.venv/bin/python benchmarks/ingest.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc
from pathlib import Path

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader

from pipeline import read_run
from pipeline.ingest import units
from pipeline.ingest.meta import parse_meta
from pipeline.ingest.run import assemble

RAW = Path(__file__).resolve().parents[1] / "raw_data"


class _JsonDecoder(DecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def baseline_read(path: Path):
    """The straightforward reader: decode every message with json.loads."""
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[_JsonDecoder()])
        meta, _ = parse_meta(
            *[
                next((m.metadata for m in reader.iter_metadata() if m.name == name), None)
                for name in ("eer.run", "eer.rig")
            ]
        )
        cols: dict[str, dict[str, list]] = {}
        chan_meta = {}
        for _schema, channel, message, obj in reader.iter_decoded_messages():
            c = cols.setdefault(channel.topic, {"t": []})
            chan_meta[channel.topic] = channel.metadata
            c["t"].append(message.log_time)
            for k, v in obj.items():
                c.setdefault(k, []).append(v)
    p = cols["/bench/pressure"]
    md = chan_meta["/bench/pressure"]
    scale, off = units.pressure_to_pa_abs(md["unit"], md["reference"], meta.ambient_pressure_pa)
    q = units.flow_to_kg_s("L/min", "ANR")
    m = units.length_to_m(chan_meta["/bench/displacement"]["unit"])
    arr = np.asarray
    channels = {
        "pressure": (
            arr(p["t"]),
            {
                c: arr(p[f]) * scale + off
                for c, f in zip(
                    ("p_a", "p_b", "p_t", "p_s"),
                    ("chamber_a", "chamber_b", "tank", "supply"),
                    strict=True,
                )
            },
        ),
        "displacement": (
            arr(cols["/bench/displacement"]["t"]),
            {"x": arr(cols["/bench/displacement"]["x"]) * m},
        ),
        "force": (arr(cols["/bench/force"]["t"]), {"force": arr(cols["/bench/force"]["force"])}),
        "flow": (
            arr(cols["/bench/flow"]["t"]),
            {
                "q_supply": arr(cols["/bench/flow"]["supply"]) * q,
                "q_tank": arr(cols["/bench/flow"]["to_tank"]) * q,
            },
        ),
    }
    v = cols["/bench/valves"]
    valves = (arr(v["t"]), np.column_stack([v["val1"], v["val2"], v["val3"]]))
    return assemble(meta, arr(p["t"]), channels, valves, str(path))


def count_messages(path: Path) -> int:
    with open(path, "rb") as fh:
        return make_reader(fh).get_summary().statistics.message_count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    files = sorted(RAW.glob("*.mcap"))
    n_msgs = sum(count_messages(f) for f in files)
    # correctness first: both readers give the same table
    a, b = read_run(files[0]).data, baseline_read(files[0]).data
    assert all(
        np.array_equal(a[c].to_numpy(float), b[c].to_numpy(float), equal_nan=True)
        for c in a.columns
    )
    best = {"pipeline": np.inf, "baseline": np.inf}
    for _ in range(args.repeat):  # interleaved, best of N: the machine is shared and noisy
        for name, fn in (("pipeline", read_run), ("baseline", baseline_read)):
            t0 = time.perf_counter()
            for f in files:
                fn(f)
            best[name] = min(best[name], time.perf_counter() - t0)
    rate = {k: n_msgs / v for k, v in best.items()}
    print(f"campaign: {len(files)} runs, {n_msgs} messages")
    print(f"pipeline reader : {best['pipeline']:.3f} s  {rate['pipeline']:,.0f} messages/s")
    print(f"baseline reader : {best['baseline']:.3f} s  {rate['baseline']:,.0f} messages/s")
    print(f"speed-up        : {rate['pipeline'] / rate['baseline']:.2f}x (target >= 3x)")
    longest = max(files, key=count_messages)
    table = read_run(longest).data
    size = int(table.memory_usage(deep=True).sum())
    tracemalloc.start()
    read_run(longest)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"longest run     : {longest.name}, table {size / 1e6:.2f} MB, "
        f"peak while reading {peak / 1e6:.2f} MB = {peak / size:.1f}x the table (target < 20x)"
    )


if __name__ == "__main__":
    main()
