"""The trust stage's checks of the fitted gains and friction against the force sensor
(pipeline.calibrate.direct_checks).

The truth is known on a simulated rig: two operating points predicted by the model with
a known friction law, and pressure sensors with known gain errors and zero offsets
applied to the readings (reading = p_amb + (1 + g) (p - p_amb) + o) plus noise like the
bench's. The checks see only the readings (x, force, p_a, p_b), as on a bench. On the sample campaign the
real fit's friction curve (tests/data/sample_fit.json) is compared with the real map.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import RAW, SAMPLE_FIT

from pipeline.calibrate import direct_checks
from pipeline.calibrate.friction_curve import FRICTION_PARAMETERS, friction_magnitude
from pipeline.calibrate.trust.verdicts import Trust, Verdict

#: Friction law and sensor gains of the simulated rig.
TRUTH = {
    "f_s": 95.0, "f_c": 55.0, "beta": 60.0, "mu": 25.0, "u_s": 0.02, "m_p": 1.4,
    "A_ae": 6e-6, "A_sa": 3e-5, "A_sb": 3e-5, "A_reg": 3e-5, "A_bo": 5e-6, "A_eo": 3e-5,
}  # fmt: skip
GAINS = {"g_pa": 0.008, "g_pb": -0.005}
#: zero offsets of the rig's pressure readings [Pa]: 3 and 2 kPa are 9 and 6 N on the
#: areas, which an end-stop fit without its intercept reads as gain errors of ~0.5 %
OFFSETS = {"g_pa": 3.0e3, "g_pb": -2.0e3}
#: The end-stop gains of the simulated rig against its truth (the pooled fit of both
#: runs, whose intercept takes the offsets): the force sensor's
#: 0.4 N noise and the pressures' 300 Pa over thousands of stop samples leave ~1e-4;
#: the estimate's stated uncertainty (run spread and 1.5 N of ~1.7 kN: ~9e-4) is the
#: scale the check uses, so the truth must lie well within it.
GAIN_TOL = 5e-4
#: Friction parameters the test's fitted laws carry, with standard errors that give a
#: band of ~2-4 N on the curve (a well-determined fit) [N, N s/m, m/s].
LAW_NAMES = ("f_s", "f_c", "beta", "mu", "u_s")
LAW_SE = (2.0, 1.0, 5.0, 3.0, 0.002)
#: An offset of the whole curve that the issue's rigs showed (15-25 N too high).
OFFSET_N = 15.0


#: A first-order lag of the rig's pressure sensors behind the force sensor [s]: 1 ms,
#: an industrial transmitter's response (docs/calibration.md, item 7).
LAG_S = 1e-3


def _rig_run(meta, seed, lag_s=0.0):
    from scipy.signal import lfilter

    from pipeline.ingest.run import Run
    from pipeline.model import OperatingPoint, ParameterSet, simulate

    params = ParameterSet.named("yu2021-table1").with_values(TRUTH)
    table = simulate(OperatingPoint.from_meta(meta), params, cycles=3).copy()
    rng = np.random.default_rng(seed)
    p_amb = float(meta.ambient_pressure_pa)
    table["x"] += rng.normal(0.0, 2.4e-6, len(table))
    table["force"] += rng.normal(0.0, 0.4, len(table))
    for c, g in (("p_a", "g_pa"), ("p_b", "g_pb")):
        p = table[c].to_numpy()
        if lag_s > 0.0:  # the 1 kHz samples through a first-order lag
            alpha = np.exp(-1e-3 / lag_s)
            p = lfilter([1.0 - alpha], [1.0, -alpha], p - p[0]) + p[0]
        table[c] = (
            p_amb + (1.0 + GAINS[g]) * (p - p_amb) + OFFSETS[g]
            + rng.normal(0.0, 300.0, len(table))
        )
    return Run(table, meta, "simulated")


def _rig_runs(lag_s=0.0):
    from pipeline import read_run

    metas = [read_run(RAW / f"{n}.mcap").meta for n in ("ps6_pb1.0_vt4", "ps5_pb1.5_vt3")]
    return [_rig_run(m, 20261224 + k, lag_s) for k, m in enumerate(metas)]


def _rig(lag_s=0.0):
    return direct_checks.end_stop_reference(_rig_runs(lag_s))


@pytest.fixture(scope="module")
def rig():
    return _rig()


@pytest.fixture(scope="module")
def lagged_runs():
    return _rig_runs(LAG_S)


@pytest.fixture(scope="module")
def lagged_rig(lagged_runs):
    return direct_checks.end_stop_reference(lagged_runs)


def _law(values):
    base = {"delta": 1.0, "u_e": 0.1, "u_tanh": 1e-3}
    return {n: float(values.get(n, base.get(n, 0.0))) for n in FRICTION_PARAMETERS}


def _trust(names, values, se):
    return Trust({
        n: Verdict(n, (v - 1.96 * s, v + 1.96 * s), "profile", True, ("profile rises on both sides",))
        for n, v, s in zip(names, values, se, strict=True)
    })


def _check(ref, law, names=LAW_NAMES, se=LAW_SE):
    trust = _trust(names, [law[n] for n in names], se)
    rec = direct_checks.map_check(trust, names, law, se, np.eye(len(names)), ref["map"])
    return trust, rec


def test_end_stops_measure_the_rigs_pressure_gains(rig):
    g = rig["gains"]
    for name, true in GAINS.items():
        assert g[name] == pytest.approx(true, abs=GAIN_TOL)
        assert 0 < g[f"se_{name}"] < 2e-3  # run spread and the force sensor's accuracy
    assert set(rig["map"]["direction"]) == {"extend", "retract"}


def test_end_stops_are_blind_to_a_pressure_sensor_lag(lagged_rig):
    # while a chamber fills at the stop a 1 ms lag reads ~10 kPa low: a fit over every
    # stop sample took g_pa 0.94 % for a true 0.5 % (the structural generator); the
    # quasi-static samples alone leave the lag's error far below the tolerance
    g = lagged_rig["gains"]
    for name, true in GAINS.items():
        assert g[name] == pytest.approx(true, abs=GAIN_TOL)


def test_the_map_corrects_a_pressure_sensor_lag(lagged_runs, lagged_rig):
    """In motion a 1 ms lag of the pressure readings moves the map by several newtons
    where the pressures change fast; the lag measured at the stops
    (force_checks.pressure_lag) corrects it, and the rig's true law passes the check
    with the mean offset of the rig without a lag (< 2 N)."""
    from pipeline.identify.friction_map import friction_map

    g = lagged_rig["gains"]
    # the discrete 1 ms lag of 1 kHz samples reads as ~0.6 ms of tau dp/dt (the
    # regression's own measure, which the correction uses): well above zero, far
    # below 1 ms, tightly determined
    assert 0.3e-3 < g["lag_s"] < 1.0e-3 and g["se_lag_s"] < 0.1 * g["lag_s"]
    _trust, rec = _check(lagged_rig, _law(TRUTH))
    assert not rec["contradicted"] and rec["flagged"] == [], rec
    assert abs(rec["mean_offset_n"]) < 2.0 and abs(rec["max_offset_n"]) < 1.5
    # without the correction the same readings miss the law by more
    blind = friction_map(lagged_runs, {"end-stop": {**g, "lag_s": 0.0, "se_lag_s": 0.0}})
    _t, rec_blind = _check({"map": blind}, _law(TRUTH))
    assert abs(rec_blind["max_offset_n"]) > 2.0 * abs(rec["max_offset_n"])


def test_the_sample_campaign_shows_no_pressure_lag():
    """The bench's pressure sensors and force sensor are in step: the measured lag is
    within 0.01 ms of zero (so the map is read as before), with a stated uncertainty."""
    from pipeline import read_run
    from pipeline.identify.end_stops import pooled_end_stop_gains, pressure_lag

    runs = [read_run(RAW / f"ps{ps}_pb{pb}_vt{vt}.mcap")
            for ps in (5, 7) for pb in ("0.5", "1.5") for vt in (2, 5)]
    lag = pressure_lag(runs, pooled_end_stop_gains(runs))
    assert lag["n_runs"] == len(runs) and lag["n"] > 10_000
    assert abs(lag["lag_s"]) < 1e-5 and 0 < lag["se_lag_s"] < 1e-5, lag


def test_the_true_friction_law_passes_the_map_check(rig):
    trust, rec = _check(rig, _law(TRUTH))
    assert rec is not None and len(rec["rows"]) >= 10
    assert not rec["contradicted"], rec
    assert abs(rec["mean_offset_n"]) < 2.0  # the map recovers the law (tests/test_friction.py)
    assert rec["flagged"] == [] and all(trust.identified.values())
    # nothing to widen
    rows = [{"v_m_s": 0.2, "force_n": 70.0, "lo_n": 68.0, "hi_n": 72.0}]
    assert direct_checks.widen_curve(rows, rec)[0]["hi_n"] == 72.0


def test_a_curve_15_n_too_high_is_flagged_and_its_band_widened(rig):
    wrong = _law({**TRUTH, "f_c": TRUTH["f_c"] + OFFSET_N, "f_s": TRUTH["f_s"] + OFFSET_N})
    trust, rec = _check(rig, wrong)
    assert rec["contradicted"]
    assert rec["mean_offset_n"] == pytest.approx(OFFSET_N, abs=2.0)
    assert rec["z_mean"] > 1.96
    # the sliding friction's parameters are flagged with the offset in words
    assert "f_c" in rec["flagged"] and not trust.identified["f_c"]
    assert "friction measured without the model" in trust.reason["f_c"]
    # the widened band of the curve covers the rig's true friction at 0.1-0.4 m/s
    from pipeline.calibrate.friction_curve import friction_curve

    cov = np.diag(np.square(LAW_SE))
    rows = direct_checks.widen_curve(
        friction_curve(wrong, LAW_NAMES, cov, speeds=[0.1, 0.2, 0.3, 0.4]), rec
    )
    for r in rows:
        assert r["map_widened"]
        true = friction_magnitude(r["v_m_s"], _law(TRUTH))
        assert r["lo_n"] <= true <= r["hi_n"], r
        assert r["force_n"] - true == pytest.approx(OFFSET_N, abs=1.0)  # value unchanged


def test_a_few_newtons_off_within_the_band_is_not_flagged(rig):
    near = _law({**TRUTH, "f_c": TRUTH["f_c"] + 1.5})
    trust, rec = _check(rig, near)
    assert not rec["contradicted"] and all(trust.identified.values())


def test_gain_check_flags_a_compensating_gain_and_covers_the_measurement(rig):
    g = rig["gains"]
    names = ["g_pa", "g_pb"]
    # a fit that agrees with the end stops
    ok = [g["g_pa"] + 0.2 * g["se_g_pa"], g["g_pb"]]
    trust = _trust(names, ok, [2e-4, 2e-4])
    rec = direct_checks.gain_check(trust, names, ok, [2e-4, 2e-4], g)
    assert not any(c["contradicted"] for c in rec["gains"].values())
    assert all(trust.identified.values())
    # a fit whose g_pa is 0.8 % high (the sample fit's is 1.4 % against 0.65 %)
    bad = [GAINS["g_pa"] + 0.008, GAINS["g_pb"]]
    trust = _trust(names, bad, [2e-4, 2e-4])
    rec = direct_checks.gain_check(trust, names, bad, [2e-4, 2e-4], g)
    assert rec["gains"]["g_pa"]["contradicted"] and not trust.identified["g_pa"]
    assert trust.identified["g_pb"]
    lo, hi = trust.ci95["g_pa"]
    assert lo <= GAINS["g_pa"] <= hi  # the widened interval holds the rig's gain
    assert trust.ci_method["g_pa"].endswith("+end-stop")


#: the friction law of the sample campaign's fit before the direct identification
#: (commit b1fe965: friction fitted, the force channel out, g_pa 1.44 % against the end
#: stops' 0.59 %), value and stderr: a curve 10-20 N above the map at 0.1-0.5 m/s
FITTED_BEFORE = {"f_s": (98.17, 2.04), "f_c": (26.55, 4.25), "beta": (515.2, 43.5),
                 "mu": (30.48, 6.13), "u_s": (0.02479, 0.00158)}


def _sample_runs():
    from pipeline import read_run

    return [read_run(RAW / f"{n}.mcap") for n in ("ps5_pb1.0_vt3", "ps6_pb1.0_vt4",
                                                   "ps7_pb1.5_vt5")]


def test_a_fitted_friction_above_the_real_map_is_flagged():
    """The check flags the fitted law of :data:`FITTED_BEFORE` against the real map."""
    ref = direct_checks.end_stop_reference(_sample_runs())
    law = _law({n: v for n, (v, _se) in FITTED_BEFORE.items()})
    _trust_after, rec = _check(ref, law, se=[FITTED_BEFORE[n][1] for n in LAW_NAMES])
    assert rec["contradicted"]
    assert 8.0 < rec["mean_offset_n"] < 25.0
    assert {"f_c", "beta"} <= set(rec["flagged"])
    assert all(r["fitted_n"] > r["measured_n"] for r in rec["rows"] if r["contradicted"])


def test_the_sample_fits_identified_friction_agrees_with_the_real_map():
    """tests/data/sample_fit.json holds the law that eer identify fitted to the map of the
    fit runs: against three runs' map it is not contradicted, within 2 N on average (the
    bins' systematic uncertainty is 2.3-2.7 N)."""
    ref = direct_checks.end_stop_reference(_sample_runs())
    par = json.loads(SAMPLE_FIT.read_text())["parameters"]
    law = _law({n: par[n]["value"] for n in FRICTION_PARAMETERS if n in par})
    se = [par[n]["stderr"] or 0.0 for n in LAW_NAMES]
    _trust_after, rec = _check(ref, law, se=se)
    assert not rec["contradicted"] and not rec["flagged"]
    assert abs(rec["mean_offset_n"]) < 2.0


def test_a_bin_outside_the_band_widens_it_without_a_flag():
    """A wide band whose family of bins is consistent still must not exclude a bin it
    misses on its own (|z| > 1.96): that row is widened, no parameter is flagged."""
    rec = {
        "contradicted": False,
        "rows": [
            {"v_lo_m_s": 0.075, "v_hi_m_s": 0.125, "measured_n": 62.3, "se_measured_n": 2.6,
             "z": 2.09, "contradicted": False},
            {"v_lo_m_s": 0.175, "v_hi_m_s": 0.225, "measured_n": 70.0, "se_measured_n": 2.5,
             "z": 1.2, "contradicted": False},
        ],
    }  # fmt: skip
    rows = [
        {"v_m_s": 0.1, "force_n": 83.4, "lo_n": 64.3, "hi_n": 102.6},
        {"v_m_s": 0.2, "force_n": 83.4, "lo_n": 64.4, "hi_n": 102.4},
    ]
    out = direct_checks.widen_curve(rows, rec)
    assert out[0]["map_widened"] and out[0]["lo_n"] == pytest.approx(62.3 - 1.96 * 2.6, abs=0.01)
    assert out[0]["hi_n"] == 102.6 and out[0]["force_n"] == 83.4
    assert not out[1]["map_widened"] and out[1]["lo_n"] == 64.4
