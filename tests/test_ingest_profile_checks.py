"""What a bench profile must say at once, and what its skeleton and spans must flag.

- every defect of a profile in one message, one line each, with the nearest
  valid name, never in pydantic's words;
- ``eer profile`` marks a guessed line CHECK when the unit does not fit the
  signal or a time channel disagrees with the waveform timing;
- a channel at the end of its profile span (a clipped TDMS voltage) or its
  ``range`` is flagged with its share of the samples, and the bench's own
  0-1 MPa no longer applies to another bench's sensors.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from bench_logs import TDMS_NAMES, logged_signals, profile_doc, write_lvm, write_profile
from conftest import RAW

from pipeline import read_run
from pipeline.cli import main
from pipeline.ingest.profile import ProfileError, load_profile

RID = "ps6_pb1.0_vt4"


@pytest.fixture(scope="module")
def run():
    return read_run(RAW / f"{RID}.mcap")


@pytest.fixture()
def doc(run):
    d = profile_doc("tdms", run, group="Bench")
    d["meta"]["notes"] = ""
    return d


def _defects(tmp_path, doc) -> list[str]:
    prof = write_profile(tmp_path / "bench.yaml", doc)
    with pytest.raises(ProfileError) as info:
        load_profile(prof)
    lines = str(info.value).splitlines()
    assert all(line.startswith(f"{prof}: ") for line in lines)
    assert info.value.defects == [line.removeprefix(f"{prof}: ") for line in lines]
    return info.value.defects


def test_four_typos_are_named_at_once(tmp_path, doc, capsys):
    doc["fromat"] = doc.pop("format")
    doc["signals"]["p_a"]["chanel"] = doc["signals"]["p_a"].pop("channel")
    doc["signals"]["p_b"]["unit"] = "barr"
    doc["meta"]["load_mas_kg"] = doc["meta"].pop("load_mass_kg")
    found = _defects(tmp_path, doc)
    assert len(found) == 4, found
    for words in (
        ("fromat: unknown key 'fromat'", "did you mean 'format'"),
        ("signals.p_a.chanel: unknown key 'chanel'", "did you mean 'channel'"),
        ("signals.p_b.unit: unknown pressure unit 'barr'", "did you mean 'bar'"),
        ("meta.load_mas_kg: unknown metadata key", "did you mean 'load_mass_kg'"),
    ):
        assert sum(all(w in line for w in words) for line in found) == 1, (words, found)
    # eer ingest prints them one per line, each in the form `eer ingest: FILE: defect`
    log = tmp_path / f"{RID}.tdms"
    log.write_bytes(b"TDSm")
    prof = tmp_path / "bench.yaml"
    assert main(["ingest", str(log), "--profile", str(prof), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"eer ingest: {prof}: {d}" for d in found]


def test_a_typo_in_a_required_signal_is_one_line_not_two(tmp_path, doc):
    doc["signals"]["p_ss"] = doc["signals"].pop("p_s")
    found = _defects(tmp_path, doc)
    assert found == [
        "signals.p_ss: unknown signal 'p_ss' (did you mean 'p_s'?); valid: p_a, p_b, p_t, p_s, "
        "x, force, q_supply, q_tank, val1, val2, val3"
    ]


def test_semantic_and_schema_defects_together(tmp_path, doc):
    """A unit, a reference, a scaling, a duplicate channel and a bad key in one profile."""
    doc["signals"]["x"]["unit"] = "bar"
    doc["signals"]["p_t"]["reference"] = "gage"
    del doc["signals"]["p_a"]["range"]
    doc["signals"]["val2"]["channel"] = doc["signals"]["val1"]["channel"]
    doc["signals"]["q_tank"]["volts"] = "0-10"
    doc["run_id_pattern"] = "ps{suply_pressure_bar}"
    found = _defects(tmp_path, doc)
    assert len(found) == 7, found  # q_tank's volts: not a pair, and without range
    for words in (
        "signals.q_tank: 'volts' and 'range' go together",
        "signals.x.unit: unknown length unit 'bar'",
        "signals.p_t.reference: unknown reference 'gage' (did you mean 'gauge'?)",
        "signals.p_a: 'volts' and 'range' go together",
        "signals.val2.channel: 'DO0' is already mapped to val1",
        "signals.q_tank.volts: expected a list of two numbers, [a, b], not the text '0-10'",
        "did you mean 'supply_pressure_bar'",
    ):
        assert any(words in line for line in found), (words, found)


@pytest.mark.parametrize(
    "edit, line",
    [
        ({"signals": "PT1"}, "signals: expected a mapping of signal: {channel: ...}, not the text"),
        ({"signals": None}, "signals.p_a is missing (a required signal)"),
        ({"signals": []}, "signals: expected a mapping of signal: {channel: ...}, not a list of 0"),
        (
            {"time": [1000]},
            "time: expected one of {waveform: true}, {channel: NAME}, {rate_hz: RATE}",
        ),
        ({"name": 5}, "name: expected text, not the number 5"),
        ({"csv": {"skip_rows": -1}}, "csv.skip_rows: must be 0 or more (got the number -1)"),
        ({"csv": {"delimiter": ";;"}}, "csv.delimiter: must be 1 character(s) at most"),
        ({"csv": {"decimal": ";"}}, "csv.decimal: ';' is not one of ., ,"),
        ({"meta": {"rig": [1, 2]}}, "meta.rig: expected text, a number or true/false, not a list"),
        ({"time": {"rate_hz": 0}}, "time.rate_hz: must be greater than 0"),
        ({"time": {"rate_hz": "fast"}}, "time.rate_hz: expected a number, not the text 'fast'"),
    ],
)
def test_no_pydantic_wording(tmp_path, doc, edit, line):
    for key, value in edit.items():
        doc[key] = value
    found = _defects(tmp_path, doc)
    assert any(d.startswith(line) for d in found), found
    text = "\n".join(found)
    for pydantic in ("Input should", "Field required", "validation error", "pydantic", "type="):
        assert pydantic not in text


def test_signal_as_text_and_several_missing(tmp_path, doc):
    doc["signals"]["force"] = "Load cell"
    for s in ("p_b", "p_t", "x", "val2", "val3"):
        del doc["signals"][s]
    found = _defects(tmp_path, doc)
    assert (
        "signals.force: expected a mapping {channel: ..., unit: ...}, not the text 'Load cell'"
        in found
    )
    for s in ("p_b", "p_t", "x", "val2", "val3"):
        assert f"signals.{s} is missing (a required signal)" in found


def test_a_skeleton_with_five_missing_signals_names_all_five(tmp_path, run, capsys):
    """A CSV with six channels: five of the eight required signals find none."""
    d = run.data.iloc[:100]
    f = tmp_path / "short.csv"
    cols = {"time [s]": d["t"], "p_a [bar]": d["p_a"] / 1e5, "p_b [bar]": d["p_b"] / 1e5}
    cols |= {"x [mm]": d["x"] * 1e3}
    import pandas as pd

    pd.DataFrame(cols).to_csv(f, index=False)
    assert main(["profile", str(f), "--out", str(tmp_path / "b.yaml")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].endswith("b.yaml not yet valid, 5 defect(s) to fix:")
    missing = sorted(line.split("signals.")[1].split()[0] for line in err[1:])
    assert missing == ["p_s", "p_t", "val1", "val2", "val3"]


def _mapping_line(text: str, signal: str) -> str:
    return next(line for line in text.splitlines() if line.strip().startswith(f"{signal}:"))


def test_skeleton_checks_units_that_do_not_fit(tmp_path, run, capsys):
    """A temperature or an rpm for a pressure, a force for a flow: each line says CHECK and why."""
    import pandas as pd

    d = run.data.iloc[:200]
    cols = {
        "Zeit [s]": d["t"],
        "Kammer A [bar]": d["p_a"] / 1e5,
        "Kammer B [bar]": d["p_b"] / 1e5,
        "Tank temperature [degC]": np.full(len(d), 21.0),
        "Supply [rpm]": np.full(len(d), 1450.0),
        "Weg [mm]": d["x"] * 1e3,
        "Kraft [N]": d["force"],
        "Flow supply [N]": d["force"],
        **{f"Ventil {k}": d[f"val{k}"].astype(int) for k in (1, 2, 3)},
    }
    f = tmp_path / "lab.csv"
    pd.DataFrame(cols).to_csv(f, index=False)
    out = tmp_path / "b.yaml"
    assert main(["profile", str(f), "--out", str(out)]) == 0
    text = out.read_text("utf-8")
    assert "CHECK" in _mapping_line(
        text, "p_t"
    ) and "says a temperature, not a pressure" in _mapping_line(text, "p_t")
    assert "CHECK" in _mapping_line(
        text, "p_s"
    ) and "says a speed, not a pressure" in _mapping_line(text, "p_s")
    q = next(line for line in text.splitlines() if "q_supply:" in line)
    assert "'N' is a force, not a flow" in q, q  # a guess (CHECK) or left commented out
    assert "CHECK" in q or q.strip().startswith("# q_supply"), q
    for good in ("p_a", "x", "val1"):
        assert "says a" not in _mapping_line(text, good) and "is a" not in _mapping_line(text, good)


def test_skeleton_checks_waveform_against_the_x_value_times(tmp_path, run):
    """An LVM whose Delta_X (2 ms) disagrees with its X_Value column (1 ms): the real times
    are taken, and the line says CHECK; a consistent file keeps waveform: true."""
    short = type(run)(run.data.iloc[:500].reset_index(drop=True), run.meta, run.source)
    good = write_lvm(tmp_path / "good.lvm", short)
    bad = tmp_path / "bad.lvm"
    bad.write_bytes(good.read_bytes().replace(b"Delta_X\t0.001000000", b"Delta_X\t0.002000000"))
    assert b"Delta_X\t0.002" in bad.read_bytes()
    for f, waveform in ((good, True), (bad, False)):
        out = tmp_path / f"{f.stem}.yaml"
        assert main(["profile", str(f), "--out", str(out), "--quiet"]) == 0
        time_line = next(x for x in out.read_text("utf-8").splitlines() if x.startswith("time:"))
        assert yaml.safe_load(time_line)["time"] == (
            {"waveform": True} if waveform else {"channel": "X_Value"}
        )
        assert ("CHECK" in time_line) is not waveform, time_line
    assert "by up to 0.499 s" in time_line


# --- end of range from the profile ---------------------------------------------------


def _clipped_tdms(path, run, clip_at=None, p_s_kpa=None):
    """``run`` as the NI logger's TDMS, p_a's transmitter clipped at 5 V from 1 s to 1.3 s."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    sig = logged_signals(run)
    sig["p_a"] = sig["p_a"].copy()
    if clip_at is not None:
        sig["p_a"][1000:1300] = clip_at
    if p_s_kpa is not None:
        sig["p_s"] = sig["p_s"].copy()
        sig["p_s"][2000:2100] = p_s_kpa
    props = {"wf_increment": 0.001, "wf_start_offset": 0.0}
    root = RootObject({"ambient_pressure_pa": str(run.meta.ambient_pressure_pa)})
    with TdmsWriter(str(path)) as w:
        w.write_segment(
            [root, GroupObject("Bench")]
            + [ChannelObject("Bench", TDMS_NAMES[s], v, properties=props) for s, v in sig.items()]
        )
    return path


def test_a_clipped_tdms_voltage_is_flagged(tmp_path, run, doc):
    n = len(run.data)
    f = _clipped_tdms(tmp_path / f"{RID}.tdms", run, clip_at=5.0)
    got = read_run(f, profile=load_profile(write_profile(tmp_path / "b.yaml", doc)))
    share = f"{100 * 300 / n:.2g} %"
    assert got.warnings == [
        f"p_a: sensor voltage at the end of its span (5 V, 10 bar) for 300 sample(s) ({share}), "
        "first at 1.000 s"
    ]
    # the same file unclipped: nothing flagged
    f = _clipped_tdms(tmp_path / f"{RID}.tdms", run)
    assert read_run(f, profile=load_profile(tmp_path / "b.yaml")).warnings == []


def test_range_without_volts_and_no_bench_range(tmp_path, run, doc):
    """p_s in kPa with range [0, 1000]: 1000 kPa is its end; 1100 kPa gauge (above the bench's
    1 MPa sensors) is not flagged by the bench's range for a sensor the profile says reads it."""
    doc["signals"]["p_s"]["range"] = [0.0, 1000.0]
    prof = load_profile(write_profile(tmp_path / "b.yaml", doc))
    got = read_run(_clipped_tdms(tmp_path / f"{RID}.tdms", run, p_s_kpa=1000.0), profile=prof)
    share = f"{100 * 100 / len(run.data):.2g} %"
    assert got.warnings == [
        f"p_s: sensor at the end of its range (1000 kPa) for 100 sample(s) ({share}), "
        "first at 2.000 s"
    ]
    doc["signals"]["p_s"]["range"] = [0.0, 1600.0]
    prof = load_profile(write_profile(tmp_path / "b.yaml", doc))
    got = read_run(_clipped_tdms(tmp_path / f"{RID}.tdms", run, p_s_kpa=1100.0), profile=prof)
    assert got.warnings == []
    assert got.data["p_s"].max() == pytest.approx(1100e3 + run.meta.ambient_pressure_pa)
