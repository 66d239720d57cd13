"""Ingest speed and memory on the sample campaign.

Prints messages/s of ``pipeline.read_run`` over the 36 runs and, timed in the
same process, of the straightforward reader (``mcap``'s
``iter_decoded_messages`` with one ``json.loads`` per message, then the same
assembly onto the time base), the ratio (target >= 3x), and the peak memory
of reading the longest run against the size of its decoded table (target < 20x).

TDMS through a bench profile: the 36 runs converted into TDMS files
as an NI logger writes them (sensor voltages, 16-bit quantisation;
``tests/bench_logs.py``), read with ``pipeline.read_run(..., profile=...)`` and,
in the same process, with a naive reader (npTDMS, then one Python conversion
per sample and channel, the same assembly): samples/s of both, the ratio
(target >= 2x) and the peak memory against the decoded table (target < 20x).

Run: ``.venv/bin/python benchmarks/ingest.py [--repeat N] [--only mcap|tdms]``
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

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"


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


def naive_tdms_read(path: Path, profile):
    """The naive profile reader: npTDMS, then a Python loop over every sample of every channel."""
    from nptdms import TdmsFile

    from pipeline.ingest import profile as pf
    from pipeline.ingest.log_file import LogFile
    from pipeline.ingest.profile_reader import run_meta
    from pipeline.ingest.run import CHANNEL_COLUMNS, VALVES

    tdms = TdmsFile.read(path)
    group = tdms[profile.group]
    props = {k: str(v) for k, v in tdms.properties.items()}
    meta, _ = parse_meta(*run_meta(path, profile, LogFile(str(path), "tdms", {}, props)))
    values, n, dt = {}, None, None
    for s, sig in profile.mapped().items():
        ch = group[sig.channel]
        dt = ch.properties["wf_increment"]
        if pf.KIND[s] == "valve":
            thr = sig.threshold if sig.threshold is not None else pf.VALVE_THRESHOLD
            values[s] = np.array([float(v) > thr for v in ch[:]])
        else:
            a, b = pf.linear(sig, meta.ambient_pressure_pa)
            values[s] = np.array([a * float(v) + b for v in ch[:]])
        n = len(values[s])
    t_ns = np.rint(np.arange(n) * dt * 1e9).astype(np.int64)
    channels = {
        name: (t_ns, {c: values[c] for c in cols if c in values})
        for name, cols in CHANNEL_COLUMNS.items()
        if any(c in values for c in cols)
    }
    states = np.column_stack([values[v] for v in VALVES])
    change = np.concatenate(([True], (np.diff(states, axis=0) != 0).any(axis=1)))
    return assemble(meta, t_ns, channels, (t_ns[change], states[change]), str(path))


def bench_tdms(repeat: int) -> None:
    """TDMS through a profile against the naive per-sample reader, same process."""
    import sys
    import tempfile

    sys.path.insert(0, str(ROOT / "tests"))
    from bench_logs import profile_doc, write_profile, write_tdms

    from pipeline.ingest.profile import load_profile

    files = sorted(RAW.glob("*.mcap"))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        runs = [read_run(f) for f in files]
        tdms = [write_tdms(tmp / f"{r.run_id}.tdms", r) for r in runs]
        doc = profile_doc("tdms", runs[0], group="Bench")
        doc["meta"]["notes"] = ""
        profile = load_profile(write_profile(tmp / "bench.yaml", doc))
        n_samples = sum(len(r.data) for r in runs)
        read = lambda f: read_run(f, profile=profile)  # noqa: E731
        naive = lambda f: naive_tdms_read(f, profile)  # noqa: E731
        a, b = read(tdms[0]).data, naive(tdms[0]).data
        assert all(
            np.allclose(a[c].to_numpy(float), b[c].to_numpy(float), equal_nan=True, atol=1e-9)
            for c in a.columns
        )
        best = {"profile": np.inf, "naive": np.inf}
        for _ in range(repeat):
            for name, fn in (("profile", read), ("naive", naive)):
                t0 = time.perf_counter()
                for f in tdms:
                    fn(f)
                best[name] = min(best[name], time.perf_counter() - t0)
        rate = {k: n_samples / v for k, v in best.items()}
        print(f"TDMS campaign   : {len(tdms)} runs, {n_samples} samples x 11 channels")
        print(f"profile reader  : {best['profile']:.3f} s  {rate['profile']:,.0f} samples/s")
        print(f"naive reader    : {best['naive']:.3f} s  {rate['naive']:,.0f} samples/s")
        print(f"speed-up        : {rate['profile'] / rate['naive']:.2f}x (target >= 2x)")
        longest = max(tdms, key=lambda f: f.stat().st_size)
        table = read(longest).data
        size = int(table.memory_usage(deep=True).sum())
        tracemalloc.start()
        read(longest)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(
            f"longest TDMS    : {longest.name}, table {size / 1e6:.2f} MB, "
            f"peak while reading {peak / 1e6:.2f} MB = {peak / size:.1f}x the table (target < 20x)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", choices=("mcap", "tdms"), default=None)
    args = ap.parse_args()
    if args.only != "tdms":
        bench_mcap(args.repeat)
    if args.only != "mcap":
        bench_tdms(args.repeat)


def bench_mcap(repeat: int) -> None:
    """The MCAP reader against the json.loads-per-message reader, same process."""
    files = sorted(RAW.glob("*.mcap"))
    n_msgs = sum(count_messages(f) for f in files)
    # correctness first: both readers give the same table
    a, b = read_run(files[0]).data, baseline_read(files[0]).data
    assert all(
        np.array_equal(a[c].to_numpy(float), b[c].to_numpy(float), equal_nan=True)
        for c in a.columns
    )
    best = {"pipeline": np.inf, "baseline": np.inf}
    for _ in range(repeat):  # interleaved, best of N: the machine is shared and noisy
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
