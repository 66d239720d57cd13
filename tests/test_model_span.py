"""Solver steps that span controller ticks (``Simulator(span_ticks=True)``, the default).

Without a measured supply pressure a step may cover several 1 ms ticks: the ticks
inside it read the step's dense output, and a valve switch the controller orders for
a time inside the step cuts the step there (docs/model.md, "Steps that span ticks").
Checked here against the kernel that ends a step at every tick and against a
reference at rtol = atol = 1e-10, on the sample fit (``tests/data/sample_fit.json``)
and on the measured run ps6_pb1.0_vt4.

Tolerances:

- 0.05 kPa and 0.01 mm: the kernel's accuracy targets (``test_model_numerics``);
- the valve commands: the controller acts on sensor readings that differ by less
  than 0.05 kPa and 0.01 mm, so a threshold crossing may move by one tick, no more;
- at least 10 % fewer right-hand sides: measured 22 % on this run (134 917 against
  173 809, docs/model.md); the count is deterministic for a given machine, and a
  10 % margin leaves room for another CPU's rounding of the step sequence.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import P_KPA, X_MM

from pipeline.model import Simulator, SolverOptions
from pipeline.model.options import LOOSE_METHODS


def _predictor(reference_run, params, **kw):
    """The PREDICT simulator of ``reference_run``'s operating point."""
    return Simulator.for_run(reference_run.meta, None, "predict", params=params, solver=kw)


@pytest.mark.parametrize("rtol, atol", [(1e-7, 1e-9), (1e-6, 1e-6)])
def test_spanning_steps_predict_the_same_run(reference_run, fitted, rtol, atol):
    # from rtol 1e-6 up the loose methods (Bogacki-Shampine, Rosenbrock-W at rest)
    base = _predictor(
        reference_run, fitted, rtol=rtol, atol=atol, **(LOOSE_METHODS if rtol >= 1e-6 else {})
    )
    span = base.run_result()
    tick = Simulator(base.op, fitted, solver=replace(base.solver, span_ticks=False)).run_result()
    assert span.status == 0 and tick.status == 0
    assert abs(len(span.t) - len(tick.t)) <= 1
    n = min(len(span.t), len(tick.t))
    # the valve commands switch at the same ticks, give or take one
    for j in range(8, 11):
        a = np.flatnonzero(np.diff(span.signals[:n, j]))
        b = np.flatnonzero(np.diff(tick.signals[:n, j]))
        assert a.size == b.size and a.size > 0
        assert np.max(np.abs(a - b)) <= 1
    # away from the switching ticks the states agree within the accuracy targets
    moved = np.zeros(n, dtype=bool)
    for j in range(8, 11):
        for i in np.flatnonzero(span.signals[:n, j] != tick.signals[:n, j]):
            moved[max(i - 1, 0) : i + 40] = True  # a switch one tick apart: 40 ms after
    keep = ~moved
    assert keep.sum() > 0.9 * n
    dp = np.abs(span.signals[:n, :4] - tick.signals[:n, :4])[keep]
    assert dp.max() / 1e3 < P_KPA
    assert np.abs(span.signals[:n, 4] - tick.signals[:n, 4])[keep].max() * 1e3 < X_MM
    assert span.stats[2] < 0.9 * tick.stats[2]


def test_spanning_steps_against_the_tight_reference(reference_run, fitted):
    """The predicted run at validate's tolerances against rtol = atol = 1e-10."""
    sim = _predictor(reference_run, fitted, rtol=1e-7, atol=1e-9)
    res = sim.run_result()
    ref = Simulator(sim.op, fitted, solver=SolverOptions(rtol=1e-10, atol=1e-10)).run_result()
    assert (res.signals[:, 8:] == ref.signals[: len(res.t), 8:]).all()
    assert np.abs(res.signals[:, :4] - ref.signals[: len(res.t), :4]).max() / 1e3 < P_KPA
    assert np.abs(res.signals[:, 4] - ref.signals[: len(res.t), 4]).max() * 1e3 < X_MM


def test_a_measured_supply_keeps_a_step_boundary_at_every_tick(reference_run, fitted):
    """REPLAY with the logged p_s (the fit's and validate's replay) does not span: the
    option changes nothing, to the bit, within one process."""
    table = reference_run.data
    kw = {"rtol": 1e-7, "atol": 1e-9}
    a = Simulator.for_run(reference_run.meta, table, "replay", params=fitted, solver=kw)
    b = Simulator(
        a.op,
        fitted,
        valves=a.valves,
        t=a.t,
        supply=table["p_s"].to_numpy(dtype=float),
        solver=replace(a.solver, span_ticks=False),
    )
    ra, rb = a.run_result(), b.run_result()
    assert np.array_equal(ra.signals, rb.signals, equal_nan=True)
    assert np.array_equal(ra.stats, rb.stats)
    # one step boundary per tick at least: as many accepted steps as ticks
    assert ra.stats[0] >= len(ra.t) - 1
