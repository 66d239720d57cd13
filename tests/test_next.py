"""``eer next``: the greedy D-optimal choice, the targets, bad input, and a real small run.

The parameter file is the committed fit of the sample campaign
(``tests/data/sample_fit.json``: its values, bounds and standard errors) with what an
``eer fit`` params.json adds and that file lacks: a correlation matrix (seeded, positive
definite), ``identified``/``reason`` flags (h_a and V_e not pinned down by the data,
A_sb compensating a model error), a run list and ``fit.residual_model``. The real run
predicts two candidates of a tiny space (one predict and about 20 replays each).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from tests.conftest import SAMPLE_FIT, small_campaign

RUN_IDS = ("ps5_pb0.5_vt2", "ps7_pb1.5_vt5", "ps6_pb1.0_vt4", "ps5_pb1.5_vt5")
TINY = "supply_pressure_bar=5:7:2,critical_pressure_bar=1,tank_volume_l=4"
DATA_REASON = ("profile rises on both sides; its standard error is 55% of its value (above "
               "fit.flags.rel_stderr_max = 0.5): the data do not pin it down")
MODEL_REASON = ("profile rises on both sides; its optimum moves by 0.001 (z = 4) when the "
                "weight of p_a x4: widened by that; it compensates a model error")


#: the regulator model's parameters (the supply stage's, never targets)
SUPPLY_STAGE = ("A_reg", "p_band", "p_main", "A_main", "V_u", "V_s", "dp_reg")


def sample_params() -> dict:
    """sample_fit.json with a covariance, flags, a run list and a residual model."""
    doc = json.loads(SAMPLE_FIT.read_text("utf-8"))
    params = doc["parameters"]
    for n in SUPPLY_STAGE:  # the fixture is a plain parameter set: mark the regulator's
        params[n]["stage"] = "supply"
    free = [n for n, e in params.items() if e.get("vary") and e.get("stage") != "supply"]
    a = np.random.default_rng(0).normal(size=(len(free), len(free))) * 0.3 + np.eye(len(free))
    c = a @ a.T
    d = 1.0 / np.sqrt(np.diag(c))
    doc["correlation"] = {"names": free, "matrix": (c * np.outer(d, d)).tolist()}
    for n in free:
        v, se = params[n]["value"], params[n]["stderr"]
        params[n].update(identified=True, reason="profile rises on both sides",
                         ci_method="profile-likelihood",
                         ci95=[max(v - 1.96 * se, params[n]["min"]),
                               min(v + 1.96 * se, params[n]["max"])])
    params["h_a"].update(identified=False, reason=DATA_REASON)
    params["V_e"].update(identified=False, reason=DATA_REASON)
    params["A_sb"].update(identified=False, reason=MODEL_REASON)
    doc["runs"] = {"fit": list(RUN_IDS), "holdout": [], "failed": []}
    signals = {"x": (5e-6, 1.5e-3, 1.0), "p_a": (1e4, 2e4, 1.0), "p_b": (1e4, 1.8e4, 1.0),
               "p_t": (1e4, 1.2e4, 1.0), "force": (1.5, 1.5, 0.0)}
    doc["fit"] = {
        "status": "success", "success": True, "free": free, "redchi": 0.16,
        "residual_model": {
            "signals": {k: {"sigma": s, "scale": c, "weight": w}
                        for k, (s, c, w) in signals.items()},
            "decimate": 5, "tau": {"x": 60.0, "p_a": 40.0, "p_b": 40.0, "p_t": 80.0},
            "s2": 0.16, "fd": {"rel_step": 1e-3, "abs_floor": 1e-12}, "steps": {},
            "solver": {"rtol": 1e-7, "atol": 1e-9}, "supply": "measured",
        },
    }
    return doc


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """Four runs ingested and the parameter file that lists them."""
    return small_campaign(tmp_path_factory.mktemp("next"), RUN_IDS, sample_params())


def eer_next(campaign, out, *extra, params=None) -> int:
    return main(["next", "--params", str(params or campaign["params"]), "--runs",
                 str(campaign["runs"]), "--out", str(out), "--workers", "1", "--quiet",
                 *extra])


# --- the choice, on a small information problem whose answer is known -------------------
def test_greedy_takes_the_run_that_informs_the_target_through_its_correlation():
    """Two parameters correlated 0.9 in the campaign, the target the first. Run A adds
    10 to the second's information only, run B 0.5 to the target's own. By hand:
    C_00 = (1 + 10) / (11 - 0.81) = 1.0795 after A, 1 / (1.5 - 0.81) = 1.4493 after B,
    from 1 / (1 - 0.81) = 5.263: A wins although it says nothing about the target alone."""
    from pipeline.design.next_choice import gain, greedy, shrink

    info0 = np.array([[1.0, 0.9], [0.9, 1.0]])
    a = np.array([[0.0, 0.0], [0.0, 10.0]])
    b = np.array([[0.5, 0.0], [0.0, 0.0]])
    chosen = greedy(info0, [b, None, a], [0], 2)
    assert [c["index"] for c in chosen] == [2, 0]
    assert chosen[0]["gain"] == pytest.approx(0.5 * np.log(5.2632 / 1.0795), rel=1e-3)
    assert shrink(info0, a, [0])[0] == pytest.approx(np.sqrt(1.0795 / 5.2632), rel=1e-3)
    # the second pick is counted given the first: B after A gains less than B alone
    assert chosen[1]["gain"] < gain(info0, b, [0])
    assert chosen[1]["gain"] == pytest.approx(gain(info0 + a, b, [0]), rel=1e-12)


def test_greedy_never_takes_a_failed_candidate_nor_one_twice():
    from pipeline.design.next_choice import greedy

    info0 = np.eye(3)
    same = np.diag([1.0, 0.0, 0.0])
    out = greedy(info0, [None, same, same], [0, 1], 5)
    assert sorted(c["index"] for c in out) == [1, 2]


def test_reasons_of_a_model_error_only_are_told_apart():
    from pipeline.design.next_plan import classify_reason

    assert classify_reason(MODEL_REASON) == "model-error"
    assert classify_reason(DATA_REASON) == "data"
    # a parameter with both causes can still gain from more runs
    assert classify_reason(DATA_REASON + "; it compensates a model error") == "data"


def test_default_targets_leave_out_the_model_error(campaign):
    from pipeline.design.next_plan import next_problem
    from pipeline.fit_record import fit_record

    pr = next_problem(fit_record(sample_params()))
    assert sorted(pr.targets) == ["V_e", "h_a"]
    assert list(pr.excluded) == ["A_sb"]
    assert "model error" in pr.excluded["A_sb"]
    # the campaign's information is the inverse of the reported covariance (checked on
    # the parameters' standard-error scale, where both are of order 1)
    s = np.diag(pr.stderr)
    assert s @ pr.info @ pr.cov @ np.linalg.inv(s) == pytest.approx(
        np.eye(len(pr.names)), abs=1e-8)


# --- bad input: one line, exit 2, nothing written -----------------------------------------
def _doc_without(key):
    doc = sample_params()
    doc.pop(key)
    return doc


def _doc_target_no_stderr():
    doc = sample_params()
    doc["parameters"]["h_a"]["stderr"] = None
    return doc


@pytest.mark.parametrize(
    ("extra", "doc", "needle"),
    [
        (["--target", "h_aa"], None, "unknown parameter; did you mean h_a?"),
        (["--target", "R"], None, "R: not a free parameter of the rig fit"),
        (["--target", "A_reg"], None, "a supply-stage parameter"),
        ([], _doc_without("correlation"), "no covariance"),
        (["--target", "h_a"], _doc_target_no_stderr(), "h_a: no finite standard error"),
        (["--count", "0"], None, "--count 0: must be 1 or more"),
        (["--count", "3", "--space", TINY], None, "more than the 2 candidates"),
        (["--space", "supply_pressure_bar=12"], None, "outside the valid range [0, 10]"),
        (["--space", "supply_pressure_bar=8"], None, "outside the fitted 5 to 7"),
        (["--space", "suply_pressure_bar=6"], None, "did you mean supply_pressure_bar"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(campaign, tmp_path, capsys, extra, doc, needle):
    params = None
    if doc is not None:
        params = tmp_path / "params.json"
        params.write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "out"
    assert eer_next(campaign, out, *extra, params=params) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("eer next: ")
    assert needle in err
    assert not out.exists()


# --- the exact columns and a real small run ------------------------------------------------
def test_gain_column_equals_forward_differences_of_the_model(campaign):
    """The exact sensor-gain column against forward differences of the replay itself."""
    from pipeline.design.campaign import fit_campaign
    from pipeline.design.evaluate import point_meta
    from pipeline.design.next_info import replay_jacobian
    from pipeline.fit_record import fit_record
    from pipeline.ingest.run import Run
    from pipeline.model import ParameterSet, Simulator
    from pipeline.validate.core import simulate_run

    base = fit_campaign(fit_record(sample_params()), campaign["runs"]).base()
    meta = point_meta({"supply_pressure_bar": 6.0, "critical_pressure_bar": 1.0,
                       "tank_volume_l": 4.0, "load_mass_kg": 30.0}, base, "p")
    pset = ParameterSet.from_file_or_name(str(SAMPLE_FIT))
    import pandas as pd

    pred = simulate_run(Run(data=pd.DataFrame(), meta=meta, source="t"), pset, "predict")
    sim = Simulator.for_run(meta, pred[["t", "val1", "val2", "val3", "p_s"]], "replay",
                            solver={"rtol": 1e-7, "atol": 1e-9}, params=pset, names=["g_pa"])
    rows = np.arange(0, sim.t.size, 5)
    v = np.array([pset.values()["g_pa"]])
    exact = replay_jacobian(sim, ["g_pa"], v, np.array([1.0]), np.array([1.0]), ["p_a", "x"],
                            rows, dict(pset.values()), float(meta.ambient_pressure_pa))
    h = 1e-4
    fd = (sim.run(v + h, ["p_a", "x"])[rows] - sim.run(v, ["p_a", "x"])[rows]) / h
    # the reading is linear in its gain: forward differences are exact to round-off
    # (1e-9 of a 5e5 Pa column over a step of 1e-4)
    assert np.max(np.abs(exact[:, 0, 0] - fd[:, 0])) < 1e-3 * np.max(np.abs(fd[:, 0]))
    assert np.all(exact[:, 1, 0] == 0.0) and np.max(np.abs(fd[:, 1])) < 1e-9


def test_a_real_small_run_writes_the_three_files(campaign, tmp_path):
    out = tmp_path / "next"
    assert eer_next(campaign, out, "--space", TINY, "--count", "2") == 0
    doc = json.loads((out / "next.json").read_text())
    assert set(doc) >= {"points", "targets", "excluded", "why"}
    assert len(doc["points"]) == 2
    factors = {"supply_pressure_bar", "critical_pressure_bar", "tank_volume_l", "load_mass_kg"}
    assert all(set(p) == factors for p in doc["points"])
    assert {p["supply_pressure_bar"] for p in doc["points"]} == {5.0, 7.0}
    assert sorted(doc["targets"]) == ["V_e", "h_a"]
    for t, v in doc["targets"].items():
        assert set(v) == {"ci95_now", "ci95_after"}
        (lo, hi), (alo, ahi) = v["ci95_now"], v["ci95_after"]
        assert lo <= alo <= ahi <= hi, t  # two more runs never widen an interval
        assert ahi - alo < hi - lo, t
    assert list(doc["excluded"]) == ["A_sb"]
    assert "linearised" in doc["why"] and "Model error is not in" in doc["why"]
    import pandas as pd

    table = pd.read_csv(out / "next.csv")
    assert len(table) == 2 and set(table["status"]) == {"ok"}
    assert sorted(table["chosen"]) == [1, 2]
    for col in ("information_gain", "t_3cycles_s", "air_nl_per_cycle", "h_a_ci95_lo",
                "h_a_ci95_hi", "V_e_ci95_lo", "V_e_ci95_hi"):
        assert col in table and table[col].notna().all(), col
    assert (table["information_gain"] > 0).all()
    # each alone shrinks less than both together
    both = doc["targets"]["h_a"]["ci95_after"]
    assert ((table["h_a_ci95_hi"] - table["h_a_ci95_lo"]) > both[1] - both[0]).all()
    page = (out / "next.html").read_text()
    assert "<svg" in page and "ps7_pb1_vt4_m30" in page and "Model error" in page
    # eer report --next DIR: the section from next.json alone
    from pipeline.report.next_section import next_section
    from pipeline.report.render import render_html

    section = next_section(out)
    assert len(section["points"]) == 2 and len(section["targets"]) == 2
    assert any(n.startswith("Not targeted: A_sb") for n in section["notes"])
    html = render_html({"next": section, "runs": []})
    assert 'id="next"' in html and doc["chosen"][0]["point_id"] in html
    assert next_section(out / "nothing-here") is None
