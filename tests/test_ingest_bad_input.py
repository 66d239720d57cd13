"""Every defect of the bench contract gives a clean ``FILE: defect`` error (or a flagged run).

The tests build each broken file themselves from a short extract of a real run.
"""

from __future__ import annotations

import numpy as np
import orjson
import pandas as pd
import pytest
from hand_mcap import raw_mcap
from mcap.writer import Writer

from pipeline import read_run
from pipeline.errors import InputError, TruncatedFileError
from pipeline.ingest import ingest
from pipeline.ingest.csv_reader import SENSOR_COLUMNS
from pipeline.ingest.mcap_writer import write_run_mcap

N_SAMPLES = 800  # 0.8 s: idle and the start of the first extension


@pytest.fixture(scope="module")
def extract(reference_run):
    """The first 0.8 s of ps6_pb1.0_vt4 and its eer.run strings."""
    return reference_run.data.iloc[:N_SAMPLES].reset_index(
        drop=True
    ), reference_run.meta.to_strings()


@pytest.fixture()
def good(tmp_path, extract):
    data, meta = extract
    return write_run_mcap(tmp_path / "good.mcap", data, meta, decimals=3)


def simple_messages(n=50, pressure=None, x=None, t_pressure=None):
    msgs = [("/bench/valves", 0, {"val1": False, "val2": False, "val3": True})]
    for i in range(n):
        t = t_pressure[i] if t_pressure is not None else i * 1_000_000
        p = (
            pressure(i)
            if pressure
            else {"chamber_a": 0.0, "chamber_b": 6.0, "tank": 0.0, "supply": 6.0}
        )
        msgs.append(("/bench/pressure", t, p))
        msgs.append(("/bench/displacement", i * 1_000_000, {"x": x(i) if x else 0.0}))
    return msgs


def expect_error(path, *words, salvage=False):
    with pytest.raises(InputError) as info:
        read_run(path, salvage=salvage)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    for w in words:
        assert w in msg, msg
    return msg


def test_good_extract_reads(good, extract):
    run = read_run(good)
    assert len(run.data) == N_SAMPLES
    assert run.gaps == [] and run.warnings == []
    assert np.allclose(run.data["p_a"], extract[0]["p_a"], atol=50)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    expect_error(p, "empty file")


def test_not_an_mcap(tmp_path):
    p = tmp_path / "notes.mcap"
    p.write_text("this is a lab notebook, not a log\n")
    expect_error(p, "not an MCAP file")


def test_truncated_is_refused(tmp_path, good):
    raw = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    with pytest.raises(TruncatedFileError) as info:
        read_run(cut)
    msg = str(info.value)
    assert msg.startswith(f"{cut}: truncated") and "--salvage" in msg


def test_salvage_keeps_complete_chunks(tmp_path, extract):
    _data, meta = extract
    path = tmp_path / "chunks.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=4096)
        w.start()
        ids = {}
        for topic, md in {
            "/bench/pressure": {"unit": "bar", "reference": "gauge"},
            "/bench/displacement": {"unit": "mm"},
            "/bench/valves": {},
        }.items():
            sid = w.register_schema(name=topic, encoding="jsonschema", data=b"{}")
            ids[topic] = w.register_channel(topic, "json", sid, md)
        w.add_metadata("eer.run", meta)
        w.add_message(
            ids["/bench/valves"], 0, orjson.dumps({"val1": False, "val2": False, "val3": True}), 0
        )
        for i in range(N_SAMPLES):
            t = i * 1_000_000
            w.add_message(
                ids["/bench/pressure"],
                t,
                orjson.dumps({"chamber_a": 0.0, "chamber_b": 6.0, "tank": 0.0, "supply": 6.0}),
                t,
            )
            w.add_message(ids["/bench/displacement"], t, orjson.dumps({"x": 0.0}), t)
        w.finish()
    raw = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) // 2])
    expect_error(cut, "truncated", "--salvage")
    run = read_run(cut, salvage=True)
    assert 50 < len(run.data) < N_SAMPLES
    note = next(w for w in run.warnings if "salvaged" in w)
    assert "messages covering" in note and "lost" in note


def test_missing_channel(tmp_path, extract):
    data, meta = extract
    p = write_run_mcap(
        tmp_path / "nop.mcap",
        data,
        meta,
        topics=("/bench/displacement", "/bench/valves", "/bench/force"),
    )
    expect_error(p, "/bench/pressure", "missing")


def test_missing_optional_channel_is_a_warning(tmp_path, extract):
    data, meta = extract
    p = write_run_mcap(
        tmp_path / "noflow.mcap",
        data,
        meta,
        topics=("/bench/pressure", "/bench/displacement", "/bench/valves", "/bench/force"),
    )
    run = read_run(p)
    assert run.data["q_supply"].isna().all()
    assert any("/bench/flow" in w for w in run.warnings)


@pytest.mark.parametrize("key", ["supply_pressure_bar", "run_id", "recovery"])
def test_missing_meta_key(tmp_path, extract, key):
    data, meta = extract
    meta = {k: v for k, v in meta.items() if k != key}
    p = write_run_mcap(tmp_path / "m.mcap", data, meta | {"ambient_pressure_pa": "101000"})
    expect_error(p, "eer.run", key)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("supply_pressure_bar", "six"),
        ("recovery", "maybe"),
        ("date", "yesterday"),
        ("tank_volume_l", "-4"),
    ],
)
def test_malformed_meta_key(tmp_path, extract, key, value):
    data, meta = extract
    p = write_run_mcap(tmp_path / "m.mcap", data, meta | {key: value})
    expect_error(p, key, repr(value))


def test_no_run_metadata(tmp_path):
    p = raw_mcap(tmp_path / "nometa.mcap", None, simple_messages())
    expect_error(p, "no eer.run")


def test_field_of_wrong_type(tmp_path, extract):
    meta = extract[1]

    def pressure(i):
        return {"chamber_a": "0.0" if i == 7 else 0.0, "chamber_b": 6.0, "tank": 0.0, "supply": 6.0}

    p = raw_mcap(tmp_path / "type.mcap", meta, simple_messages(pressure=pressure))
    expect_error(p, "/bench/pressure", "chamber_a", "message 7", "expected a number")


def test_missing_field(tmp_path, extract):
    meta = extract[1]
    p = raw_mcap(
        tmp_path / "field.mcap",
        meta,
        simple_messages(pressure=lambda i: {"chamber_a": 0.0, "chamber_b": 6.0, "supply": 6.0}),
    )
    expect_error(p, "'tank'", "missing")


def test_unknown_unit(tmp_path, extract):
    _data, meta = extract
    p = raw_mcap(
        tmp_path / "unit.mcap",
        meta,
        simple_messages(),
        channels={
            "/bench/pressure": {"unit": "psi", "reference": "gauge"},
            "/bench/displacement": {"unit": "mm"},
            "/bench/valves": {},
        },
    )
    expect_error(p, "/bench/pressure", "unknown unit 'psi'")
    p = raw_mcap(
        tmp_path / "ref.mcap",
        meta,
        simple_messages(),
        channels={
            "/bench/pressure": {"unit": "bar"},
            "/bench/displacement": {"unit": "mm"},
            "/bench/valves": {},
        },
    )
    expect_error(p, "reference")


def test_times_go_backwards(tmp_path, extract):
    t = [i * 1_000_000 for i in range(50)]
    t[20], t[21] = t[21], t[20]
    p = raw_mcap(tmp_path / "back.mcap", extract[1], simple_messages(t_pressure=t))
    expect_error(p, "/bench/pressure", "times go backwards", "message 21")


def test_dropped_samples_are_gaps_not_interpolated(tmp_path, extract):
    data, meta = extract
    holed = data.copy()
    holed.loc[300:324, ["p_a", "p_b", "p_t", "p_s"]] = np.nan  # 25 pressure samples dropped
    holed.loc[500:509, ["x"]] = np.nan
    p = write_run_mcap(tmp_path / "gap.mcap", holed, meta)
    run = read_run(p)
    assert len(run.data) == N_SAMPLES  # the clock still spans the whole run
    assert run.data.loc[300:324, "p_a"].isna().all()
    assert run.data.loc[299, "p_a"] == pytest.approx(data.loc[299, "p_a"], abs=1)
    assert run.data.loc[500:509, "x"].isna().all()
    gaps = {(g.channel, g.n_missing) for g in run.gaps}
    assert gaps == {("pressure", 25), ("displacement", 10)}
    g = next(g for g in run.gaps if g.channel == "pressure")
    assert g.t_start == pytest.approx(0.300) and g.t_end == pytest.approx(0.324)


def test_sensor_at_end_of_range_is_flagged(tmp_path, extract):
    data, meta = extract
    sat = data.copy()
    sat.loc[100:160, "p_s"] = 1.0e6 + float(meta["ambient_pressure_pa"])  # 10 bar gauge
    p = write_run_mcap(tmp_path / "sat.mcap", sat, meta)
    run = read_run(p)
    flag = [w for w in run.warnings if w.startswith("p_s:")]
    assert flag and "end of its range" in flag[0] and "61 sample" in flag[0]


def _values(i: int) -> dict:
    """Pressure readings [bar gauge] that tell the samples apart."""
    return {"chamber_a": 0.01 * i, "chamber_b": 6.0, "tank": 0.0, "supply": 6.0}


def test_duplicate_timestamps_keep_the_first_sample_and_say_so(tmp_path, extract):
    """Equal times are allowed (times never *decrease*, bench-log-format.md): the run
    keeps the first of the two samples, warns, and has no gap."""
    msgs = simple_messages(pressure=_values)
    at = next(k for k, m in enumerate(msgs) if m[0] == "/bench/pressure" and m[1] == 20_000_000)
    msgs.insert(at + 1, ("/bench/pressure", 20_000_000, {**_values(20), "chamber_a": 9.0}))
    run = read_run(raw_mcap(tmp_path / "dup.mcap", extract[1], msgs))
    assert len(run.data) == 50 and run.gaps == []
    assert "pressure: 1 duplicate sample time(s) (first kept)" in run.warnings
    p_amb = float(extract[1]["ambient_pressure_pa"])
    assert run.data.loc[20, "p_a"] == pytest.approx(0.20e5 + p_amb, abs=1e-6)


@pytest.mark.parametrize(("jitter_ns", "warned"), [(100_000, False), (400_000, True)])
def test_clock_jitter_is_snapped_to_the_pressure_clock(tmp_path, extract, jitter_ns, warned):
    """Displacement samples off the 1 kHz pressure clock by 0.1 ms land on their tick
    silently; by 0.4 ms (beyond JITTER_FRACTION = 25 % of a period) they are snapped
    too, and the run says how many."""
    msgs = []
    for topic, t, payload in simple_messages(x=lambda i: 0.5 * i):
        if topic == "/bench/displacement" and t // 1_000_000 in (10, 11, 12):
            t += jitter_ns
        msgs.append((topic, t, payload))
    run = read_run(raw_mcap(tmp_path / "jitter.mcap", extract[1], msgs))
    np.testing.assert_allclose(run.data["x"], 0.5e-3 * np.arange(50), rtol=0, atol=1e-12)
    jitter = [w for w in run.warnings if "off the pressure clock" in w]
    assert jitter == (["displacement: 3 sample(s) more than 25% of a period off the pressure "
                       "clock (snapped to the nearest tick)"] if warned else [])  # fmt: skip
    assert run.gaps == []


def test_duplicate_run_stems_are_read_once(tmp_path, good, capsys):
    """The same stem in two folders (and an MCAP beside its CSV export) is one run: the
    first by path is read, the other is skipped with a line naming both."""
    from pipeline.cli import main

    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "ps6_pb1.0_vt4.mcap").write_bytes(good.read_bytes())
    out = tmp_path / "out"
    argv = ["ingest", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]
    assert main([*argv, "--workers", "1"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "same run as" in ln]
    a, b = tmp_path / "a" / "ps6_pb1.0_vt4.mcap", tmp_path / "b" / "ps6_pb1.0_vt4.mcap"
    assert err == [f"{b}: same run as {a} (skipped)"]
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs["run_id"]) == ["ps6_pb1.0_vt4"] and runs["source"].iloc[0] == str(a)


def test_one_run_id_in_two_files_keeps_the_first_table(tmp_path, extract):
    """Two files (other stems) whose eer.run says the same run_id: the second is a failed
    row naming the first, and the run's table is the first file's, not overwritten."""
    from pipeline.ingest import load_table

    data, meta = extract
    first = write_run_mcap(tmp_path / "first.mcap", data, meta)
    other = data.copy()
    other["p_a"] = other["p_a"] + 1e4
    second = write_run_mcap(tmp_path / "second.mcap", other, meta)
    out = tmp_path / "out"
    _runs, results = ingest([first, second], out, quiet=True, workers=1)
    assert [r.ok for r in results] == [True, False]
    assert results[1].error == f"{second}: run_id ps6_pb1.0_vt4 was already read from {first}"
    table = load_table(out / "ps6_pb1.0_vt4.parquet")
    np.testing.assert_allclose(table.data["p_a"], data["p_a"], atol=1.0)  # 6 decimals of bar


@pytest.mark.parametrize(
    ("column", "value", "flag"),
    [
        ("p_b", -0.3e5, "p_b: sensor below its range (< -0.02 MPa gauge) for 61 sample(s)"),
        ("x", 0.205, "x: sensor outside the stroke (beyond 1 mm) for 61 sample(s)"),
        ("x", -0.002, "x: sensor outside the stroke (beyond 1 mm) for 61 sample(s)"),
        ("force", 2990.0, "force: sensor at the end of its range (>= 2985 N) for 61 sample(s)"),
        ("force", -2990.0, "force: sensor at the end of its range (>= 2985 N) for 61 sample(s)"),
    ],
)
def test_range_flags(tmp_path, extract, column, value, flag):
    """Readings beyond the sensors' ranges (bench-log-format.md: 0 to 1 MPa gauge, the
    200 mm stroke, the force sensor's +-3000 N) are flagged with their count and first
    time, the samples kept."""
    data, meta = extract
    bad = data.copy()
    gauge = column.startswith("p_")
    bad.loc[100:160, column] = value + (float(meta["ambient_pressure_pa"]) if gauge else 0.0)
    run = read_run(write_run_mcap(tmp_path / "flag.mcap", bad, meta))
    flags = [w for w in run.warnings if w.startswith(f"{column}:")]
    assert flags == [f"{flag}, first at 0.100 s"]
    assert run.data.loc[100:160, column].notna().all()  # flagged, not dropped


@pytest.mark.parametrize(
    ("column", "value"), [("p_b", -0.1e5), ("x", 0.2005), ("x", -0.0005), ("force", 2980.0)]
)
def test_readings_inside_the_ranges_are_not_flagged(tmp_path, extract, column, value):
    """Just inside each limit: -0.1 bar gauge, 0.5 mm beyond the stroke's ends, 2980 N."""
    data, meta = extract
    near = data.copy()
    gauge = column.startswith("p_")
    near.loc[100:160, column] = value + (float(meta["ambient_pressure_pa"]) if gauge else 0.0)
    run = read_run(write_run_mcap(tmp_path / "near.mcap", near, meta))
    assert [w for w in run.warnings if w.startswith(f"{column}:")] == []


# --- CSV export -------------------------------------------------------------------------


@pytest.fixture()
def csv_pair(tmp_path, raw_dir):
    src = raw_dir / "csv" / "ps5_pb0.5_vt2.csv"
    lines = src.read_text().splitlines()[:1001]
    csv = tmp_path / "ps5_pb0.5_vt2.csv"
    csv.write_text("\n".join(lines) + "\n")
    (tmp_path / "ps5_pb0.5_vt2.json").write_text(
        (raw_dir / "csv" / "ps5_pb0.5_vt2.json").read_text()
    )
    return csv


def test_csv_reads(csv_pair):
    run = read_run(csv_pair)
    assert len(run.data) == 1000 and run.gaps == []


def test_csv_missing_column(csv_pair):
    frame = pd.read_csv(csv_pair).drop(columns=["p_t_bar"])
    frame.to_csv(csv_pair, index=False)
    expect_error(csv_pair, "missing column", "p_t_bar")


def test_csv_nan_rows_are_gaps(csv_pair):
    frame = pd.read_csv(csv_pair)
    frame.loc[400:409, list(SENSOR_COLUMNS)] = np.nan
    frame.to_csv(csv_pair, index=False)
    run = read_run(csv_pair)
    assert run.data.loc[400:409, "p_a"].isna().all() and run.data.loc[400:409, "x"].isna().all()
    assert {g.channel for g in run.gaps} == {"pressure", "displacement", "force", "flow"}
    assert all(g.n_missing == 10 for g in run.gaps)


def test_csv_bad_value(csv_pair):
    text = csv_pair.read_text().splitlines()
    parts = text[10].split(",")
    parts[1] = "abc"
    text[10] = ",".join(parts)
    csv_pair.write_text("\n".join(text) + "\n")
    expect_error(csv_pair, "row 11", "p_a_bar", "'abc'")


def test_csv_sidecar_not_json(csv_pair):
    side = csv_pair.with_suffix(".json")
    side.write_text("{run_id: ps5")
    with pytest.raises(InputError) as info:
        read_run(csv_pair)
    assert str(info.value).startswith(f"{side}: ") and "not valid JSON" in str(info.value)


def test_csv_sidecar_missing(csv_pair):
    csv_pair.with_suffix(".json").unlink()
    expect_error(csv_pair, "sidecar", "missing")


def test_csv_times_backwards(csv_pair):
    lines = csv_pair.read_text().splitlines()
    lines[50], lines[51] = lines[51], lines[50]
    csv_pair.write_text("\n".join(lines) + "\n")
    expect_error(csv_pair, "times go backwards")


# --- batch: failures isolated, no half-written output -------------------------------------


def test_batch_isolates_failures(tmp_path, good, raw_dir, capsys):
    """In-process (``python -m pipeline`` is ``sys.exit(main())``: no interpreter to start)."""
    from pipeline.cli import main

    src = tmp_path / "in"
    src.mkdir()
    (src / "ok_run.mcap").write_bytes(good.read_bytes())
    (src / "empty.mcap").write_bytes(b"")
    (src / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x01" * 50)
    (src / "broken.csv").write_text("time_s,p_a_bar\n0,1\n")
    out = tmp_path / "out"
    assert main(["ingest", str(src), "--out", str(out), "--quiet", "--workers", "1"]) == 1
    stderr = capsys.readouterr().err
    err = [line for line in stderr.splitlines() if line.strip()]
    assert len(err) == 3, stderr
    for name in ("empty.mcap", "junk.mcap", "broken.csv"):
        assert sum(line.startswith(str(src / name) + ":") for line in err) == 1, stderr
    runs = pd.read_csv(out / "runs.csv")
    assert (runs["status"] == "ok").sum() == 1 and (runs["status"] == "failed").sum() == 3
    assert sorted(p.name for p in out.iterdir()) == ["ps6_pb1.0_vt4.parquet", "runs.csv"]


def test_failed_file_leaves_no_output(tmp_path, good):
    out = tmp_path / "out"
    _runs, res = ingest([good], out, quiet=True, workers=1)
    assert res[0].ok and (out / "ps6_pb1.0_vt4.parquet").exists()
    broken = tmp_path / "ps6_pb1.0_vt4.mcap"
    broken.write_bytes(good.read_bytes()[:100])
    _runs, res = ingest([broken], out, quiet=True, workers=1)
    assert not res[0].ok
    # the older table of that run is removed: no output stands for a file that failed
    assert not (out / "ps6_pb1.0_vt4.parquet").exists()
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
