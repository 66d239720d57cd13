"""``eer simulate``: Parquet and bench-format MCAP output, read back by the ingest.

Round-trip tolerances: the MCAP writer rounds to 6 decimals in the written
units (bar gauge, mm, N, L/min ANR), i.e. 0.1 Pa, 1 nm, 1 µN and
1.2e-11 kg/s; far below the sensors' resolution (1e4 Pa, 5 µm, 1.5 N).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.model import OperatingPoint, simulate

P_ATOL = 0.5  # [Pa]
X_ATOL = 1e-8  # [m]
F_ATOL = 1e-5  # [N]
Q_ATOL = 1e-9  # [kg/s]


@pytest.fixture(scope="module")
def mcap_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "sim.mcap"
    assert (
        main(
            [
                "simulate",
                "--quiet",
                "--ps",
                "5",
                "--pb",
                "0.5",
                "--vt",
                "2",
                "--cycles",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


def test_mcap_roundtrip_through_the_ingest(mcap_run):
    from pipeline import read_run

    run = read_run(mcap_run)
    assert "SIMULATION" in run.meta.notes
    assert (
        run.meta.supply_pressure_bar,
        run.meta.critical_pressure_bar,
        run.meta.tank_volume_l,
    ) == (5.0, 0.5, 2.0)
    assert run.gaps == []
    ref = simulate(OperatingPoint(5.0, 0.5, 2.0), cycles=2)
    got = run.data
    assert len(got) == len(ref)
    assert np.allclose(got.t, ref.t, atol=1e-9)
    for col in ("p_a", "p_b", "p_t", "p_s"):
        assert np.allclose(got[col], ref[col], atol=P_ATOL), col
    assert np.allclose(got.x, ref.x, atol=X_ATOL)
    assert np.allclose(got.force, ref.force, atol=F_ATOL)
    assert np.allclose(got.q_supply, ref.q_supply, atol=Q_ATOL)
    assert np.allclose(got.q_tank, ref.q_tank, atol=Q_ATOL)
    for col in ("val1", "val2", "val3"):
        assert (got[col].to_numpy() == ref[col].to_numpy()).all(), col


def test_like_replay_to_parquet(tmp_path):
    from pipeline import read_run
    from pipeline.ingest import load_table

    src = "raw_data/csv/ps5_pb0.5_vt2.csv"
    out = tmp_path / "replay.parquet"
    assert main(["simulate", "--quiet", "--like", src, "--replay", "--out", str(out)]) == 0
    back = load_table(out)
    real = read_run(src)
    assert back.meta.run_id == "ps5_pb0.5_vt2_sim"
    assert "replay" in back.meta.notes and "SIMULATION" in back.meta.notes
    assert np.array_equal(back.data.t.to_numpy(), real.data.t.to_numpy())
    assert (back.data.val2.to_numpy() == real.data.val2.to_numpy()).all()


def test_cli_errors(tmp_path, capsys):
    assert (
        main(["simulate", "--ps", "6", "--pb", "1", "--vt", "4", "--out", str(tmp_path / "x.txt")])
        == 2
    )
    assert "parquet or .mcap" in capsys.readouterr().err
    assert (
        main(
            [
                "simulate",
                "--params",
                "nope-set",
                "--ps",
                "6",
                "--pb",
                "1",
                "--vt",
                "4",
                "--out",
                str(tmp_path / "x.parquet"),
            ]
        )
        == 2
    )
    assert "nope-set" in capsys.readouterr().err
    assert main(["simulate", "--ps", "6", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "--pb" in capsys.readouterr().err
