"""Validation metrics and ``eer validate`` on the real sample campaign.

Expected values are written down from the construction, not computed by the code under
test: a copy of a measured run shifted by SHIFT_S has zero shape error (cycle-aligned
NRMSE 0) but a large pointwise error; the same run stretched in time by 1 % has a
three-cycle time error of exactly 1 %.

Tolerances:
* ALIGN_TOL = 1e-9: cycle-aligned NRMSE of an exactly shifted copy (interpolation at
  shifted sample times is exact up to float rounding of t).
* the pointwise NRMSE of p_a under a 20 ms shift must exceed 5 %: chamber pressures jump
  by ~6 bar within ~20 ms at every switch, measured range ~6 bar.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cycles import find_cycles
from pipeline.ingest import read_run
from pipeline.validate.core import COLUMNS
from pipeline.validate.metrics import run_metrics

RAW = Path(__file__).resolve().parents[1] / "raw_data"
SHIFT_S = 0.020
ALIGN_TOL = 1e-9


@pytest.fixture(scope="module")
def measured():
    return read_run(RAW / "ps6_pb1.0_vt4.mcap")


def _metrics(run, sim):
    return run_metrics(run.data, sim, find_cycles(run.data), find_cycles(sim))


def test_cycle_alignment_separates_drift_from_shape(measured):
    sim = measured.data.copy()
    sim["t"] = sim["t"] + SHIFT_S
    m = _metrics(measured, sim)
    for s in ("x", "p_a", "p_b", "p_t"):
        assert m[f"nrmse_cyc_{s}"] < ALIGN_TOL, s
    assert m["nrmse_p_a"] > 0.05 and m["nrmse_p_b"] > 0.05
    assert m["t_3cycles_err_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["cycles_to_setting_sim"] == m["cycles_to_setting_exp"] == 5.0
    assert m["p_t_end_err_bar"] == pytest.approx(0.0, abs=1e-12)


def test_three_cycle_time_error_of_a_stretched_run_is_one_percent(measured):
    sim = measured.data.copy()
    sim["t"] = sim["t"] * 1.01
    m = _metrics(measured, sim)
    assert m["t_3cycles_err_pct"] == pytest.approx(1.0, abs=1e-6)
    # a pressure offset of 0.1 bar on p_t is 0.1 bar at the end
    sim = measured.data.copy()
    sim["p_t"] = sim["p_t"] + 1e4
    m = _metrics(measured, sim)
    assert m["p_t_end_err_bar"] == pytest.approx(0.1, abs=1e-9)
    rng = measured.data["p_t"].max() - measured.data["p_t"].min()
    assert m["nrmse_p_t"] == pytest.approx(1e4 / rng, rel=1e-9)


def test_eer_validate_writes_the_contract_columns_and_summary(tmp_path, monkeypatch):
    from pipeline.cli import main
    from pipeline.model import ParameterSet

    runs = tmp_path / "runs"
    runs.mkdir()
    for run_id in ("ps5_pb1.5_vt2", "ps7_pb1.0_vt2"):
        shutil.copy(RAW / f"{run_id}.mcap", runs)
    params = tmp_path / "params.json"
    ParameterSet.named().save(params)
    out = tmp_path / "val" / "metrics.csv"
    monkeypatch.chdir(tmp_path)
    status = main(
        [
            "validate",
            "--runs",
            str(runs),
            "--params",
            str(params),
            "--out",
            str(out),
            "--holdout",
            "ps7_pb1.0_vt2",
            "--workers",
            "1",
            "--plots",
            "none",  # no figures, not a folder ./none
            "--quiet",
        ]
    )
    assert status == 0
    assert not (tmp_path / "none").exists()
    frame = pd.read_csv(out)
    assert tuple(frame.columns[: len(COLUMNS)]) == COLUMNS
    assert len(frame) == 4 and set(frame["mode"]) == {"replay", "predict"}
    assert (frame["status"] == "ok").all()
    assert set(frame.loc[frame.run_id == "ps7_pb1.0_vt2", "split"]) == {"holdout"}
    for c in COLUMNS[3:11]:
        assert np.isfinite(frame[c]).all(), c
    # each replay row's NRMSE, recomputed here from the trace eer validate stored
    # (sim/<run>.replay.parquet, float32, on the measured time base) and the measured
    # run: RMSE / (max - min) of the measurement. rel 1e-4: metrics.csv keeps 6 digits
    # and the float32 trace 7; a row of the wrong run, mode or signal is off by far more.
    for row in frame[frame["mode"] == "replay"].itertuples():
        sim = pd.read_parquet(tmp_path / "val" / "sim" / f"{row.run_id}.replay.parquet")
        real = read_run(RAW / f"{row.run_id}.mcap").data
        assert np.array_equal(sim["t"].to_numpy(), real["t"].to_numpy()), row.run_id
        for s in ("x", "p_a", "p_b", "p_t"):
            m, y = real[s].to_numpy(float), sim[s].to_numpy(float)
            ok = np.isfinite(m) & np.isfinite(y)
            expected = np.sqrt(np.mean((y[ok] - m[ok]) ** 2)) / (np.nanmax(m) - np.nanmin(m))
            assert getattr(row, f"nrmse_{s}") == pytest.approx(expected, rel=1e-4), (row, s)
    # read off the valve logs: Val1 released mid-stroke in cycle 2 (ps5) and 3 (ps7)
    exp = dict(zip(frame["run_id"], frame["cycles_to_setting_exp"], strict=True))
    assert exp == {"ps5_pb1.5_vt2": 2.0, "ps7_pb1.0_vt2": 3.0}
    summary = json.loads((tmp_path / "val" / "metrics.summary.json").read_text())
    assert set(summary) == {"replay", "predict"}
    assert summary["replay"]["holdout"]["n_runs"] == 1
    # the summary's median over the one fit run is that run's row of metrics.csv
    fit_replay = frame[(frame["mode"] == "replay") & (frame["split"] == "fit")]
    assert len(fit_replay) == 1
    assert summary["replay"]["fit"]["nrmse_p_t"]["median"] == pytest.approx(
        float(fit_replay["nrmse_p_t"].iloc[0]), rel=1e-5  # the CSV keeps 6 digits
    )
