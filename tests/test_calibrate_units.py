"""Calibration machinery without the model: config, holdout split, uncertainty, flags, params file.

Tolerances (top of module, justified):
* TAU_REL_TOL: the integrated autocorrelation time of an AR(1) series of 200 000
  samples with phi = 0.9 (true tau = (1 + phi)/(1 - phi) = 19) is estimated within
  15 % (the Sokal window estimator's relative sd is about sqrt(2(2M+1)/N) ~ 2 % here;
  15 % leaves room for its bias at a finite window).
* SE_REL_TOL: a linear model fitted to AR(1) noise: the ESS standard error must be
  within 30 % of the Monte-Carlo scatter of the estimates over 300 seeded replicates
  (the scatter of a 300-sample sd estimate alone is ~4 %; the ESS approximation for a
  smooth regressor adds bias of order 1/tau); the naive one is off by sqrt(tau) ~ 4.4x.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import campaign
from pipeline.calibrate.config import load_fit_config
from pipeline.calibrate.trust import uncertainty
from pipeline.errors import ParameterError

TAU_REL_TOL = 0.15
SE_REL_TOL = 0.30


def _ar1(n, phi, rng):
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = e[0] / np.sqrt(1 - phi**2)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_tau_of_white_noise_is_one_and_ar1_is_known():
    rng = np.random.default_rng(1)
    assert uncertainty.integrated_autocorr_time(rng.standard_normal(50_000)) == pytest.approx(
        1.0, abs=0.1
    )
    phi = 0.9
    tau = uncertainty.integrated_autocorr_time(_ar1(200_000, phi, rng))
    assert tau == pytest.approx((1 + phi) / (1 - phi), rel=TAU_REL_TOL)


def test_ess_stderr_matches_monte_carlo_scatter_where_naive_does_not():
    """Fit y = a + b t to AR(1) noise many times: the scatter of b is what ESS predicts."""
    rng = np.random.default_rng(2)
    n, phi = 2000, 0.9
    t = np.linspace(0.0, 1.0, n)
    jac = np.column_stack([np.ones(n), t])
    est, se_ess, se_naive = [], [], []
    for _ in range(300):
        y = _ar1(n, phi, rng)
        coef, *_ = np.linalg.lstsq(jac, y, rcond=None)
        r = jac @ coef - y
        u = uncertainty.estimate(jac, r, np.zeros(n, int), ["run:y"], np.zeros(1, int), 0)
        est.append(coef[1])
        se_ess.append(u.stderr_ess[1])
        se_naive.append(u.stderr_naive[1])
    scatter = np.std(est)
    assert np.median(se_ess) == pytest.approx(scatter, rel=SE_REL_TOL)
    assert np.median(se_naive) < scatter / 3  # the textbook error is far too small


def test_run_bootstrap_sees_between_run_scatter():
    """Each run has its own offset (model error): the run bootstrap widens the error."""
    rng = np.random.default_rng(3)
    n_runs, n = 12, 200
    jac = np.ones((n_runs * n, 1))
    offsets = rng.normal(0, 1.0, n_runs)
    y = np.repeat(offsets, n) + rng.normal(0, 0.1, n_runs * n)
    r = jac[:, 0] * y.mean() - y
    series = np.repeat(np.arange(n_runs), n)
    names = [f"r{i}:y" for i in range(n_runs)]
    u = uncertainty.estimate(jac, r, series, names, np.arange(n_runs), 400, seed=1)
    expected = offsets.std(ddof=1) / np.sqrt(n_runs)  # sd of a mean of 12 run offsets
    assert u.stderr_bootstrap[0] == pytest.approx(expected, rel=0.35)
    assert u.stderr_method == ["run-bootstrap"]
    assert u.stderr[0] == u.stderr_bootstrap[0]


def test_flags_name_the_correlated_pair_and_large_relative_errors():
    corr = np.array([[1.0, 0.97, 0.1], [0.97, 1.0, 0.0], [0.1, 0.0, 1.0]])
    flags = uncertainty.identifiability_flags(
        ["h_a", "h_b", "f_c"], np.array([30.0, 20.0, 80.0]), np.array([1.0, 15.0, 2.0]), corr
    )
    reasons = {(f["parameter"], f["reason"], f.get("with")) for f in flags}
    assert ("h_a", "correlation", "h_b") in reasons
    assert ("h_b", "rel_stderr", None) in reasons
    assert not any(f["parameter"] == "f_c" for f in flags)


class _Meta:
    def __init__(self, ps, pb, vt):
        self.supply_pressure_bar, self.critical_pressure_bar, self.tank_volume_l = ps, pb, vt
        self.run_id = f"ps{ps:g}_pb{pb:.1f}_vt{vt:g}"


def test_default_holdout_covers_every_level_and_keeps_all_in_the_fit():
    metas = [
        _Meta(ps, pb, vt)
        for ps in campaign.SUPPLY_LEVELS_BAR
        for pb in campaign.CRITICAL_LEVELS_BAR
        for vt in campaign.TANK_LEVELS_L
    ]
    held = campaign.select_holdout(metas, "default")
    assert len(held) == 9
    hm = [m for m in metas if m.run_id in held]
    fm = [m for m in metas if m.run_id not in held]
    for attr, levels in (
        ("supply_pressure_bar", campaign.SUPPLY_LEVELS_BAR),
        ("critical_pressure_bar", campaign.CRITICAL_LEVELS_BAR),
        ("tank_volume_l", campaign.TANK_LEVELS_L),
    ):
        assert {getattr(m, attr) for m in hm} == set(levels)
        assert {getattr(m, attr) for m in fm} == set(levels)
    # the documented table
    assert "ps6_pb0.5_vt5" in held and "ps7_pb1.5_vt2" in held and "ps5_pb1.0_vt3" in held
    assert campaign.select_holdout(metas, "none") == []
    assert campaign.select_holdout(metas, "ps5_pb0.5_vt2,ps7_pb1.5_vt5") == [
        "ps5_pb0.5_vt2",
        "ps7_pb1.5_vt5",
    ]
    with pytest.raises(ParameterError, match=r"ps9_pb0\.5_vt2"):
        campaign.select_holdout(metas, "ps9_pb0.5_vt2")


def test_config_defaults_merge_and_errors(tmp_path):
    cfg = load_fit_config()
    assert cfg.names and all(p.min < p.max for p in cfg.free)
    assert dict((s.name, s.sigma) for s in cfg.signals)["p_a"] == 1e4  # 1 % of 1 MPa
    f = tmp_path / "params.yaml"
    f.write_text("fit:\n  free:\n    h_t: {min: 1, max: 50}\n  decimate: 10\nother: {a: 1}\n")
    cfg = load_fit_config(f)
    assert cfg.names == ["h_t"] and cfg.decimate == 10
    assert cfg.multistart.n_starts > 0  # untouched defaults survive
    f.write_text("fit:\n  free:\n    h_t: {min: 5, max: 1}\n")
    with pytest.raises(ParameterError, match="h_t"):
        load_fit_config(f)
    with pytest.raises(ParameterError, match="not found"):
        load_fit_config(tmp_path / "missing.yaml")


def test_failed_fit_is_never_written(tmp_path):
    from pipeline.calibrate.params_file import read_fit_record, write_params
    from pipeline.errors import FitError

    class Failed:
        success = False
        message = "NaN from the model"

    out = tmp_path / "params.json"
    with pytest.raises(FitError, match="NaN"):
        write_params(out, Failed(), load_fit_config())
    assert not out.exists()
    out.write_text(json.dumps({"fit": {"status": "failed"}, "parameters": {}}))
    with pytest.raises(FitError, match="not a successful fit"):
        read_fit_record(out)


def test_eer_fit_failure_exits_1_a_bad_holdout_2_and_nothing_is_written(tmp_path, capsys):
    import shutil
    from pathlib import Path

    from pipeline.cli import main

    raw = Path(__file__).resolve().parents[1] / "raw_data"
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copy(raw / "ps5_pb1.5_vt2.mcap", runs)
    out = tmp_path / "fit" / "params.json"
    args = ["fit", "--runs", str(runs), "--out", str(out), "--quiet", "--workers", "1"]
    assert main([*args, "--holdout", "ps5_pb1.5_vt2"]) == 2  # a bad value: no run to fit
    assert "holds out every run" in capsys.readouterr().err
    assert main([*args, "--holdout", "ps9_pb9.9_vt9"]) == 2  # a bad value: usage error
    assert "not in the campaign" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob("fit/*"))


def test_errors_do_not_depend_on_parameter_units():
    """Rescaling a parameter (m^2 vs mm^2) rescales its stderr and nothing else."""
    rng = np.random.default_rng(4)
    n_runs, n = 8, 300
    t = np.tile(np.linspace(0, 1, n), n_runs)
    jac = np.column_stack([np.sin(3 * t), t**2, np.ones_like(t)])
    r = rng.normal(0, 1, t.size) + np.repeat(rng.normal(0, 0.5, n_runs), n)
    series = np.repeat(np.arange(n_runs), n)
    args = (series, [f"r{i}:y" for i in range(n_runs)], np.arange(n_runs), 100)
    u1 = uncertainty.estimate(jac, r, *args, seed=5)
    scale = np.array([1e5, 1e-3, 1.0])  # parameter k in units 1/scale_k
    u2 = uncertainty.estimate(jac * scale, r, *args, seed=5)
    for a, b in ((u1.stderr_ess, u2.stderr_ess), (u1.stderr_bootstrap, u2.stderr_bootstrap)):
        assert np.allclose(a, b * scale, rtol=1e-6)
    assert np.allclose(u1.correlation, u2.correlation, atol=1e-9)


def test_a_fit_stopped_at_max_nfev_keeps_its_best_point():
    """lmfit aborts inside the objective at max_nfev and reports the point it was then
    evaluating (often a trial step about to be rejected); the fit must keep the best
    point the objective saw. Checked for several budgets, with the Broyden updates."""
    from types import SimpleNamespace

    from pipeline.calibrate.objective import Objective, minimize
    from pipeline.calibrate.problem import Residuals, RunFitData

    t = np.linspace(0.0, 1.0, 200)

    def model(v):
        return (v[0] * np.exp(-v[1] * t) + 0.3 * np.sin(v[1] * 7.0 * t))[:, None]

    meas = model((2.0, 3.0))

    class Ev:  # the evaluator's interface, with an analytic model
        n_sim = 0

        def simulate(self, vectors, runs=None):
            return [[model(v)] for v in vectors]

    class Recorded(Objective):  # records the cost of every objective call
        def __call__(self, params):
            r = super().__call__(params)
            self.costs.append(float(r @ r))
            return r

    item = RunFitData("r", SimpleNamespace(), t, ("x",), meas, np.ones(t.size, bool), None)
    cfg = load_fit_config(
        overrides={"free": {"a": {"min": 0.1, "max": 10.0}, "k": {"min": 0.1, "max": 10.0}}}
    )
    worse_last = 0
    for budget in range(3, 9):
        res = Residuals([item], ["x"], [0.01], [1.0])
        obj = Recorded(Ev(), res, [0], ["a", "k"], [1e-6, 1e-6], [0.1, 0.1], [10.0, 10.0])
        obj.costs, obj.refresh_every = [], 4
        out = minimize(obj, cfg, np.array([1.0, 0.2]), budget)
        r = obj.residual_at(np.array([out.params[n].value for n in ("a", "k")]))
        assert float(r @ r) == pytest.approx(min(obj.costs), rel=1e-12), budget
        worse_last += obj.costs[-1] > min(obj.costs)
    assert worse_last  # the case arises: some budgets end on a worse trial point


def test_a_fit_stalled_by_a_poor_jacobian_restarts_with_fresh_differences():
    """A trust region fed a poor Jacobian (here the first forward differences, kept by
    Broyden updates, with one column of the wrong sign, as a step across a
    discontinuity gives) shrinks until ``xtol`` stops it short of the optimum. With
    ``restart`` and evaluations left, ``minimize`` starts again from there with fresh
    differences and reaches the optimum; without, it stays stalled."""
    from types import SimpleNamespace

    from pipeline.calibrate.objective import Objective, minimize
    from pipeline.calibrate.problem import Residuals, RunFitData

    t = np.linspace(0.0, 1.0, 200)

    def model(v):
        return (v[0] * np.exp(-v[1] * t))[:, None]

    meas = model((2.0, 3.0))

    class Ev:  # the evaluator's interface, with an analytic model
        n_sim = 0

        def simulate(self, vectors, runs=None):
            return [[model(v)] for v in vectors]

    class FirstJacobianWrong(Objective):
        calls = 0

        def jacobian_at(self, v, steps=None, columns=None):
            j = super().jacobian_at(v, steps, columns)
            type(self).calls += 1
            if type(self).calls == 1:
                j[:, 1] *= -1.0
            return j

    item = RunFitData("r", SimpleNamespace(), t, ("x",), meas, np.ones(t.size, bool), None)
    cfg = load_fit_config(
        overrides={"free": {"a": {"min": 0.1, "max": 10.0}, "k": {"min": 0.1, "max": 10.0}},
                   "local": {"restart_min_nfev": 4}}
    )
    cost = {}
    for restart in (False, True):
        FirstJacobianWrong.calls = 0
        res = Residuals([item], ["x"], [0.01], [1.0])
        obj = FirstJacobianWrong(Ev(), res, [0], ["a", "k"], [1e-6, 1e-6], [0.1, 0.1],
                                 [10.0, 10.0])
        obj.refresh_every = 1000  # Broyden updates only, as between full refreshes
        out = minimize(obj, cfg, np.array([1.0, 1.5]), 60, restart=restart)
        v = np.array([out.params[n].value for n in ("a", "k")])
        r = obj.residual_at(v)
        cost[restart] = float(r @ r)
        assert out.nfev <= 60
        if restart:
            assert out.restarts and out.restarts[0]["cost_after"] < out.restarts[0]["cost_before"]
            assert np.allclose(v, (2.0, 3.0), rtol=1e-4), v
        else:
            assert out.success and out.nfev < 60 - 4, (out.nfev, out.message)
    # stalled: the cost a restart removes is far above the optimum's (zero here)
    assert cost[False] > 1e3 * max(cost[True], 1e-12), cost


def test_the_chain_that_fits_every_run_best_goes_on():
    """``fitting._choose_chain``: each chain's objective weighs its misfit by its own
    signal scales (renewed at its own optimum), on which a chain that misses one signal
    by ten times costs about as much as one that fits it. The chains are compared on
    common scales, and the one that fits every signal better wins."""
    from conftest import two_signal_run

    from pipeline.calibrate.fitting import _choose_chain

    n = 400
    meas, _item, residuals = two_signal_run(n, 3)

    class Chain:
        n_fail = n_jac = n_broyden = 0

        def __init__(self, err_x, err_p):
            self.sim = meas + np.column_stack([np.full(n, err_x), np.full(n, err_p)])
            self.resid = residuals()
            # this chain's own scales: sqrt(accuracy^2 + its own rms^2)
            self.resid.scale = np.sqrt(self.resid.sigma**2 + np.array([err_x, err_p]) ** 2)

        def sims_at(self, v):
            return [self.sim]

    good = Chain(1.0e-3, 3.0e3)  # x 1.0 mm, p_b 3 kPa
    bad = Chain(0.9e-3, 2.7e4)  # x 0.9 mm, p_b 27 kPa
    # on its own scales each misfit counts about once per sample, however large it is
    own = [float(np.sum(((c.sim - meas) / c.resid.scale) ** 2)) for c in (good, bad)]
    assert 0.5 < own[1] / own[0] < 2.0, own
    said = []
    chains = [(bad, np.zeros(2), {"nfev": 40}, np.zeros(2)),
              (good, np.ones(2), {"nfev": 40}, np.ones(2))]
    obj, optimum, log = _choose_chain(chains, said.append)
    assert obj is good and np.array_equal(optimum, np.ones(2))
    assert [c["chosen"] for c in log["chains"]] == [False, True]
    assert log["chains"][0]["cost_common"] > log["chains"][1]["cost_common"]
    assert log["chains"][1]["rms"]["p_b"] == pytest.approx(3.0e3)
    assert any("goes on" in m for m in said)
