"""Ingest on the real sample campaign: units, time base, CSV = MCAP, Parquet, runs.csv."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import find_cycles, read_campaign, read_run
from pipeline.ingest import COLUMNS, load_table, write_table
from pipeline.ingest.mcap_writer import write_run_mcap

# Resolution of the logger's export: 0.001 bar, 0.001 mm, 0.1 N, 0.1 L/min.
P_RES = 0.001e5 / 2  # [Pa] half a least significant digit
X_RES = 0.001e-3 / 2  # [m]
#: Regulator setting vs measured supply at rest: the line sags 0.2-0.3 bar in strokes.
SUPPLY_SAG_MAX = 0.5e5  # [Pa]


def test_campaign_reads_with_si_units(ingested_campaign):
    runs = pd.read_csv(ingested_campaign / "runs.csv")
    assert len(runs) == 36
    assert (runs["status"] == "ok").all()
    assert set(runs["supply_pressure_bar"]) == {5.0, 6.0, 7.0}
    assert set(runs["critical_pressure_bar"]) == {0.5, 1.0, 1.5}
    assert set(runs["tank_volume_l"]) == {2.0, 3.0, 4.0, 5.0}
    assert (runs["gaps"] == 0).all()
    # 1 kHz: n_samples = duration * 1000 + 1
    assert np.allclose(runs["n_samples"], runs["duration_s"] * 1000 + 1)
    assert runs["n_cycles"].between(2, 10).all()
    for row in runs.itertuples():
        run = load_table(ingested_campaign / f"{row.run_id}.parquet")
        d = run.data
        assert list(d.columns) == list(COLUMNS)
        assert np.allclose(np.diff(d["t"]), 1e-3)
        setting = row.supply_pressure_bar * 1e5 + run.meta.ambient_pressure_pa
        assert abs(np.median(d["p_s"]) - setting) < SUPPLY_SAG_MAX
        # absolute pressures: chamber b exhausted to ambient sits near p_amb, never below 0.9 p_amb
        assert d[["p_a", "p_b", "p_t", "p_s"]].min().min() > 0.9 * run.meta.ambient_pressure_pa
        assert -1e-3 < d["x"].min() and d["x"].max() < 0.2 + 1e-3
        assert d["q_supply"].max() < 0.05  # kg/s: ~400 L/min ANR at most
        assert d["val1"].dtype == bool


def test_cycles_tile_the_run(ingested_campaign):
    for f in sorted(ingested_campaign.glob("*.parquet")):
        run = load_table(f)
        c = find_cycles(run.data)
        assert 2 <= len(c) <= 10, run.run_id
        assert (c["t_end"].to_numpy()[:-1] == c["t_start"].to_numpy()[1:]).all()
        assert (c["t_end"] > c["t_start"]).all()
        assert c["t_start"].iloc[0] == pytest.approx(0.4, abs=2e-3)  # 0.4 s idle first
        assert c["t_end"].iloc[-1] <= run.data["t"].iloc[-1]
        # every cycle reaches the stroke end and comes back
        assert (c["x_max"] > 0.199).all()
        assert set(c["exhaust"]) <= {"tank", "ambient"}
        assert c["exhaust"].iloc[0] == "tank"  # empty tank at the start: first stroke recovers


def test_reference_run_cycles(reference_run):
    c = find_cycles(reference_run.data)
    # ps6_pb1.0_vt4: valve events logged at 0.400, 2.120, 3.842, 5.647, 7.826, 9.990 s (val2 on)
    assert c["t_start"].round(3).tolist() == [0.4, 2.12, 3.842, 5.647, 7.826, 9.99]
    assert c["t_end"].iloc[-1] == pytest.approx(11.876, abs=1e-9)  # all valves off
    assert c["exhaust"].tolist() == ["tank"] * 6
    # extension of a 200 mm stroke at 6 bar takes about half a second
    assert c["extend_s"].between(0.4, 0.6).all()
    # tank pressure rises over the first five cycles
    assert (np.diff(c["p_t_end"].to_numpy()[:5]) > 0).all()


@pytest.mark.parametrize("stem", ["ps5_pb0.5_vt2", "ps6_pb1.0_vt4", "ps7_pb1.5_vt5"])
def test_csv_export_equals_mcap(raw_dir, stem):
    a = read_run(raw_dir / f"{stem}.mcap")
    b = read_run(raw_dir / "csv" / f"{stem}.csv")
    assert a.meta == b.meta
    assert len(a.data) == len(b.data)
    for col in ("p_a", "p_b", "p_t", "p_s"):
        assert np.nanmax(np.abs(a.data[col] - b.data[col])) <= P_RES
    assert np.nanmax(np.abs(a.data["x"] - b.data["x"])) <= X_RES
    assert np.nanmax(np.abs(a.data["force"] - b.data["force"])) <= 0.05
    for col in ("val1", "val2", "val3"):
        assert (a.data[col] == b.data[col]).all()


def test_units_from_channel_metadata(tmp_path, reference_run):
    """kPa absolute and metres give the same table as bar gauge and mm (a round trip
    through the project's writer: the factors themselves are checked against
    independent constants in test_ingest_units.py)."""
    run = reference_run
    short = run.data.iloc[:3000]
    meta = run.meta.to_strings()
    a = write_run_mcap(tmp_path / "a.mcap", short, meta, decimals=None)
    b = write_run_mcap(
        tmp_path / "b.mcap",
        short,
        meta,
        pressure_unit="kPa",
        pressure_reference="absolute",
        length_unit="m",
        decimals=None,
        compression="lz4",
    )
    c = write_run_mcap(
        tmp_path / "c.mcap",
        short,
        meta,
        pressure_unit="MPa",
        pressure_reference="gauge",
        decimals=None,
        compression="none",
    )
    ta, tb, tc = (read_run(p).data for p in (a, b, c))
    for col in COLUMNS:
        assert np.allclose(
            ta[col].to_numpy(float), tb[col].to_numpy(float), rtol=1e-12, atol=1e-9
        ), col
        assert np.allclose(
            ta[col].to_numpy(float), tc[col].to_numpy(float), rtol=1e-12, atol=1e-9
        ), col
        assert np.allclose(
            ta[col].to_numpy(float), short[col].to_numpy(float), rtol=1e-12, atol=1e-9
        ), col


def test_parquet_round_trip(tmp_path, reference_run):
    path = write_table(reference_run, tmp_path / "r.parquet")
    back = load_table(path)
    assert back.meta == reference_run.meta
    pd.testing.assert_frame_equal(back.data, reference_run.data)
    import pyarrow.parquet as pq

    kv = pq.read_schema(path).metadata
    assert b"eer.run" in kv and b"ps6_pb1.0_vt4" in kv[b"eer.run"]


def test_read_campaign(ingested_campaign):
    """A folder of ingested Parquet files reads back as the campaign (36 distinct runs)."""
    runs = read_campaign(ingested_campaign)
    assert len(runs) == 36
    assert len({r.run_id for r in runs}) == 36
    assert all(r.source.endswith(".mcap") for r in runs)  # provenance survives the store
