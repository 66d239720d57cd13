"""The model against measured data: replay NRMSE bounds on real sample-campaign runs.

The committed parameter set ``tests/data/sample_fit.json`` (a fit of the sample
campaign) replays four real runs (their logged valve events and supply pressure,
``eer validate --modes replay`` with the committed ``params.yaml``): the corners of
the factorial (5 bar / 0.5 bar / 2 L and 7 bar / 1.5 bar / 5 L), the reference run in
its middle, and ps7_pb0.5_vt4, the run of the campaign the model replays worst (p_a).

Bounds: the NRMSE measured with this code (eer-pipeline of 2026-12-24, MEASURED below,
the same numbers ``benchmarks/fingerprint.py``'s metrics.csv holds) times 1.5, rounded
up to 2 significant digits. The margin lets solver tolerances, a better fit or
another machine's floating point move the numbers; a model, unit or alignment bug
that makes any signal a half worse than today fails. A floor of the best run's error
would say nothing: so each run keeps its own bound.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from pipeline.cli import main

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
PARAMS = ROOT / "tests" / "data" / "sample_fit.json"
SIGNALS = ("x", "p_a", "p_b", "p_t")
MARGIN = 1.5
#: replay NRMSE [-] measured on 2026-12-24 (x, p_a, p_b, p_t)
MEASURED = {
    "ps5_pb0.5_vt2": (0.006141, 0.017250, 0.004690, 0.003658),
    "ps6_pb1.0_vt4": (0.003388, 0.010011, 0.003722, 0.003154),
    "ps7_pb1.5_vt5": (0.003384, 0.009704, 0.003584, 0.003082),
    "ps7_pb0.5_vt4": (0.006437, 0.025893, 0.003734, 0.003316),
}
#: the bounds: MEASURED x MARGIN, rounded up to 2 significant digits
BOUNDS = {
    "ps5_pb0.5_vt2": (0.0093, 0.026, 0.0071, 0.0055),
    "ps6_pb1.0_vt4": (0.0051, 0.016, 0.0056, 0.0048),
    "ps7_pb1.5_vt5": (0.0051, 0.015, 0.0054, 0.0047),
    "ps7_pb0.5_vt4": (0.0097, 0.039, 0.0057, 0.0050),
}


@pytest.fixture(scope="module")
def replay(tmp_path_factory) -> pd.DataFrame:
    tmp = tmp_path_factory.mktemp("accuracy")
    runs = tmp / "runs"
    runs.mkdir()
    for run_id in MEASURED:
        (runs / f"{run_id}.mcap").symlink_to(RAW / f"{run_id}.mcap")
    out = tmp / "metrics.csv"
    argv = ["validate", "-q", "--runs", str(runs), "--params", str(PARAMS)]
    argv += ["--config", str(ROOT / "params.yaml"), "--modes", "replay", "--traces", "none"]
    assert main([*argv, "--workers", "2", "--out", str(out)]) == 0
    return pd.read_csv(out).set_index("run_id")


def test_bounds_are_the_measured_values_with_the_margin():
    for run_id, measured in MEASURED.items():
        for s, m, b in zip(SIGNALS, measured, BOUNDS[run_id], strict=True):
            assert MARGIN * m <= b <= 1.1 * MARGIN * m, (run_id, s)


@pytest.mark.parametrize("run_id", sorted(MEASURED))
def test_replay_nrmse_of_real_runs_is_within_its_bound(replay, run_id):
    row = replay.loc[run_id]
    assert row["status"] == "ok", row["error"]
    got = {s: float(row[f"nrmse_{s}"]) for s in SIGNALS}
    for s, bound in zip(SIGNALS, BOUNDS[run_id], strict=True):
        assert got[s] <= bound, (run_id, s, got[s], bound)
