"""Logs of another bench (TDMS, LVM, German CSV) through a bench profile.

Sample-campaign runs (raw_data/*.mcap) are converted into what an NI USB-6211
logger writes (``tests/bench_logs.py``: sensor voltages quantised to 16 bits
over ±10 V, 0/5 V valve lines, German column names), ingested through a
profile, and compared with the run tables read from the MCAP files.

Tolerance: the card's quantisation step is 20 V / 2**16 = 0.305 mV; rounding to
the nearest code moves a voltage by at most half of it, which is 38.1 Pa for a
1-5 V / 0-10 bar transmitter (2.5e5 Pa/V) and 4.58 um for the 0-10 V / 300 mm
transducer (0.03 m/V). Text logs carry 9 decimals (5e-10 V more). Channels
logged in engineering units (p_s in kPa, force, flows) and the valves must come
back to float round-off.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
import yaml
from bench_logs import (
    P_TOL_PA,
    TDMS_NAMES,
    X_TOL_M,
    german_profile_doc,
    profile_doc,
    write_german_csv,
    write_lvm,
    write_profile,
    write_tdms,
)
from conftest import RAW

from pipeline import read_run
from pipeline.errors import InputError
from pipeline.ingest import ingest, load_table
from pipeline.ingest.profile import load_profile

RUNS = ("ps6_pb1.0_vt4", "ps5_pb0.5_vt2")
#: Text logs round the voltages to 9 decimals [V]; times to 9 decimals [s].
TEXT_ROUND_V = 5e-10
TOL = {
    "p_a": P_TOL_PA + 2.5e5 * TEXT_ROUND_V,
    "p_b": P_TOL_PA + 2.5e5 * TEXT_ROUND_V,
    "p_t": P_TOL_PA + 2.5e5 * TEXT_ROUND_V,
    "x": X_TOL_M + 0.03 * TEXT_ROUND_V,
}
ROUND_OFF = 1e-6  # [Pa], [m], [N], [kg/s]: p_s in kPa to 9 decimals, float products
MAX_DIFF: dict[str, dict[str, float]] = {}


@pytest.fixture(scope="module")
def mcap_runs():
    return {r: read_run(RAW / f"{r}.mcap") for r in RUNS}


@pytest.fixture(scope="module")
def logs(tmp_path_factory, mcap_runs):
    """Per format: (folder of converted logs, profile file)."""
    base = tmp_path_factory.mktemp("bench")
    ref = mcap_runs[RUNS[0]]
    out = {}
    for fmt in ("tdms", "lvm", "csv"):
        folder = base / fmt
        folder.mkdir()
        for rid, run in mcap_runs.items():
            if fmt == "tdms":
                write_tdms(folder / f"{rid}.tdms", run)
            elif fmt == "lvm":  # one in LabVIEW's English, one in its German locale
                write_lvm(folder / f"{rid}.lvm", run, decimal="." if rid == RUNS[0] else ",")
            else:
                write_german_csv(folder / f"{rid}.csv", run)
        if fmt == "csv":
            doc = german_profile_doc(ref)
        else:
            doc = profile_doc(fmt, ref, group="Bench" if fmt == "tdms" else None)
            if fmt == "lvm":  # an LVM file has no root properties: the profile gives it
                doc["meta"]["ambient_pressure_pa"] = ref.meta.ambient_pressure_pa
        doc["meta"]["notes"] = ""
        doc = {k: v for k, v in doc.items() if v is not None}
        # the LVM folder carries its profile as bench.yaml (read without --profile)
        where = folder / "bench.yaml" if fmt == "lvm" else base / f"{fmt}.yaml"
        out[fmt] = (folder, write_profile(where, doc))
    return out


def compare(got: pd.DataFrame, want: pd.DataFrame) -> dict[str, float]:
    assert list(got.columns) == list(want.columns)
    assert len(got) == len(want)
    diffs = {}
    for col in want.columns:
        a, b = got[col].to_numpy(float), want[col].to_numpy(float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), col
        d = float(np.nanmax(np.abs(a - b))) if len(a) else 0.0
        diffs[col] = d
        assert d <= TOL.get(col, ROUND_OFF), f"{col}: {d}"
    return diffs


@pytest.mark.parametrize("fmt", ["tdms", "lvm", "csv"])
def test_profile_logs_give_the_mcap_run_tables(fmt, logs, mcap_runs, tmp_path):
    folder, prof = logs[fmt]
    runs, results = ingest(
        [folder], tmp_path / "runs", profile=None if fmt == "lvm" else prof, workers=1, quiet=True
    )
    assert all(r.ok for r in results), [r.error for r in results]
    mcap_csv, _ = ingest(
        [RAW / f"{r}.mcap" for r in RUNS], tmp_path / "mcap", workers=1, quiet=True
    )
    for rid, want in mcap_runs.items():
        got = load_table(tmp_path / "runs" / f"{rid}.parquet")
        MAX_DIFF.setdefault(fmt, {})
        for col, d in compare(got.data, want.data).items():
            MAX_DIFF[fmt][col] = max(MAX_DIFF[fmt].get(col, 0.0), d)
        # TDMS root properties and run_id_pattern beat meta:; an LVM file's header
        # gives the date (its local time), a CSV log takes the profile's
        dates = {
            "tdms": want.meta.date,
            "lvm": "2020-11-03T10:12:00.000",
            "csv": mcap_runs[RUNS[0]].meta.date,
        }
        assert got.meta.date == dates[fmt]
        assert replace(got.meta, date=want.meta.date) == want.meta
        assert got.profile == f"test-{fmt}"
        assert got.gaps == [] and got.warnings == []
    # runs.csv: the same rows and checks as from the MCAP files, plus the profile
    assert list(runs.columns) == list(mcap_csv.columns) and "profile" in runs.columns
    assert runs["profile"].tolist() == [f"test-{fmt}"] * 2
    assert mcap_csv["profile"].fillna("").tolist() == ["", ""]
    same = [c for c in runs.columns if c not in ("source", "profile", "date")]
    pd.testing.assert_frame_equal(runs[same], mcap_csv[same], check_dtype=False)
    assert (runs["n_cycles"] > 0).all()


def test_max_differences_are_within_quantisation():
    """Printed for the record (``pytest -s``): the largest difference of each column."""
    for fmt, diffs in MAX_DIFF.items():
        print(fmt, {k: f"{v:.3g}" for k, v in diffs.items()})
        assert diffs["p_a"] > 0  # the voltages really were quantised
        assert diffs["p_a"] <= TOL["p_a"] and diffs["x"] <= TOL["x"]


def test_tdms_time_channel_and_fixed_rate(tmp_path, mcap_runs):
    run = mcap_runs[RUNS[0]]
    f = write_tdms(tmp_path / f"{RUNS[0]}.tdms", run, time_channel=True, waveform=False)
    doc = profile_doc("tdms", run, group="Bench")
    doc["meta"]["notes"] = ""
    for time in ({"channel": "Time"}, {"rate_hz": 1000}):
        doc["time"] = time
        got = read_run(f, profile=write_profile(tmp_path / "p.yaml", doc))
        compare(got.data, run.data)
    doc["time"] = {"waveform": True}
    p = write_profile(tmp_path / "p.yaml", doc)
    with pytest.raises(InputError, match="have no waveform timing") as info:
        read_run(f, profile=p)
    assert str(info.value).startswith(f"{f}: ") and "\n" not in str(info.value)


def test_a_10_khz_log_is_put_on_the_1_khz_clock(tmp_path, mcap_runs):
    """Each sample logged 10 times at 10 kHz: the 1 ms tick means give the 1 kHz table back."""
    run = mcap_runs[RUNS[0]]
    f = write_tdms(tmp_path / f"{RUNS[0]}.tdms", run, oversample=10)
    doc = profile_doc("tdms", run, group="Bench")
    doc["meta"]["notes"] = ""
    got = read_run(f, profile=write_profile(tmp_path / "p.yaml", doc))
    compare(got.data, run.data)
    assert got.gaps == [] and got.warnings == []


def test_metadata_sources_later_wins(tmp_path, mcap_runs):
    run = mcap_runs[RUNS[0]]
    f = write_tdms(tmp_path / f"{RUNS[0]}.tdms", run)
    doc = profile_doc("tdms", run, group="Bench")
    doc["meta"].update(notes="from the profile", supply_pressure_bar=9.0)
    got = read_run(f, profile=write_profile(tmp_path / "p.yaml", doc))
    assert got.meta.supply_pressure_bar == 6.0  # the file name beats meta:
    assert got.meta.ambient_pressure_pa == 101000.0  # the root property beats meta:
    assert got.meta.notes == "from the profile"
    del doc["meta"]["recovery"]
    p = write_profile(tmp_path / "p.yaml", doc)
    with pytest.raises(InputError, match=r"lacks key.*recovery") as info:
        read_run(f, profile=p)
    assert str(info.value).startswith(f"{f}: ") and "\n" not in str(info.value)


@pytest.mark.parametrize("fmt", ["tdms", "lvm", "csv"])
def test_eer_profile_lists_the_log_and_matches_every_signal(fmt, logs, mcap_runs, tmp_path, capsys):
    """The skeleton maps each signal to the channel the converter wrote it to."""
    from bench_logs import GERMAN_NAMES

    from pipeline.cli import main

    folder, _ = logs[fmt]
    log = folder / f"{RUNS[0]}.{fmt}"
    out = tmp_path / "bench.yaml"
    assert main(["profile", str(log), "--out", str(out)]) == 0
    listing = capsys.readouterr().out
    names = TDMS_NAMES if fmt != "csv" else {k: v for k, v in GERMAN_NAMES.items() if k != "t"}
    for name in names.values():
        assert repr(name) in listing
    assert "12077 samples" in listing
    if fmt == "tdms":
        assert "group 'Bench': 11 channel(s)" in listing and "group 'Environment'" in listing
        assert "[kPa]" in listing and "[V]" in listing
    prof = load_profile(out)  # the skeleton is a valid profile
    assert {s: sig.channel for s, sig in prof.mapped().items()} == names
    if fmt == "csv":
        assert prof.time.channel == GERMAN_NAMES["t"]
    else:  # TDMS wf_increment, LVM Delta_X
        assert prof.time.waveform
    assert prof.signals.p_a.volts is not None and prof.signals.p_s.unit == "kPa"
    if fmt == "csv":
        assert (prof.csv.delimiter, prof.csv.decimal) == (";", ",")
    assert main(["profile", str(log), "--out", str(out)]) == 1  # kept unless --force
    if fmt == "tdms":  # the user fills in meta: and the skeleton reads the run
        doc = yaml.safe_load(out.read_text("utf-8"))
        ref = profile_doc("tdms", mcap_runs[RUNS[0]])
        doc["meta"] = {**ref["meta"], "notes": ""}
        doc["run_id_pattern"] = ref["run_id_pattern"]
        got = read_run(log, profile=write_profile(tmp_path / "filled.yaml", doc))
        compare(got.data, mcap_runs[RUNS[0]].data)
