"""The explicit step in motion: Bogacki-Shampine 3(2) against Dormand-Prince 5(4).

``SolverOptions(explicit=...)`` chooses the step in motion: Dormand-Prince 5(4) by
default, Bogacki-Shampine 3(2) for loose tolerances (docs/model.md, "Bogacki-Shampine
3(2) at loose tolerances", "Solver options"). Checked on the sample fit (``tests/data/sample_fit.json``) at the
operating point of the measured run ps6_pb1.0_vt4, in PREDICT, against a
Dormand-Prince reference at rtol = atol = 1e-10.

Tolerances:

- 0.05 kPa and 0.01 mm: the accuracy targets (``test_model_numerics``),
  at rtol 1e-7 and 1e-6. Measured for Bogacki-Shampine: 0.0018 / 0.038 kPa and
  4e-5 / 9e-4 mm; for Dormand-Prince 0.0044 / 0.031 kPa and 3e-5 / 1.2e-4 mm;
- the valve commands switch at the same ticks as the reference's (measured: all);
- fewer right-hand sides: at rtol 1e-6 Bogacki-Shampine took 45 103 against 62 320
  (0.72); at most 0.85 leaves room for another CPU's rounding of the step sequence;
- the design's draws (``DRAW_SOLVER``, rtol 1e-5) against ``eer validate``'s
  tolerances: the counts equal, ``t_3cycles_s`` within 2 ticks, the other outcomes
  within 2e-4 relative. Measured on 32 draws at five points: counts equal,
  t_3cycles_s one tick at most, the rest within 3.4e-5; the narrowest 95 % band of
  the sample design is 1e-3 half-wide, five times the allowance.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import P_KPA, X_MM

from pipeline.errors import ParameterError
from pipeline.model import Simulator, SolverOptions


@pytest.fixture(scope="module")
def reference(reference_run, fitted):
    """Dormand-Prince at rtol = atol = 1e-10 (PREDICT of the reference run's point)."""
    sim = Simulator.for_run(
        reference_run.meta,
        None,
        "predict",
        params=fitted,
        solver=SolverOptions(rtol=1e-10, atol=1e-10, explicit="dp45"),
    )
    return sim.run_result()


def _predict(reference_run, fitted, method, rtol, atol):
    """PREDICT with ``method`` in motion; at rest the Rosenbrock-W step from rtol 1e-6
    up, as ``LOOSE_METHODS`` (Dormand-Prince at rest there missed the 0.05 kPa target,
    2026-12-25)."""
    at_rest = "rosenbrock-w" if rtol >= 1e-6 else "explicit"
    sim = Simulator.for_run(
        reference_run.meta,
        None,
        "predict",
        params=fitted,
        solver=SolverOptions(rtol=rtol, atol=atol, explicit=method, at_rest=at_rest),
    )
    res = sim.run_result()
    assert res.status == 0
    return res


def test_solver_options_are_explicit_and_checked():
    """The default is the fit's and validate's: rtol 1e-7, atol 1e-9, Dormand-Prince in
    motion and at rest; nothing is chosen from the tolerance; bad names and values are
    refused with the valid ones."""
    d = SolverOptions()
    assert (d.rtol, d.atol, d.explicit, d.at_rest) == (1e-7, 1e-9, "dp45", "explicit")
    loose = SolverOptions(rtol=1e-5, atol=1e-7)
    assert (loose.explicit, loose.at_rest) == ("dp45", "explicit")
    assert SolverOptions.of({"rtol": 1e-6, "explicit": "bs23"}) == SolverOptions(
        rtol=1e-6, explicit="bs23"
    )
    with pytest.raises(ParameterError, match="expected one of dp45, bs23"):
        SolverOptions(explicit="rk45")
    with pytest.raises(ParameterError, match="expected one of explicit, rosenbrock-w"):
        SolverOptions(at_rest="auto")
    with pytest.raises(ParameterError, match="did you mean rtol"):
        SolverOptions.of({"rtoll": 1e-6})
    with pytest.raises(ParameterError, match="positive"):
        SolverOptions(atol=0.0)


@pytest.mark.parametrize("method", ["bs23", "dp45"])
@pytest.mark.parametrize("rtol, atol", [(1e-7, 1e-9), (1e-6, 1e-6)])
def test_both_methods_meet_the_accuracy_targets(
    reference_run, fitted, reference, method, rtol, atol
):
    res = _predict(reference_run, fitted, method, rtol, atol)
    ref = reference
    assert len(res.t) == len(ref.t)
    assert (res.signals[:, 8:] == ref.signals[:, 8:]).all()  # every switch at the same tick
    assert np.abs(res.signals[:, :4] - ref.signals[:, :4]).max() / 1e3 < P_KPA
    assert np.abs(res.signals[:, 4] - ref.signals[:, 4]).max() * 1e3 < X_MM


def test_bogacki_shampine_needs_fewer_right_hand_sides(reference_run, fitted):
    bs = _predict(reference_run, fitted, "bs23", 1e-6, 1e-6)
    dp = _predict(reference_run, fitted, "dp45", 1e-6, 1e-6)
    assert bs.stats[2] < 0.85 * dp.stats[2], (bs.stats, dp.stats)


def test_design_draws_at_their_tolerances_match_validates(reference_run, fitted):
    from pipeline.design.evaluate import predict
    from pipeline.design.settings import DRAW_SOLVER

    loose = predict(reference_run.meta, fitted, DRAW_SOLVER)
    tight = predict(reference_run.meta, fitted, {"rtol": 1e-7, "atol": 1e-9})
    for col in ("n_cycles", "cycles_to_setting", "setting_cycle"):
        assert loose[col] == tight[col], col
    assert abs(loose["t_3cycles_s"] - tight["t_3cycles_s"]) <= 2e-3 + 1e-9
    for col in ("p_t_end_bar", "E_rec_J", "E_stored_J", "E_W_J", "efficiency"):
        assert loose[col] == pytest.approx(tight[col], rel=2e-4), col
    assert loose["air_kg_per_cycle"] == pytest.approx(tight["air_kg_per_cycle"], rel=2e-4)
