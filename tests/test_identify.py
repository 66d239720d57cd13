"""The direct identification (``eer identify``): against a rig whose truth is known, on
the sample campaign, and its document's pooling and checks.

The known rig is the structurally different generator (``tests/structural_rig.py``:
another Stribeck law, sensor gains *and* offsets, a 1 ms lag, the bench's noise) with a
piston mass, replaying four sample runs. Tolerances: the must-hold figures of the
identification (friction within 3 N of the truth at 0.05-0.4 m/s, gains within 0.15
percentage points), and every 95 % interval covering the truth. Four runs of two cycles
each keep the test short: h_t then rests on a few closed-tank phases (within 15 %), and
the friction band is wider than a campaign's (at most 15 N here; the 10 N of a campaign
is benchmarks/identify_rigs.py's).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from structural_rig import GAIN, TRUTH, sensed

from pipeline.identify.friction_law import LAW_PARAMETERS, law_band, magnitude
from pipeline.identify.identification import pooled
from pipeline.identify.run_identify import identify_campaign

RUNS = ("ps5_pb1.0_vt2", "ps5_pb1.0_vt4", "ps7_pb1.0_vt2", "ps7_pb1.0_vt4")
M_P = 1.25  # the known rig's piston and rod mass [kg]
SPEEDS = (0.05, 0.1, 0.2, 0.4)  # [m/s]
Z95 = 1.959963984540054


@pytest.fixture(scope="module")
def known():
    from conftest import replays_of

    from pipeline.model import ParameterSet

    truth = ParameterSet.named().with_values({**TRUTH, "m_p": M_P})
    rng = np.random.default_rng(20261225)
    runs = [
        SimpleNamespace(meta=meta, data=sensed(sim, float(meta.ambient_pressure_pa), rng))
        for meta, sim in replays_of(RUNS, truth, cycles=2, rtol=1e-7, atol=1e-9)
    ]
    return truth, runs, identify_campaign(runs, ParameterSet.named())


def _covers(q, true, z=Z95):
    return abs(q["value"] - true) <= z * q["stderr"]


def test_gains_mass_and_tank_match_the_known_rig(known):
    _truth, _runs, doc = known
    q = doc["quantities"]
    for g, col in (("g_pa", "p_a"), ("g_pb", "p_b")):
        assert abs(q[g]["value"] - GAIN[col]) < 1.5e-3, g  # 0.15 percentage points
        assert _covers(q[g], GAIN[col]), g
    assert q["m_p"]["value"] == pytest.approx(M_P, abs=0.15)
    assert _covers(q["m_p"], M_P)
    assert q["h_t"]["value"] == pytest.approx(TRUTH["h_t"], rel=0.15)
    assert _covers(q["h_t"], TRUTH["h_t"])
    for d in ("d_v2", "d_v3"):  # the dead times from command to pressure response
        assert q[d]["value"] == pytest.approx(TRUTH[d], abs=1e-3), d
        assert _covers(q[d], TRUTH[d]), d


def test_friction_law_within_3_n_of_the_truth_and_its_band_covers_it(known):
    truth, _runs, doc = known
    law = doc["friction"]["law"]
    tv = truth.values()
    fixed_true = {"delta": tv["delta"], "u_e": tv["u_e"]}
    true = magnitude(np.array(SPEEDS), np.array([tv[n] for n in LAW_PARAMETERS]), fixed_true)
    rows = law_band(SPEEDS, law, doc["model"]["law_fixed"])
    for row, f_true in zip(rows, true, strict=True):
        assert abs(row["force_n"] - f_true) < 3.0, row
        assert row["lo_n"] <= f_true <= row["hi_n"], (row, f_true)
        assert row["hi_n"] - row["lo_n"] <= 15.0, row


def test_pooling_over_a_subset_uses_those_runs_only(known):
    from pipeline.identify.end_stops import pooled_end_stop_gains

    _truth, runs, doc = known
    sub = [r.meta.run_id for r in runs[:3]]
    part = pooled(doc, sub)
    direct = pooled_end_stop_gains(runs[:3])  # the union of the samples, fitted at once
    for g in ("g_pa", "g_pb"):
        assert part["quantities"][g]["value"] == pytest.approx(direct[g], rel=1e-9)
        assert part["quantities"][g]["n_runs"] == 3
    assert part["quantities"]["h_t"]["n_runs"] <= 3
    assert part["quantities"]["g_pa"]["value"] != doc["quantities"]["g_pa"]["value"]


def test_a_campaign_without_force_channel_identifies_what_it_can(known):
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.direct import apply_direct
    from pipeline.model import ParameterSet

    _truth, runs, _doc = known
    bare = [SimpleNamespace(meta=r.meta, data=r.data.assign(force=np.nan)) for r in runs]
    doc = identify_campaign(bare, ParameterSet.named())
    assert {"g_pa", "g_pb", "m_p", "f_c", "f_s"} <= set(doc["not_measured"])
    assert "h_t" in doc["quantities"]  # the tank needs no force sensor
    cfg = apply_direct(load_fit_config(), doc, [r.meta.run_id for r in bare])
    assert cfg.held.keys() == {"h_t"}
    assert {"g_pa", "g_pb", "m_p", "f_c"} <= set(cfg.names)  # fitted instead
    assert {"g_pa", "f_c"} <= set(cfg.direct_missing)


def test_apply_direct_holds_the_measured_parameters(known):
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.direct import apply_direct

    _truth, runs, doc = known
    cfg = load_fit_config()
    out = apply_direct(cfg, doc, [r.meta.run_id for r in runs])
    measured = set(cfg.direct) - set(doc["not_measured"])
    assert set(out.held) == measured
    assert set(out.direct_missing) == set(cfg.direct) - measured  # fitted or held at start
    assert not measured & set(out.names)
    assert len(out.names) == len(cfg.names) - len(measured & set(cfg.names))
    assert out.held["h_t"] == pytest.approx(doc["quantities"]["h_t"]["value"])


@pytest.fixture(scope="module")
def three_runs(tmp_path_factory):
    """Three sample runs through ``eer ingest`` (Parquet tables and runs.csv)."""
    from conftest import RAW

    from pipeline.ingest import ingest

    out = tmp_path_factory.mktemp("runs3")
    files = [RAW / f"{r}.mcap" for r in ("ps5_pb0.5_vt2", "ps6_pb1.0_vt3", "ps7_pb1.5_vt4")]
    _runs, results = ingest(files, out, workers=1, quiet=True)
    assert all(r.ok for r in results)
    return out


def test_eer_identify_writes_its_outputs_and_the_fit_refuses_other_files(three_runs, tmp_path):
    import json
    import shutil

    from pipeline.cli import main
    from pipeline.errors import ParameterError
    from pipeline.identify.record import check_runs, read_identify

    out = tmp_path / "identify"
    assert main(["identify", "--runs", str(three_runs), "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "identify.json").read_text())
    assert sorted(doc["files"]) == sorted(doc["run_ids"]) and len(doc["run_ids"]) == 3
    for name in ("g_pa", "g_pb", "m_p", "h_t", "f_c", "d_v2"):
        q = doc["quantities"][name]
        assert set(q) == {"value", "stderr", "p16", "p84", "n_runs", "unit"}
        assert q["stderr"] > 0 and q["n_runs"] >= 1
    fmap = (out / "friction_map.csv").read_text().splitlines()
    assert fmap[0].startswith("gains,") and {r.split(",")[0] for r in fmap[1:]} == {
        "raw", "end-stop"}
    ids = doc["run_ids"]
    check_runs(read_identify(out), out / "identify.json", ids, three_runs)  # its own runs
    with pytest.raises(ParameterError, match="made from other runs: it lacks ps9"):
        check_runs(doc, out / "identify.json", [*ids, "ps9_pb1.0_vt2"], three_runs)
    changed = tmp_path / "changed"
    shutil.copytree(three_runs, changed)
    victim = changed / f"{ids[0]}.parquet"
    victim.write_bytes(victim.read_bytes() + b"\0")
    with pytest.raises(ParameterError, match=f"made from other files: {ids[0]}.parquet"):
        check_runs(doc, out / "identify.json", ids, changed)
def test_f_s_at_the_stroke_starts_and_u_s_where_the_map_sees_the_stribeck_drop(known):
    import pandas as pd

    from pipeline.identify.friction_law import F_S_SEEN_BELOW, free_parameters

    _truth, _runs, doc = known
    u_s = doc["model"]["law_start"]["u_s"]
    lowest = min(b["v_m_s"] for b in doc["friction"]["bins"])
    # the break-away force is measured at the stroke starts, the map or not; with it the
    # map's lowest bins give u_s, where they see the Stribeck drop
    assert "f_s" in doc["quantities"] and "f_s" not in doc["not_measured"]
    assert ("u_s" in doc["not_measured"]) == (lowest >= F_S_SEEN_BELOW * u_s)
    assert "f_s" in free_parameters(pd.DataFrame({"v_m_s": [0.02, 0.1]}), {"u_s": 0.01})
    assert "f_s" not in free_parameters(pd.DataFrame({"v_m_s": [0.05, 0.1]}), {"u_s": 0.01})
