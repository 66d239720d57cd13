"""The trust stage's statistics on problems whose answer is known in closed form.

* Weight sensitivity (``subsets.weight_shifts``): on a linear model that is right,
  the shift of the optimum under a reweighting is pure noise, so its ``z`` must be
  standard normal: over 400 seeded replicates the standard deviation of ``z`` lies
  within 0.85-1.15 (the sampling error of a standard deviation from 400 draws is 3.5 %,
  so this is a 4-sigma band); on a model that lacks a term of the truth, the same
  statistic is far outside it.
* Profile likelihood (``profile.profile_parameters``): on a linear least-squares problem
  the calibrated threshold reproduces the Wald interval +-1.96 stderr to 1 % (the
  profile is exactly quadratic; the refits converge in one step).
* Boundary noise (``boundary_noise.noise_sd``): the white-noise level of a signal with
  steps is recovered within 5 % (the median estimator's standard error for 10^4
  samples is about 1 %).
"""

from __future__ import annotations

import numpy as np

from pipeline.calibrate.trust import boundary_noise, subsets
from pipeline.calibrate.trust.profile_likelihood import Z_95, profile_parameters

N, P = 600, 3


def _design(rng):
    t = np.linspace(0.0, 1.0, N)
    return np.column_stack([np.ones(N), t, np.sin(6.0 * t)]), t


def _weighted_z(rng, misspecified: bool) -> np.ndarray:
    x, t = _design(rng)
    beta = np.array([1.0, -0.5, 0.3])
    y = x @ beta + rng.normal(0.0, 0.1, N)
    if misspecified:
        y = y + 0.3 * t**2  # a term the model lacks
    b = np.linalg.lstsq(x, y, rcond=None)[0]
    r = (x @ b - y) / 0.1
    jac = x / 0.1
    series = np.repeat([0, 1], N // 2)  # two "signals"
    names = ["run:a", "run:b"]
    groups = {"signal a": series == 0}
    out = subsets.weight_shifts(jac, r, series, names, {}, groups, ["b0", "b1", "b2"])
    return np.array([list(o["z"].values()) for o in out])


def test_weight_shift_is_noise_for_a_right_model():
    rng = np.random.default_rng(5)
    z = np.concatenate([_weighted_z(rng, False) for _ in range(400)], axis=0)
    assert 0.85 < np.std(z[:, 1]) < 1.15
    assert abs(np.mean(z[:, 1])) < 0.2


def test_weight_shift_reveals_a_missing_term():
    rng = np.random.default_rng(6)
    z = np.concatenate([_weighted_z(rng, True) for _ in range(50)], axis=0)
    assert np.median(np.abs(z).max(axis=1)) > subsets.bonferroni_z(1, 0.05)


class _LinearObjective:
    """Residuals of a linear least-squares problem, the Objective interface."""

    def __init__(self, x, y):
        self.x, self.y = x, y

    def residual_at(self, v):
        return self.x @ np.asarray(v) - self.y


def test_profile_of_a_linear_problem_is_the_wald_interval():
    rng = np.random.default_rng(7)
    x, _ = _design(rng)
    y = x @ np.array([2.0, -1.0, 0.5]) + rng.normal(0.0, 0.05, N)
    obj = _LinearObjective(x, y)
    b = np.linalg.lstsq(x, y, rcond=None)[0]
    cov = np.linalg.inv(x.T @ x)
    se = 3.0 * np.sqrt(np.diag(cov))  # an "honest" error three times the naive one
    lower, upper = np.full(P, -10.0), np.full(P, 10.0)
    profs = profile_parameters(obj, x, b, se, ["b0", "b1", "b2"], lower, upper,
                               [False] * P, [False] * P, max_nfev=10)
    for i, pr in enumerate(profs):
        lo, hi = pr.ci95
        assert np.isclose(hi - b[i], Z_95 * se[i], rtol=0.01), (pr.name, pr.points)
        assert np.isclose(b[i] - lo, Z_95 * se[i], rtol=0.01), (pr.name, pr.points)
        assert pr.identified, pr.reason


def test_profile_reaching_a_bound_is_not_identified():
    rng = np.random.default_rng(8)
    x, _ = _design(rng)
    y = x @ np.array([2.0, -1.0, 0.5]) + rng.normal(0.0, 0.05, N)
    b = np.linalg.lstsq(x, y, rcond=None)[0]
    se = np.sqrt(np.diag(np.linalg.inv(x.T @ x)))
    lower = np.array([-10.0, b[1] - 0.5 * se[1], -10.0])  # a bound inside the interval
    profs = profile_parameters(_LinearObjective(x, y), x, b, se, ["b0", "b1", "b2"], lower,
                               np.full(P, 10.0), [False] * P, [False] * P, max_nfev=10)
    assert profs[1].ci95[0] == lower[1]
    assert not profs[1].identified and "lower bound" in profs[1].reason
    assert profs[0].identified and profs[2].identified


def test_profile_interval_is_no_narrower_than_the_wald_interval():
    """``verdicts.wald_floor``: a converged profile of a linear problem is its Wald interval
    and is left alone; a profile narrower on one side (refits stopped short of the
    conditional minimum rise too steeply) is widened to the Wald edge on that side only."""
    from pipeline.calibrate.trust.verdicts import wald_floor

    rng = np.random.default_rng(9)
    x, _ = _design(rng)
    y = x @ np.array([2.0, -1.0, 0.5]) + rng.normal(0.0, 0.05, N)
    b = np.linalg.lstsq(x, y, rcond=None)[0]
    se = np.sqrt(np.diag(np.linalg.inv(x.T @ x)))
    profs = profile_parameters(_LinearObjective(x, y), x, b, se, ["b0", "b1", "b2"],
                               np.full(P, -10.0), np.full(P, 10.0), [False] * P, [False] * P,
                               max_nfev=10)
    for i, pr in enumerate(profs):
        wald = (b[i] - Z_95 * se[i], b[i] + Z_95 * se[i])
        ci, _ = wald_floor(pr.ci95, wald)
        assert np.allclose(ci, wald, rtol=0.0, atol=0.01 * Z_95 * se[i]), (pr.ci95, wald)
        inside = (wald[0] + 0.3 * se[i], wald[1] + se[i])  # short below, wider above
        ci, method = wald_floor(inside, wald)
        assert ci == (wald[0], inside[1]) and method == "profile-likelihood+wald-floor"
        ci, method = wald_floor((wald[0] - se[i], wald[1] + se[i]), wald)
        assert ci == (wald[0] - se[i], wald[1] + se[i]) and method == "profile-likelihood"


def test_noise_level_of_a_stepped_signal():
    rng = np.random.default_rng(9)
    y = np.repeat([6e5, 5.2e5, 6e5, 4.8e5], 2500) + rng.normal(0.0, 420.0, 10000)
    assert abs(boundary_noise.noise_sd(y) / 420.0 - 1.0) < 0.05
