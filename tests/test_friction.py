"""The force channel: what the sensor reads, the friction map, the friction curve, the fit.

Real runs of raw_data/ for the sensor and the map; a model-simulated run with known
friction for the map's recovery (the simulator and the map are independent code: the
map only sees the simulated x, force and pressures, with sensor-like noise added); a
hand-computed case for the curve's band.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import RAW

from pipeline.calibrate.friction_curve import (
    CURVE_SPEEDS,
    friction_curve,
    friction_gradient,
    friction_magnitude,
)
from pipeline.identify.end_stops import (
    end_stop_gains,
    motion_inertia,
    pooled_end_stop_gains,
)
from pipeline.identify.friction_map import (
    MAP_COLUMNS,
    bin_samples,
    friction_map,
    friction_samples,
)

RUNS = ("ps5_pb0.5_vt3", "ps6_pb1.0_vt4", "ps7_pb1.5_vt5")
#: The pressure sensors' stated accuracy is 1 % (of full scale); a gain error beyond
#: it would be a broken sensor, not a calibration.
GAIN_MAX = 0.01
#: Residual of the end-stop force balance [N]: force sensor 1.5 N and the two pressure
#: sensors' noise (~300 Pa, i.e. ~1 N each on the areas) in quadrature: ~2.1 N; 3 N.
STOP_RMS_MAX = 3.0
#: Mean residual at a single stop [N]: a holding force of the stop besides the
#: pressures (seal friction) would show here; the force sensor's accuracy bounds it.
STOP_MEAN_MAX = 1.5
#: Load inertia against the metadata: the differentiator's response differs from the
#: smoother's by ~1.2 % on inertial terms (measured on a simulated run with a known
#: 30 kg), the force sensor's 1.5 N is 0.75 % of the ~200 N of a stroke start: 3 %.
MASS_RTOL = 0.03
#: Piston and rod of a 63/20 mm, 200 mm-stroke cylinder: a 0.3 m steel rod of 20 mm
#: is 0.74 kg, an aluminium piston with seals 0.3-1 kg [kg].
M_P_RANGE = (0.5, 3.0)
#: The map on a simulated run against the model's own friction law [N]: the added
#: noise (force 0.4 N, pressures 300 Pa ~ 1 N per sample) over >= 20 samples per bin
#: and the smoothing of a curve of slope ~30 N s/m give errors of ~0.3 N; 1 N keeps a
#: margin and is 15-25 times below the friction bias the trust checks are about.
SIM_MAP_TOL = 1.0


@pytest.fixture(scope="module")
def runs():
    from pipeline import read_run

    return [read_run(RAW / f"{r}.mcap") for r in RUNS]


@pytest.fixture(scope="module")
def gains(runs):
    return [end_stop_gains(r) for r in runs]


def test_force_sensor_reads_the_pneumatic_force_at_the_stops(gains):
    for g in gains:
        assert abs(g["g_pa"]) < GAIN_MAX and abs(g["g_pb"]) < GAIN_MAX
        assert g["rms_n"] < STOP_RMS_MAX
        assert abs(g["mean_retracted_n"]) < STOP_MEAN_MAX
        assert abs(g["mean_extended_n"]) < STOP_MEAN_MAX
        # the gains are properties of the sensors: the same in every run within 0.05 %
        assert g["g_pa"] == pytest.approx(gains[0]["g_pa"], abs=5e-4)
        assert g["g_pb"] == pytest.approx(gains[0]["g_pb"], abs=5e-4)


def test_force_sensor_reads_the_loads_inertia_in_free_motion(runs, gains):
    from pipeline import sensors

    for run, g in zip(runs, gains, strict=True):
        m = motion_inertia(run, g["g_pa"], g["g_pb"])
        assert m["load_mass_kg"] == pytest.approx(run.meta.load_mass_kg, rel=MASS_RTOL)
        # no offset at zero force beyond the sensor's accuracy
        assert abs(m["offset_n"]) < sensors.FORCE.accuracy
        assert M_P_RANGE[0] < m["m_p_kg"] < M_P_RANGE[1]


def test_friction_map_of_real_runs(runs, gains):
    g_pa = float(np.median([g["g_pa"] for g in gains]))
    g_pb = float(np.median([g["g_pb"] for g in gains]))
    corr = {
        "raw": {"m_p": 1.4},
        "end-stop": {"g_pa": g_pa, "g_pb": g_pb, "se_g_pa": 1e-3, "se_g_pb": 1e-3, "m_p": 1.4},
    }
    fmap = friction_map(runs, corr)
    assert tuple(fmap.columns) == MAP_COLUMNS
    assert (fmap["n"] >= 20).all() and (fmap["p16_n"] <= fmap["force_n"]).all()
    assert (fmap["force_n"] <= fmap["p84_n"]).all()
    # the bins the issue names are there
    ret = fmap[(fmap["gains"] == "end-stop") & (fmap["direction"] == "retract")]
    ext = fmap[(fmap["gains"] == "end-stop") & (fmap["direction"] == "extend")]
    for v in (0.05, 0.1, 0.2):
        assert np.isclose(ret["v_m_s"], v).any(), v
    for v in (0.2, 0.4):
        assert np.isclose(ext["v_m_s"], v).any(), v
    # friction opposes the motion in both directions
    assert (fmap["force_n"] > 0).all()
    # with the end-stop gains, both directions give one curve (within the systematic
    # band of the bins); with the raw readings they are ~35 N apart, the gain errors'
    # +-17 N, which is what makes friction from pressures alone untrustworthy
    both = ext.merge(ret, on="v_m_s", suffixes=("_e", "_r"))
    assert len(both) >= 4
    assert (abs(both["force_n_e"] - both["force_n_r"]) < both["sys_n_e"] + both["sys_n_r"]).all()
    raw = fmap[fmap["gains"] == "raw"]
    raw_both = raw[raw["direction"] == "extend"].merge(
        raw[raw["direction"] == "retract"], on="v_m_s", suffixes=("_e", "_r")
    )
    assert (raw_both["force_n_e"] - raw_both["force_n_r"] > 20.0).all()
    # the raw map's systematic band is the sensors' 10 kPa on both areas: ~42 N
    assert raw["sys_n"].iloc[0] == pytest.approx(
        math.hypot(1e4 * 3.1172e-3, 1e4 * 2.8031e-3, 1.5), rel=1e-3
    )


@pytest.fixture(scope="module")
def simulated_run(runs):
    """Three predicted cycles of the model at ps6_pb1.0_vt4's operating point with a
    known friction law and piston mass, speeds like the bench's (areas of docs/model.md's
    rig-like variant, lowered), noise like the bench's sensors (seeded)."""
    from pipeline.ingest.run import Run
    from pipeline.model import OperatingPoint, ParameterSet, simulate

    meta = runs[1].meta
    truth = {
        "f_s": 95.0, "f_c": 55.0, "beta": 60.0, "mu": 25.0, "u_s": 0.02, "m_p": 1.4,
        "A_ae": 6e-6, "A_sa": 3e-5, "A_sb": 3e-5, "A_reg": 3e-5, "A_bo": 5e-6, "A_eo": 3e-5,
    }  # fmt: skip
    params = ParameterSet.named("yu2021-table1").with_values(truth)
    table = simulate(OperatingPoint.from_meta(meta), params, cycles=3).copy()
    rng = np.random.default_rng(20261218)
    table["x"] += rng.normal(0.0, 2.4e-6, len(table))
    table["force"] += rng.normal(0.0, 0.4, len(table))
    for c in ("p_a", "p_b"):
        table[c] += rng.normal(0.0, 300.0, len(table))
    return Run(table, meta, "simulated"), params.values()


def test_map_of_a_simulated_run_recovers_the_models_friction(simulated_run):
    run, truth = simulated_run
    binned = bin_samples(friction_samples(run, m_p=truth["m_p"]))
    assert len(binned) >= 10 and set(binned["direction"]) == {"extend", "retract"}
    true = np.array([friction_magnitude(v, truth) for v in binned["v_median_m_s"]])
    assert np.abs(binned["force_n"].to_numpy() - true).max() < SIM_MAP_TOL


def test_direct_identification_of_a_simulated_run(simulated_run):
    # the model's force output is the rod force on the load: the sensor sees M a, not
    # (M + m_p) a, and the pneumatic force at the stops (gains 0 in the simulation)
    run, truth = simulated_run
    g = end_stop_gains(run)
    assert abs(g["g_pa"]) < 2e-4 and abs(g["g_pb"]) < 2e-4  # 0.3 N of ~1.7 kN
    m = motion_inertia(run)
    assert m["load_mass_kg"] == pytest.approx(run.meta.load_mass_kg, rel=MASS_RTOL)
    # m_p from F_pneu - F_sensor: the filter's ~1.2 % and the linear friction model
    assert m["m_p_kg"] == pytest.approx(truth["m_p"], rel=0.05)


# ---- friction_curve --------------------------------------------------------------------

VALUES = {
    "f_s": 100.0, "f_c": 60.0, "beta": 50.0, "mu": 10.0, "u_s": 0.01, "delta": 1.0,
    "u_e": 0.1, "u_tanh": 1e-3,
}  # fmt: skip


def test_friction_curve_speeds():
    v = CURVE_SPEEDS
    assert v[0] == pytest.approx(0.02) and v[-1] == pytest.approx(0.5)
    for s in (0.05, 0.1, 0.2, 0.4):
        assert np.any(v == s), s  # exactly, so that a reader can look the row up


def test_friction_curve_band_by_hand():
    # u = 0.2 m/s > u_e: F = f_c + (f_s - f_c) e^-10 + beta u_e + mu (u - u_e)
    #                     = 60 + 40 * 4.54e-5 + 5 + 1 = 66.001816 N
    # gradient in (f_c, beta): (1 - e^-10, u_e) = (0.9999546, 0.1)
    # s = (2 N, 10 N s/m), correlation -0.5:
    # var = 0.9999546^2 * 4 + 0.01 * 100 + 2 * (-0.5) * 0.9999546 * 0.1 * 2 * 10
    #     = 3.9996368 + 1 - 1.9999092 = 2.9997276 N^2; z95 sigma = 1.959964 * 1.731972
    #     = 3.394603 N
    cov = np.array([[4.0, -10.0], [-10.0, 100.0]])
    (row,) = friction_curve(VALUES, ["f_c", "beta"], cov, speeds=[0.2])
    assert row["force_n"] == pytest.approx(66.001816, abs=1e-5)
    assert row["hi_n"] - row["force_n"] == pytest.approx(3.394603, abs=1e-5)
    assert row["force_n"] - row["lo_n"] == pytest.approx(3.394603, abs=1e-5)
    # without the correlation the band is wider: var = 3.9996368 + 1 = 4.9996368 N^2,
    # 1.959964 * 2.235987 = 4.382454 N
    (wide,) = friction_curve(VALUES, ["f_c", "beta"], np.diag([4.0, 100.0]), speeds=[0.2])
    assert wide["hi_n"] - wide["force_n"] == pytest.approx(4.382454, abs=1e-5)


def test_friction_gradient_is_the_derivative():
    vals = {**VALUES, "delta": 1.3}
    for u in (0.02, 0.05, 0.1, 0.3):
        grad = friction_gradient(u, vals)
        for name, g in grad.items():
            h = 1e-6 * max(abs(vals[name]), 1e-3)
            up = friction_magnitude(u, {**vals, name: vals[name] + h})
            dn = friction_magnitude(u, {**vals, name: vals[name] - h})
            assert g == pytest.approx((up - dn) / (2 * h), rel=1e-5, abs=1e-6), (u, name)


def test_friction_curve_without_covariance_has_no_band():
    rows = friction_curve(VALUES, ["h_t"], np.array([[1.0]]))
    assert len(rows) == len(CURVE_SPEEDS)
    assert all(r["lo_n"] is None and r["hi_n"] is None for r in rows)


# ---- force in the fit ------------------------------------------------------------------


def test_force_is_a_fit_signal_with_the_sensor_accuracy(reference_run):
    from pipeline import sensors
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.problem import Residuals, prepare_run

    cfg = load_fit_config(None)
    spec = {s.name: s for s in cfg.signals}
    assert spec["force"].sigma == sensors.FORCE.accuracy
    assert "m_p" in cfg.names
    names = tuple(spec)
    item = prepare_run(reference_run, names, decimate=5)
    assert item.measured.shape[1] == len(names)
    res = Residuals([item], names, [s.sigma for s in cfg.signals], [1.0] * len(names))
    sim = item.measured[item.valid].copy()
    assert np.all(res.vector([sim]) == 0.0)
    sim[:, names.index("force")] += 3.0  # 3 N off: 2 sensor accuracies, force rows only
    r = res.vector([sim]).reshape(len(names), -1)
    f = r[names.index("force")]
    # 2 where the force channel counts (force_residual_mask), 0 elsewhere
    assert np.all(np.isclose(f, 2.0) | (f == 0.0)) and np.isclose(f, 2.0).mean() > 0.8
    assert np.all(np.delete(r, names.index("force"), axis=0) == 0.0)


def test_a_run_without_force_channel(reference_run):
    # the force sensor is an optional channel (bench-log-format.md): a run without it
    # keeps its other residuals, gives no force check and no map samples
    from dataclasses import replace

    from pipeline.calibrate.problem import Residuals, prepare_run
    from pipeline.identify.end_stops import force_checks

    data = reference_run.data.copy()
    data["force"] = np.nan
    run = replace(reference_run, data=data)
    names = ("x", "p_a", "force")
    item = prepare_run(run, names, decimate=5)
    assert item.present.tolist() == [True, True, False]
    assert item.valid.sum() > 1000  # the other signals' samples all stay in
    res = Residuals([item], names, [5e-6, 1e4, 1.5], [1.0, 1.0, 1.0])
    sim = item.measured[item.valid].copy()
    sim[:, 2] = 1234.0  # whatever the model says, an absent channel adds no residual
    sim[:, 1] += 1e4
    r = res.vector([sim]).reshape(3, -1)
    assert np.all(r[2] == 0.0) and np.allclose(r[1], 1.0)
    checks = force_checks([run])
    assert checks["runs"] == [] and "no force channel" in checks["failed"][0]
    assert friction_map([run]).empty


def test_force_residuals_only_where_the_model_represents_the_sensor(reference_run):
    # settled stops and free motion count; impacts and valve-switch transients do not
    from pipeline.calibrate.problem import Residuals, prepare_run
    from pipeline.identify.end_stops import force_residual_mask
    from pipeline.identify.kinematics import valve_switches

    d = reference_run.data
    counted = force_residual_mask(reference_run)
    x = d["x"].to_numpy()
    arrive = np.flatnonzero((x[1:] >= 0.2 - 1e-5) & (x[:-1] < 0.2 - 1e-5)) + 1
    assert len(arrive) >= 3
    for i in arrive:  # 10 ms around each impact at the extended stop
        assert not counted[i - 5 : i + 5].any()
    assert not counted[valve_switches(d)].any()
    assert counted.mean() > 0.8  # most of the run still counts
    names = ("p_a", "force")
    item = prepare_run(reference_run, names, decimate=1)
    res = Residuals([item], names, [1e4, 1.5], [1.0, 1.0])
    sim = item.measured[item.valid].copy()
    sim[:, 1] += 15.0
    r = res.vector([sim]).reshape(2, -1)[1]
    assert np.allclose(r[counted[item.valid]], 10.0) and np.all(r[~counted[item.valid]] == 0.0)
    assert res.rms_by_signal([sim])[1] == pytest.approx(15.0)


def test_direct_holds_the_gains_and_m_p_measured_on_the_fit_runs(runs, gains):
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.direct import apply_direct
    from pipeline.errors import ParameterError
    from pipeline.identify.run_identify import identify_campaign
    from pipeline.model import ParameterSet

    doc = identify_campaign(runs, ParameterSet.named())
    cfg = load_fit_config(overrides={"direct": ["g_pa", "g_pb", "m_p"]})
    held = apply_direct(cfg, doc, [r.meta.run_id for r in runs])
    assert not {"g_pa", "g_pb", "m_p"} & set(held.names)
    assert len(held.names) == len(cfg.names) - 3
    # the pooled end-stop fit, which agrees with each run's own within 0.05 % (the
    # gains are the sensors', the same in every run)
    pooled = pooled_end_stop_gains(runs)
    for g in ("g_pa", "g_pb"):
        assert held.held[g] == pytest.approx(pooled[g], rel=1e-9)
        assert held.held[g] == pytest.approx(np.median([r[g] for r in gains]), abs=5e-4)
    assert M_P_RANGE[0] < held.held["m_p"] < M_P_RANGE[1]
    none = apply_direct(load_fit_config(overrides={"direct": []}), doc, [])
    assert none.held == {}
    with pytest.raises(ParameterError, match="valid: g_pa, g_pb, m_p"):
        load_fit_config(overrides={"direct": ["A_sa"]})

def test_plot_friction_map_draws_map_and_band(runs):
    import matplotlib

    matplotlib.use("Agg")
    from pipeline.friction_figure import plot_friction_map

    fmap = friction_map(runs[:1], {"raw": {"m_p": 1.4}})
    curve = friction_curve(VALUES, ["f_c"], np.array([[4.0]]))
    ax = plot_friction_map(fmap, curve, "raw")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "fitted friction_curve" in labels and "95 % band" in labels
    assert any("raw readings" in t for t in labels)
    assert ax.get_xlabel() == "piston speed |u| [m/s]"
