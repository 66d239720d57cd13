"""Energy on the real sample campaign: bounds, additivity, a conventional run, missing data, CLI.

A handful of runs is read once per module (``pipeline.read_run`` on raw_data);
one campaign-level test runs ``eer energy`` on the whole ingested campaign.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.energy import formulas as f
from pipeline.energy.run_tables import CYCLE_COLUMNS, RUN_COLUMNS, energy_of_run

#: runs read for the per-run tests: both ends of the factorial and the reference run
SAMPLE_RUNS = ("ps5_pb0.5_vt2", "ps6_pb1.0_vt4", "ps7_pb1.5_vt5")
#: E_W from the cycles vs one trapezoid over the whole controlled window: the two
#: quadrature rules differ by about dt * (power step at the ends) / E_W, < 1e-4
ADDITIVITY_REL = 1e-3
#: coverage factor for "E_rec is zero within its uncertainty"
COVERAGE = 2.0
#: the bench's sample period [s]; cycle edges lie on its 1 kHz clock
DT_S = 1e-3
#: measured t_3cycles [s] of ps5/ps6/ps7_pb1.0_vt4 (the paper's supply-pressure series),
#: read off the run tables on 2026-12-25 (b1fe965); half a sample of tolerance, so a cycle
#: edge that moves by one sample fails
T3_SUPPLY_SERIES_S = (5.300, 5.247, 5.232)


@pytest.fixture(scope="module")
def sample_runs(raw_dir):
    from pipeline import read_run

    return {rid: read_run(raw_dir / f"{rid}.mcap") for rid in SAMPLE_RUNS}


@pytest.fixture(scope="module")
def sample_energy(sample_runs):
    return {rid: energy_of_run(run) for rid, run in sample_runs.items()}


def test_efficiency_between_0_and_1(sample_energy):
    for rid, res in sample_energy.items():
        eta, u = res.run["efficiency"], res.run["efficiency_u"]
        assert 0.0 < eta < 1.0, rid
        assert 0.0 < u < 0.1 * eta, rid  # a real, small uncertainty
        assert (res.cycles["efficiency"].between(0, 1)).all(), rid
        assert list(res.cycles.columns) == list(CYCLE_COLUMNS)
        assert list(res.run) == list(RUN_COLUMNS)


def _air_work(run, t0: float, t1: float) -> float:
    """Trapezoid of the air power [W] over ``t0 <= t < t1`` [s]: work [J]."""
    d, m = run.data, run.meta
    inside = (d["t"] >= t0) & (d["t"] < t1)
    power = f.air_power(
        d.loc[inside, "q_supply"], d.loc[inside, "p_s"], m.ambient_pressure_pa,
        m.ambient_temperature_k,
    )  # fmt: skip
    return np.trapezoid(power, d.loc[inside, "t"])


def test_e_w_is_additive_over_cycles(sample_runs, sample_energy):
    """Each cycle's dE_W, the cumulative E_W after each cycle and the run's E_W against
    independent trapezoids of the air power over the same windows (measured worst
    relative difference 3.8e-5 per cycle, 1.4e-5 cumulative: ADDITIVITY_REL has a
    margin of 25)."""
    for rid, run in sample_runs.items():
        res = sample_energy[rid]
        c = res.cycles
        start = c["t_start_s"].iloc[0]
        for _, cyc in c.iterrows():
            k = (rid, cyc["cycle"])
            assert cyc["dE_W_J"] == pytest.approx(
                _air_work(run, cyc["t_start_s"], cyc["t_end_s"]), rel=ADDITIVITY_REL
            ), k
            assert cyc["E_W_J"] == pytest.approx(
                _air_work(run, start, cyc["t_end_s"]), rel=ADDITIVITY_REL
            ), k
        whole = _air_work(run, start, c["t_end_s"].iloc[-1])
        assert res.run["E_W_J"] == pytest.approx(whole, rel=ADDITIVITY_REL), rid


def test_energy_up_to_cycle_k_is_the_cumulative_row_k(sample_runs, sample_energy):
    """Cutting the run after cycle k gives the energies of row k; the rest adds up."""
    from pipeline.cycles import find_cycles

    run = sample_runs["ps6_pb1.0_vt4"]
    full = sample_energy["ps6_pb1.0_vt4"].cycles
    k = 3
    cycles = find_cycles(run.data)
    t_cut = cycles["t_end"].iloc[k - 1]
    head = dataclasses.replace(run, data=run.data[run.data["t"] <= t_cut + 1e-9].copy())
    part = energy_of_run(head, cycles.iloc[:k]).cycles
    for col in ("E_rec_J", "E_stored_J", "E_W_J", "efficiency"):
        np.testing.assert_allclose(part[col], full[col].iloc[:k], rtol=1e-12)
    # E_W of the remaining cycles alone plus that of the first k is the run's
    tail = energy_of_run(run, cycles.iloc[k:].reset_index(drop=True)).cycles
    assert part["E_W_J"].iloc[-1] + tail["E_W_J"].iloc[-1] == pytest.approx(
        full["E_W_J"].iloc[-1], rel=1e-12
    )
    # E_rec of the rest, from the tank at the end of cycle k, adds to E_rec of the first k
    v_t, p_amb = run.meta.tank_volume_l * 1e-3, run.meta.ambient_pressure_pa
    p_k = full["p_t_end_bar"].iloc[k - 1] * 1e5 + p_amb
    p_n = full["p_t_end_bar"].iloc[-1] * 1e5 + p_amb
    rest = f.recovered_energy(p_n, p_k, v_t, p_amb)
    assert part["E_rec_J"].iloc[-1] + rest == pytest.approx(full["E_rec_J"].iloc[-1], rel=1e-9)


def conventional_copy(run):
    """A recovery=false run built from a real one (there is none in the sample campaign).

    Val1 never energised, so the tank is never charged: its pressure channel is the
    real tank sensor's own reading of the vented tank (the idle samples before
    cycle 1, repeated), and nothing flows into it. Everything else is the real run.
    """
    d = run.data.copy()
    idle = d.loc[d["t"] < 0.4, "p_t"].to_numpy()
    d["p_t"] = np.resize(idle, len(d))
    d["q_tank"] = 0.0
    d["val1"] = False
    meta = dataclasses.replace(run.meta, recovery=False, run_id=run.meta.run_id + "_conv")
    return dataclasses.replace(run, data=d, meta=meta)


def test_e_rec_is_zero_within_its_uncertainty_without_recovery(sample_runs, sample_energy):
    run = sample_runs["ps6_pb1.0_vt4"]
    res = energy_of_run(conventional_copy(run))
    assert (res.cycles["exhaust"] == "ambient").all()
    assert res.run["cycles_to_setting"] == 0
    e, u = res.run["E_rec_J"], res.run["E_rec_J_u"]
    assert abs(e) <= COVERAGE * u
    assert 0 < u < 5.0  # noise only: no offset term survives an uncharged tank
    # the same check fails for the real recovery run (it can fail)
    real = sample_energy["ps6_pb1.0_vt4"].run
    assert real["E_rec_J"] > 10 * COVERAGE * real["E_rec_J_u"]


#: what energy_of_run(uncertainty=False) leaves NaN: the values the propagation produces
PROPAGATED_CYCLE = ("E_rec_J_u", "E_stored_J_u", "E_W_J_u", "efficiency_u", "E_eq12_J")
PROPAGATED_RUN = (
    "E_rec_J_u",
    "E_stored_J_u",
    "E_W_J_u",
    "efficiency_u",
    "efficiency_stored",
    "efficiency_stored_u",
    "efficiency_u_main",
    "E_eq12_J",
    "E_eq12_J_u",
    "efficiency_eq12",
    "efficiency_eq12_u",
)


def test_without_uncertainty_only_the_propagated_values_are_nan(sample_runs, sample_energy):
    """``uncertainty=False`` (what ``eer design`` passes) changes nothing else, to the bit."""
    for rid, run in sample_runs.items():
        ref, res = sample_energy[rid], energy_of_run(run, uncertainty=False)
        assert list(res.run) == list(RUN_COLUMNS), rid
        for col in RUN_COLUMNS:
            a, b = ref.run[col], res.run[col]
            if col in PROPAGATED_RUN:
                assert isinstance(b, float) and math.isnan(b), (rid, col)
            else:
                assert a == b or (a != a and b != b), (rid, col, a, b)
        assert res.cycles[list(PROPAGATED_CYCLE)].isna().all().all(), rid
        pd.testing.assert_frame_equal(
            res.cycles.drop(columns=list(PROPAGATED_CYCLE)),
            ref.cycles.drop(columns=list(PROPAGATED_CYCLE)),
            check_exact=True,
        )
        assert res.notes == ref.notes, rid


def test_missing_flow_channel_is_nan_for_efficiency_only(sample_runs):
    run = sample_runs["ps5_pb0.5_vt2"]
    d = run.data.copy()
    d["q_supply"] = np.nan
    res = energy_of_run(dataclasses.replace(run, data=d))
    assert math.isnan(res.run["E_W_J"]) and math.isnan(res.run["efficiency"])
    assert math.isnan(res.run["efficiency_u"])
    assert res.run["E_rec_J"] > 0 and res.run["E_rec_J_u"] > 0
    assert any("q_supply" in n for n in res.notes)


def test_a_logger_gap_lowers_e_w_by_about_its_share_and_widens_u(sample_runs, sample_energy):
    run = sample_runs["ps6_pb1.0_vt4"]
    ref = sample_energy["ps6_pb1.0_vt4"].run
    d = run.data.copy()
    gap = (d["t"] >= 3.0) & (d["t"] < 3.05)  # 50 ms in cycle 2's retraction
    d.loc[gap, ["q_supply", "p_s", "p_t"]] = np.nan
    res = energy_of_run(dataclasses.replace(run, data=d))
    lost = ref["E_W_J"] - res.run["E_W_J"]
    assert res.run["E_W_missing_s"] == pytest.approx(0.05)
    assert 0 < lost < 0.02 * ref["E_W_J"]
    # the reported gap estimate (interpolated power) is close to what was really lost
    assert res.run["E_W_gap_J"] == pytest.approx(lost, rel=0.25)
    assert res.run["E_W_J_u"] > ref["E_W_J_u"]
    assert any("not counted" in n for n in res.notes)


def test_campaign_cli(ingested_campaign, sample_energy, tmp_path, capsys):
    """`eer energy` on the whole ingested campaign, plus a failed and a flow-less run."""
    import shutil

    from pipeline.ingest import load_table, write_table

    runs_dir = tmp_path / "runs"
    shutil.copytree(ingested_campaign, runs_dir)
    listed = pd.read_csv(runs_dir / "runs.csv", dtype={"run_id": str})
    # a run without its flow sensor
    noflow = load_table(runs_dir / "ps5_pb1.0_vt3.parquet")
    noflow.data["q_supply"] = np.nan
    write_table(noflow, runs_dir / "ps5_pb1.0_vt3.parquet")
    # a run that failed to ingest
    failed = listed.iloc[[0]].copy()
    failed["run_id"] = "broken_run"
    failed["status"] = "failed"
    failed["error"] = "raw_data/broken_run.mcap: truncated MCAP"
    pd.concat([listed, failed]).to_csv(runs_dir / "runs.csv", index=False)

    out = tmp_path / "energy"
    assert main(["energy", "--runs", str(runs_dir), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "broken_run" in err and "failed to ingest" in err
    assert "ps5_pb1.0_vt3" in err and "q_supply" in err

    runs = pd.read_csv(out / "energy_runs.csv")
    cycles = pd.read_csv(out / "energy_cycles.csv")
    assert len(runs) == 37 and list(runs.columns) == list(RUN_COLUMNS)
    assert list(cycles.columns) == list(CYCLE_COLUMNS)
    good = runs[(runs["status"] == "ok") & (runs["run_id"] != "ps5_pb1.0_vt3")]
    assert len(good) == 35
    assert good["efficiency"].between(0, 1, inclusive="neither").all()
    assert (good["efficiency_u"] > 0).all() and (good["E_rec_J_u"] > 0).all()
    assert runs.loc[runs["run_id"] == "broken_run", "E_rec_J"].isna().all()
    noflow_row = runs[runs["run_id"] == "ps5_pb1.0_vt3"].iloc[0]
    assert math.isnan(noflow_row["efficiency"]) and noflow_row["E_rec_J"] > 0
    # the tables of the CLI (ingest's Parquet files, CSV at 10 significant digits) hold
    # the values computed here straight from the MCAP files: rel 1e-9 is the CSV's rounding
    by_run = runs.set_index("run_id")
    for rid, res in sample_energy.items():
        for col in ("E_W_J", "E_rec_J", "E_stored_J", "efficiency", "efficiency_u", "n_cycles"):
            assert by_run.loc[rid, col] == pytest.approx(res.run[col], rel=1e-9), (rid, col)
        mine = cycles[cycles["run_id"] == rid].reset_index(drop=True)
        assert len(mine) == len(res.cycles), rid
        for col in ("t_start_s", "t_end_s", "dE_W_J", "E_W_J", "E_rec_J"):
            np.testing.assert_allclose(mine[col], res.cycles[col], rtol=1e-9, err_msg=col)
    assert (good["n_cycles"].between(2, 10)).all()

    table = pd.read_csv(out / "paper_tables.csv")
    assert {"paper", "ours", "difference", "where_ours_differ"} <= set(table.columns)
    t3 = table[table["group"] == "t_3cycles vs supply pressure"]
    assert t3["condition"].tolist() == [f"p_s {ps} bar, p_b 1.0 bar, V_t 4 L" for ps in (5, 6, 7)]
    np.testing.assert_allclose(t3["ours"], T3_SUPPLY_SERIES_S, rtol=0, atol=0.5 * DT_S)
    zero_bar = table[table["condition"].str.contains("p_b 0 bar")]
    assert zero_bar["ours"].isna().all()
    assert "no run at this setting" in zero_bar["where_ours_differ"].iloc[0]
    assert (out / "paper_tables.md").read_text().count("\n|") == len(table) + 2
    for stem in ("fig11_energy_efficiency", "fig11_all_volumes", "tank_pressure_vs_cycle"):
        assert (out / f"{stem}.svg").stat().st_size > 0
        assert (out / f"{stem}.png").stat().st_size > 0
    # deterministic tables: a second run writes the same bytes (figures: pipeline.plotting)
    tables = ("energy_cycles.csv", "energy_runs.csv", "paper_tables.csv", "paper_tables.md")
    before = {name: (out / name).read_bytes() for name in tables}
    args = ["energy", "--runs", str(runs_dir), "--out", str(out), "--quiet", "--no-figures"]
    assert main(args) == 0
    assert {name: (out / name).read_bytes() for name in tables} == before


def test_cli_refuses_a_folder_that_is_not_an_ingest_output(tmp_path, capsys):
    assert main(["energy", "--runs", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 1
    assert "no such folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["energy", "--runs", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 1
    assert "neither runs.csv" in capsys.readouterr().err


def test_csv_export_gives_the_same_energies_as_the_mcap(raw_dir, sample_energy):
    """The logger's CSV export of a run: same energies within their uncertainty."""
    from pipeline import read_run

    csv = energy_of_run(read_run(raw_dir / "csv" / "ps6_pb1.0_vt4.csv")).run
    mcap = sample_energy["ps6_pb1.0_vt4"].run
    for col in ("E_rec_J", "E_stored_J", "E_W_J", "efficiency"):
        # both files hold the same samples to the logger's resolution: far below u
        assert abs(csv[col] - mcap[col]) < 0.01 * mcap[f"{col}_u"], col
    assert csv["n_cycles"] == mcap["n_cycles"] and csv["setting_cycle"] == mcap["setting_cycle"]
