"""``eer design``: predictions equal validate's, Pareto flags, recommendation, bad input, HTML.

The parameter file of most of these tests is fit-free: the packaged ``yu2021-table1`` set
with a run list and a made-up uncertainty on three parameters (so the draws have
something to draw), written as a params.json. That exercises every path of the design
without a calibration. One test designs with the committed fit of the sample campaign
(``tests/data/sample_fit.json``) and holds its predictions to the measured runs.
Simulations with this set are short (about 2 s of rig time), so a handful of points
with two draws each keep the module at about 20 s.
"""

from __future__ import annotations

import json
import re
import subprocess
import tempfile

import numpy as np
import pandas as pd
import pytest
from cdp import HEADLESS_FLAGS, chromium_path

from pipeline.cli import main
from tests.conftest import PREDICT_T3_ERR_PCT, SAMPLE_FIT, small_campaign

#: runs of the small campaign: the corners and the centre of p_s x p_b x V_t
RUN_IDS = ("ps5_pb0.5_vt2", "ps7_pb1.5_vt5", "ps6_pb1.0_vt4", "ps5_pb1.5_vt5")
#: CSV files are written with 6 significant digits (float_format %.6g): two values from
#: the same computation, each rounded so, differ by at most one unit in the 6th digit
CSV_RTOL = 1e-5
#: the measured runs at corners of the 2 x 2 x 2 space (p_s [bar], p_b [bar], V_t [L]):
#: t_3cycles [s], efficiency and its standard uncertainty [-], cycles the bench ran,
#: cycle in which the tank reached its setting; ``eer energy`` on raw_data/, 2026-12-25
MEASURED_CORNERS = {
    (5.0, 0.5, 2.0): (6.492, 0.31446, 0.01340, 4, 3),  # ps5_pb0.5_vt2 (held out of the fit)
    (7.0, 1.5, 5.0): (5.174, 0.42662, 0.01711, 7, 6),  # ps7_pb1.5_vt5
    (5.0, 1.5, 5.0): (5.215, 0.42638, 0.01874, 6, 5),  # ps5_pb1.5_vt5
}
CORNERS = "supply_pressure_bar=5:7:2,critical_pressure_bar=0.5:1.5:1,tank_volume_l=2:5:3"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """Four runs ingested, and a fit-free params.json that lists them as the fit's runs."""
    from pipeline.model import ParameterSet

    doc = ParameterSet.named("yu2021-table1").to_dict()
    made_up = {"h_t": 0.1, "f_c": 0.1, "A_bo": 0.05}  # relative stderr
    for name, entry in doc["parameters"].items():
        entry["vary"] = name in made_up
        if name in made_up:
            entry["stderr"] = made_up[name] * entry["value"]
    doc["correlation"] = {
        "names": list(made_up),
        "matrix": [[1.0, 0.5, 0.0], [0.5, 1.0, -0.3], [0.0, -0.3, 1.0]],
    }
    doc["runs"] = {"fit": list(RUN_IDS), "holdout": []}
    return small_campaign(tmp_path_factory.mktemp("design"), RUN_IDS, doc)


def design(campaign, out, *extra) -> int:
    """``eer design`` on the small campaign, one worker, quiet."""
    argv = [
        "design",
        "--quiet",
        "--params",
        str(campaign["params"]),
        "--runs",
        str(campaign["runs"]),
        "--out",
        str(out),
        "--workers",
        "1",
        *extra,
    ]
    return main(argv)


@pytest.fixture(scope="module")
def corners(campaign):
    """A design at the campaign's own operating points (2 x 2 x 2 corners), 2 draws."""
    out = campaign["root"] / "corners"
    status = design(
        campaign,
        out,
        "--space",
        CORNERS,
        "--samples",
        "2",
        "--constraint",
        "t_3cycles_s<=1.9",
    )
    assert status == 0
    return out


def test_predictions_equal_eer_validate_predict_mode(campaign, corners, tmp_path):
    """At measured operating points the design's numbers are validate's predict-mode ones.

    Both come from one code path (``simulate_run`` in predict mode, then cycles and the
    energy balance), so they may differ only by the CSV files' 6-digit rounding.
    ``setting_cycle`` is validate's ``cycles_to_setting_sim`` (the cycle in which the
    setting was reached: one definition, ``pipeline.energy.balance.setting_cycle``).
    """
    metrics = tmp_path / "metrics.csv"
    assert (
        main(
            [
                "validate",
                "--quiet",
                "--params",
                str(campaign["params"]),
                "--runs",
                str(campaign["runs"]),
                "--out",
                str(metrics),
                "--modes",
                "predict",
                "--traces",
                "none",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    val = pd.read_csv(metrics)
    des = pd.read_csv(corners / "design.csv")
    key = ["supply_pressure_bar", "critical_pressure_bar", "tank_volume_l"]
    both = val.merge(des, on=key, how="inner")
    assert len(both) == 3  # three of the four runs lie on the 2 x 2 x 2 corners
    for v, d in (
        ("t_3cycles_sim_s", "t_3cycles_s"),
        ("efficiency_sim", "efficiency"),
        ("cycles_to_setting_sim", "setting_cycle"),
        ("n_cycles_sim", "n_cycles"),
    ):
        np.testing.assert_allclose(both[d], both[v], rtol=CSV_RTOL, err_msg=d)
    assert both["efficiency"].between(0.05, 0.95).all()


def test_design_on_the_real_fit_meets_the_measured_runs(campaign, tmp_path):
    """``eer design`` with the committed fit of the sample campaign, at the corners where
    the bench ran: the three-cycle time within predict mode's bound
    (``PREDICT_T3_ERR_PCT``), the efficiency within one standard uncertainty of the
    measured one (measured on 2026-12-25, b1fe965: the prediction 0.004-0.006 above it,
    a third of that), the cycle counts exact."""
    out = tmp_path / "real"
    argv = ["design", "--quiet", "--params", str(SAMPLE_FIT), "--runs", str(campaign["runs"])]
    argv += ["--out", str(out), "--workers", "1", "--space", CORNERS, "--samples", "0"]
    assert main(argv) == 0
    key = ["supply_pressure_bar", "critical_pressure_bar", "tank_volume_l"]
    des = pd.read_csv(out / "design.csv").set_index(key)
    assert len(des) == 8 and (des["status"] == "ok").all()
    for point, (t3, eff, eff_u, n_cycles, setting) in MEASURED_CORNERS.items():
        row = des.loc[point]
        err = 100.0 * (row["t_3cycles_s"] - t3) / t3
        assert abs(err) <= PREDICT_T3_ERR_PCT, (point, row["t_3cycles_s"], t3)
        assert abs(row["efficiency"] - eff) <= eff_u, (point, row["efficiency"], eff)
        assert (row["n_cycles"], row["setting_cycle"]) == (n_cycles, setting), point


def test_design_table_bands_and_files(corners):
    """Every predicted column has its band around it; all the files are there."""
    from pipeline.design.cli import OUTPUTS
    from pipeline.design.evaluate import OUTCOMES

    assert sorted(p.name for p in corners.iterdir()) == sorted(OUTPUTS)
    des = pd.read_csv(corners / "design.csv")
    assert len(des) == 8 and (des["status"] == "ok").all() and (des["n_draws"] == 2).all()
    for c in OUTCOMES:
        assert {f"{c}_lo", f"{c}_hi"} <= set(des.columns)
    # the made-up 10 % stderr on h_t and f_c moves the energies: bands have width
    assert (des["E_rec_J_hi"] > des["E_rec_J_lo"]).all()
    # air per cycle in normal litres is the mass over the ANR density (ISO 8778: 1.185)
    np.testing.assert_allclose(
        des["air_nl_per_cycle"],
        des["air_kg_per_cycle"] / 1.185 * 1e3,
        rtol=CSV_RTOL,
    )
    rec = json.loads((corners / "recommendation.json").read_text())
    assert set(rec) >= {"point", "predicted", "objective", "constraints", "why"}
    assert rec["objective"] == "maximize efficiency" and rec["constraints"] == ["t_3cycles_s<=1.9"]
    feas = des[des["t_3cycles_s"] <= 1.9]
    best = feas.loc[feas["efficiency"].idxmax()]
    assert rec["point"] == {
        k: float(best[k]) for k in ("supply_pressure_bar", "critical_pressure_bar", "tank_volume_l")
    }
    assert "of 2 parameter draws" in rec["why"]


def test_pareto_flags_on_a_hand_made_table():
    """Written down by hand: (efficiency up, t_3cycles down) with a tie, a failure, a NaN."""
    from pipeline.design.pareto import pareto_mask

    frame = pd.DataFrame(
        {
            "efficiency": [0.50, 0.45, 0.40, 0.50, 0.30, 0.60, 0.55, np.nan],
            "t_3cycles_s": [5.0, 4.8, 4.9, 5.0, 4.0, 6.0, 5.5, 3.0],
            "status": ["ok"] * 5 + ["failed", "ok", "ok"],
        }
    )
    # 0 and 3 tie (both on the front); 1 beats 2; 4 fastest; 5 failed (never on it);
    # 6 most efficient of the valid ones; 7 has no efficiency
    expected = [True, True, False, True, True, False, True, False]
    assert pareto_mask(frame).tolist() == expected


def test_a_constraint_no_point_meets_says_so(campaign, tmp_path, capsys):
    """Exit 1 with the reachable value named; design.csv is written, the recommendation says why."""
    out = tmp_path / "none"
    status = design(
        campaign,
        out,
        "--space",
        "supply_pressure_bar=6,critical_pressure_bar=1,tank_volume_l=2:3:1",
        "--samples",
        "0",
        "--constraint",
        "t_3cycles_s<=0.5",
    )
    err = capsys.readouterr().err
    assert status == 1
    assert re.search(
        r"no point of the 2 \(2 simulated\) meets t_3cycles_s<=0.5: the smallest "
        r"t_3cycles_s is [\d.]+ \(ps6_pb1_vt",
        err,
    ), err
    rec = json.loads((out / "recommendation.json").read_text())
    assert rec["point"] is None and "t_3cycles_s<=0.5" in rec["why"]
    assert len(pd.read_csv(out / "design.csv")) == 2


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--maximize", "efficency"], "unknown column 'efficency'; did you mean efficiency?"),
        (
            ["--constraint", "t_3cycle_s<=5"],
            "unknown column 't_3cycle_s'; did you mean t_3cycles_s?",
        ),
        (["--constraint", "t_3cycles_s<5"], "expected COL<=VALUE or COL>=VALUE"),
        (
            ["--space", "tank_volume=2:5:1"],
            "unknown factor 'tank_volume'; did you mean tank_volume_l?",
        ),
        (["--space", "tank_volume_l=5:2:1"], "stop 2 is below start 5"),
        (["--space", "tank_volume_l=2:5"], "expected start:stop:step"),
        (
            ["--space", "supply_pressure_bar=6:8:1"],
            "supply_pressure_bar 8 outside the fitted 5 to 7",
        ),
        (["--load", "40"], "load_mass_kg 40 outside the fitted 30 to 30"),
        (["--draw-rtol", "0"], "--draw-rtol 0.0: must be a positive number"),
        (["--draw-atol", "nan"], "--draw-atol nan: must be a positive number"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_output(campaign, tmp_path, capsys, extra, message):
    out = tmp_path / "bad"
    assert design(campaign, out, *extra) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_extrapolate_marks_the_rows_outside_the_fitted_range(campaign, tmp_path):
    out = tmp_path / "extra"
    assert (
        design(
            campaign,
            out,
            "--extrapolate",
            "--samples",
            "0",
            "--space",
            "supply_pressure_bar=7:8:1,critical_pressure_bar=1,tank_volume_l=4",
        )
        == 0
    )
    des = pd.read_csv(out / "design.csv").set_index("supply_pressure_bar")
    assert des["extrapolated"].to_dict() == {7.0: False, 8.0: True}


def test_default_space_is_the_fitted_campaign_refined_to_100_points():
    """Sample campaign's values: 5/6/7 bar, 0.5/1/1.5 bar, 2-5 L -> 5 x 5 x 4 levels."""
    from types import SimpleNamespace

    from pipeline.design.campaign import Campaign
    from pipeline.design.space import default_levels

    metas = tuple(
        SimpleNamespace(
            supply_pressure_bar=ps,
            critical_pressure_bar=pb,
            tank_volume_l=vt,
            load_mass_kg=30.0,
            ambient_pressure_pa=101e3,
            ambient_temperature_k=293.0,
            bore_mm=63.0,
            rod_mm=20.0,
            stroke_mm=200.0,
            rig="r",
        )
        for ps in (5.0, 6.0, 7.0)
        for pb in (0.5, 1.0, 1.5)
        for vt in (2.0, 3.0, 4.0, 5.0)
    )
    lv = default_levels(Campaign(metas, "test"))
    assert lv["supply_pressure_bar"].tolist() == [5.0, 5.5, 6.0, 6.5, 7.0]
    assert lv["critical_pressure_bar"].tolist() == [0.5, 0.75, 1.0, 1.25, 1.5]
    assert lv["tank_volume_l"].tolist() == [2.0, 3.0, 4.0, 5.0]
    assert lv["load_mass_kg"].tolist() == [30.0]


def test_draws_keep_the_correlation_use_ci95_and_stay_in_bounds():
    """4000 draws: correlation within 4 standard errors (1/sqrt(n) = 0.016), a ci95's
    asymmetry reproduced, every draw inside the bounds, same seed same draws."""
    from pipeline.design.draws import draw_sets, fit_uncertainty

    record = {
        "parameters": {
            "a": {"value": 1.0, "vary": True, "stderr": 0.1, "min": 0.0, "max": 10.0},
            "b": {"value": 2.0, "vary": True, "stderr": 0.2, "min": 0.0, "max": 10.0},
            "c": {
                "value": 1.0,
                "vary": True,
                "stderr": 0.5,
                "ci95": [0.9, 3.0],
                "min": 0.95,
                "max": 10.0,
            },
            "d": {"value": 1.0, "vary": True, "stderr": 5.0},  # not identified, no correlation
        },
        "correlation": {"names": ["a", "b", "c"], "matrix": [[1, 0.8, 0], [0.8, 1, 0], [0, 0, 1]]},
    }
    unc = fit_uncertainty(record)
    assert unc.names == ("a", "b", "c") and "d" in unc.held and unc.method["c"] == "ci95"
    sets = draw_sets(unc, 4000, seed=3)
    x = np.array([[s["a"], s["b"], s["c"]] for s in sets])
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1] - 0.8) < 4 * 0.016
    assert abs(np.std(x[:, 0]) - 0.1) < 0.1 * 4 / np.sqrt(2 * 4000)
    # c: 97.5 % quantile at the ci95's upper end 3.0 (sigma above 2/1.96), lower side clipped
    assert abs(np.quantile(x[:, 2], 0.975) - 3.0) < 0.1
    assert x[:, 2].min() >= 0.95
    assert draw_sets(unc, 5, seed=3) == sets[:5]


def test_an_unsure_choice_says_so():
    """Two points swap places in half of the draws: `why` calls the choice unsure."""
    from pipeline.design.evaluate import OUTCOMES
    from pipeline.design.recommend import recommend

    cols = list(OUTCOMES)
    frame = pd.DataFrame(
        {
            "point_id": ["a", "b", "c"],
            "supply_pressure_bar": [5.0, 6.0, 7.0],
            "critical_pressure_bar": 1.0,
            "tank_volume_l": 4.0,
            "load_mass_kg": 30.0,
            "status": "ok",
            "extrapolated": False,
        }
    )
    draws = np.full((3, 4, len(cols)), 1.0)
    e = cols.index("efficiency")
    draws[:, :, e] = [[0.50, 0.40, 0.50, 0.40], [0.45, 0.45, 0.45, 0.45], [0.1, 0.1, 0.1, 0.1]]
    for c in cols:
        frame[c] = draws[:, :, cols.index(c)].mean(axis=1) + (0.01 if c == "efficiency" else 0)
        frame[f"{c}_lo"] = draws[:, :, cols.index(c)].min(axis=1)
        frame[f"{c}_hi"] = draws[:, :, cols.index(c)].max(axis=1)
    frame.loc[0, "efficiency"] = 0.46  # a is best at nominal
    rec = recommend(frame, draws)
    assert rec["point_id"] == "a"
    assert "unsure" in rec["why"] and "only 2 of 4" in rec["why"]
    assert rec["alternatives"][0]["point_id"] == "b"


def test_html_renders_in_chromium_with_its_points(corners):
    """Plotly draws one marker per point in the Pareto scatter and in each of the six
    objective-over-factor views, plus the ring of the recommended point. Without
    Chromium the test fails (``make test`` installs it), it does not skip."""
    chromium = chromium_path()
    assert chromium, "chromium is not installed (apt-get install -y chromium)"
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run(
            [
                chromium,
                *HEADLESS_FLAGS,
                f"--user-data-dir={profile}",
                "--virtual-time-budget=10000",
                "--dump-dom",
                (corners / "design.html").resolve().as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        ).stdout
    n = 8
    points = len(re.findall(r'<path class="point[" ]', dom))
    assert points == n * (1 + 2 * 3) + 1, points
    assert "Pareto front" in dom and "plotly" in dom


def test_report_section_shows_the_stored_design(corners):
    """`eer report`'s design section: the stored pareto.png, the pick, one row per front point."""
    from pipeline.report.render import render_html
    from pipeline.report.sections import design_section

    section = design_section(corners)
    des = pd.read_csv(corners / "design.csv")
    rec = json.loads((corners / "recommendation.json").read_text())
    assert len(section["front"]) == int(des["pareto"].sum()) >= 1
    assert section["figure"]["uri"].startswith("data:image/png;base64,")
    html = render_html({"design": section, "runs": []})
    assert 'id="design"' in html and f"Recommended: {rec['point_id']}" in html
    assert design_section(corners / "nothing-here") is None


def test_ctrl_c_leaves_no_output(campaign, tmp_path, monkeypatch):
    """An interrupt in the middle of the points: exit 130, the folder is not created."""
    from pipeline.design import evaluate

    real, calls = evaluate.predict, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(evaluate, "predict", interrupted)
    out = tmp_path / "interrupted"
    assert (
        design(
            campaign,
            out,
            "--samples",
            "0",
            "--space",
            "supply_pressure_bar=5:7:1,critical_pressure_bar=1,tank_volume_l=4",
        )
        == 130
    )
    assert not out.exists()


def test_nsga2_search_proposes_settings_on_the_step_grid(campaign, tmp_path):
    """pymoo's NSGA-II over the box: the final population, rounded to the SPEC's steps."""
    out = tmp_path / "nsga2"
    assert (
        design(
            campaign,
            out,
            "--search",
            "nsga2",
            "--population",
            "4",
            "--generations",
            "2",
            "--samples",
            "0",
            "--space",
            "supply_pressure_bar=5:7:0.5,critical_pressure_bar=1,tank_volume_l=2:5:0.5",
        )
        == 0
    )
    des = pd.read_csv(out / "design.csv")
    assert 1 <= len(des) <= 4 and (des["status"] == "ok").all()
    for col, lo, step in (("supply_pressure_bar", 5.0, 0.5), ("tank_volume_l", 2.0, 0.5)):
        k = (des[col] - lo) / step
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert des["pareto"].any()


def test_reuse_recommends_again_without_simulating(corners, tmp_path, monkeypatch):
    """--reuse: new constraints on an earlier design's stored predictions, no simulation."""
    from pipeline.design import evaluate

    def no_simulation(*args, **kwargs):
        raise AssertionError("--reuse must not simulate")

    monkeypatch.setattr(evaluate, "predict", no_simulation)
    out = tmp_path / "again"
    assert (
        main(
            [
                "design",
                "--quiet",
                "--reuse",
                str(corners),
                "--out",
                str(out),
                "--minimize",
                "air_nl_per_cycle",
                "--constraint",
                "efficiency>=0.3",
            ]
        )
        == 0
    )
    des = pd.read_csv(corners / "design.csv")
    rec = json.loads((out / "recommendation.json").read_text())
    feas = des[des["efficiency"] >= 0.3]
    assert rec["point_id"] == feas.loc[feas["air_nl_per_cycle"].idxmin(), "point_id"]
    assert rec["objective"] == "minimize air_nl_per_cycle"
    again = pd.read_csv(out / "design.csv")
    assert again["pareto"].tolist() == des["pareto"].tolist()


def test_a_point_the_model_cannot_simulate_is_a_row_and_the_others_go_on(
    campaign, tmp_path, monkeypatch
):
    """The kernel's failure (here its status "did not end within max_duration_s", raised
    as the ModelError ``Simulator.frame`` raises) at one point: that point is a row with
    ``status`` failed and the message, the other points are predicted and recommended."""
    from pipeline.design import evaluate
    from pipeline.errors import ModelError

    real = evaluate.predict

    def failing_at_7_bar(meta, params, solver=None, controller=None):
        if meta.supply_pressure_bar == 7.0:
            raise ModelError(f"simulation of {meta.run_id} failed at t = 60.000 s: max duration")
        return real(meta, params, solver, controller)

    monkeypatch.setattr(evaluate, "predict", failing_at_7_bar)
    out = tmp_path / "d"
    space = "supply_pressure_bar=5:7:2,critical_pressure_bar=1.0,tank_volume_l=4"
    assert design(campaign, out, "--space", space, "--samples", "2") == 0
    des = pd.read_csv(out / "design.csv")
    assert len(des) == 2
    bad, good = des[des["supply_pressure_bar"] == 7.0], des[des["supply_pressure_bar"] == 5.0]
    assert bad["status"].tolist() == ["failed"] and good["status"].tolist() == ["ok"]
    assert "ps7_pb1_vt4" in bad["error"].iloc[0] and "max duration" in bad["error"].iloc[0]
    assert np.isnan(bad["efficiency"].iloc[0]) and np.isfinite(good["efficiency"].iloc[0])
    assert not bool(bad["pareto"].iloc[0])
    rec = json.loads((out / "recommendation.json").read_text())
    assert rec["point"]["supply_pressure_bar"] == 5.0
