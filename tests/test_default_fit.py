"""The default fit's path on a real campaign, small: ``eer fit`` through the command line,
with the packaged defaults (the direct identification held, the force channel in, the
cylinder's bounds), on three sample runs with four free parameters.

What a regression of the default path would break: the fit must run the identification
itself when its folder is missing (and write it), hold every measured parameter at the
value identify.json gives pooled over the fit runs (checked against
:func:`pipeline.identify.identification.pooled`, not against what the fit wrote), take
the friction curve from the identified law, give each parameter its source, converge by
its tolerances (``fit.status`` success) and lower the cost it started from.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml

RUNS = ("ps5_pb1.0_vt3", "ps6_pb0.5_vt4", "ps7_pb1.5_vt2")
FREE = {  # flow areas and dead volumes: what the pressures' rise and fall pin down
    "A_sa": {"min": 2.0e-6, "max": 3.0e-4, "log": True},
    "A_sb": {"min": 2.0e-6, "max": 3.0e-4, "log": True},
    "V0_a": {"min": 1.0e-5, "max": 2.0e-4, "log": True},
    "V0_b": {"min": 1.0e-5, "max": 2.0e-4, "log": True},
}


@pytest.fixture(scope="module")
def small_fit(ingested_campaign, tmp_path_factory):
    from pipeline.cli import main

    tmp = tmp_path_factory.mktemp("default_fit")
    runs = tmp / "runs"
    runs.mkdir()
    for r in RUNS:
        shutil.copy(ingested_campaign / f"{r}.parquet", runs / f"{r}.parquet")
    table = (ingested_campaign / "runs.csv").read_text().splitlines()
    (runs / "runs.csv").write_text(
        "\n".join([table[0], *(ln for ln in table[1:] if ln.split(",")[0] in RUNS)]) + "\n"
    )
    for side in ("runs.json",):
        if (ingested_campaign / side).exists():
            shutil.copy(ingested_campaign / side, runs / side)
    config = tmp / "params.yaml"
    config.write_text(yaml.safe_dump({"fit": {
        "free": FREE,
        "multistart": {"n_starts": 2, "n_local": 1, "local_max_nfev": 3, "screen_runs": 2,
                       "screen_cycles": 1, "chains": 1},
        "local": {"subset_runs": 0},  # the default budget, max_nfev 40
        "uncertainty": {"bootstrap": 20, "boundary_noise": 0},
        "profile": {"enabled": False},
        "consistency": {"enabled": False},
        "supply_stage": {"enabled": False},
        "holdout": "none",
    }}))
    ident = tmp / "identify"
    out = tmp / "fit" / "params.json"
    code = main(["fit", "--runs", str(runs), "--identify", str(ident), "--config",
                 str(config), "--out", str(out), "--quiet"])
    return code, json.loads(out.read_text()), ident


def test_the_fit_identifies_first_and_holds_what_was_measured(small_fit):
    from pipeline.identify.identification import pooled
    from pipeline.identify.record import read_identify

    code, doc, ident = small_fit
    assert code == 0
    ident_doc = read_identify(ident)  # written by the fit itself: the folder was missing
    assert sorted(ident_doc["run_ids"]) == sorted(RUNS)
    measured = pooled(ident_doc, doc["runs"]["fit"])["quantities"]
    par = doc["parameters"]
    held = set(measured) & {"g_pa", "g_pb", "m_p", "h_t", "f_s", "f_c", "beta", "mu", "u_s"}
    assert {"g_pa", "g_pb", "m_p", "h_t", "f_s", "f_c"} <= held
    for name in sorted(held):
        assert par[name]["source"] == "direct", name
        assert par[name]["value"] == pytest.approx(measured[name]["value"], rel=1e-12), name
        lo, hi = par[name]["ci95"]
        se = measured[name]["stderr"]
        assert lo == pytest.approx(par[name]["value"] - 1.96 * se, rel=1e-3, abs=1e-12)
        assert hi == pytest.approx(par[name]["value"] + 1.96 * se, rel=1e-3, abs=1e-12)
    assert sorted(doc["fit"]["free"]) == sorted(FREE)
    assert all(par[n]["source"] == "fit" for n in FREE)
    assert par["d_v1"]["source"] == "held" and par["d_v1"]["identified"] is False


def test_the_default_fit_converges_and_takes_its_curve_from_the_law(small_fit):
    from pipeline.identify.friction_law import law_band
    from pipeline.identify.identification import pooled
    from pipeline.identify.record import read_identify

    _code, doc, ident = small_fit
    assert doc["fit"]["status"] == "success", doc["fit"].get("message")
    history = [c for c in doc["fit"]["cost_history"] if c is not None]
    assert history[-1] < history[0]
    ident_doc = read_identify(ident)
    law = pooled(ident_doc, doc["runs"]["fit"])["friction"]["law"]
    rows = {round(r["v_m_s"], 6): r for r in doc["friction_curve"]}
    for want in law_band([0.05, 0.1, 0.2, 0.4], law, ident_doc["model"]["law_fixed"]):
        got = rows[round(want["v_m_s"], 6)]
        assert np.allclose([got["force_n"], got["lo_n"], got["hi_n"]],
                           [want["force_n"], want["lo_n"], want["hi_n"]], rtol=1e-9)
