"""The compiled kernel against an independent integrator: ``solve_ivp`` on a real run.

``pipeline.model.baseline`` integrates the same physics (the Python copies of the
physics functions) with scipy's RK45, its own step control, valve-delay bookkeeping
and end stops found as solve_ivp events. Both replay the first cycle of
``ps6_pb1.0_vt4`` (its logged valve events, 2.12 s of rig time) with the committed fit
(``tests/data/sample_fit.json``); the supply line is the model's regulator, the
baseline having no measured-boundary input. The sensor gains are set to 0: the kernel
reports sensor readings, the baseline the states, and with zero gains they are the same.

Both are solved tight (kernel rtol = atol = 1e-10, baseline 1e-8), so what is left is
the baseline's own error. Measured on 2026-12-25 (b1fe965): x 1.2e-5 mm, pressures
1.3 Pa (p_b), force 0.0096 N, flows 1.1e-8 kg/s. The bounds below are about ten times
that, and five times (pressure) to a hundred times (x) tighter than the targets of
``benchmarks/simulate.py`` (0.01 mm, 0.05 kPa at rtol 1e-6), so a kernel that steps,
switches valves or stops the piston differently from the independent integrator fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import RAW, SAMPLE_FIT

from pipeline.cycles import find_cycles
from pipeline.ingest import read_run
from pipeline.model import ParameterSet, Simulator
from pipeline.model.baseline import simulate_solve_ivp

RUN = "ps6_pb1.0_vt4"
#: kernel tolerance of the reference, baseline tolerance (rtol = atol, scaled per state)
KERNEL_TOL, BASELINE_TOL = 1e-10, 1e-8
#: bounds on the largest difference over all samples: x [m], pressures [Pa], force [N],
#: flows [kg/s]
X_M, P_PA, FORCE_N, Q_KG_S = 1e-7, 10.0, 0.1, 1e-7
#: columns of the baseline's output (and the first eight of the kernel's signals)
P_COLS, X_COL, F_COL, Q_COLS = slice(0, 4), 4, 5, slice(6, 8)


@pytest.fixture(scope="module")
def both():
    run = read_run(RAW / f"{RUN}.mcap")
    cycles = find_cycles(run.data)
    data = run.data[run.data["t"] <= float(cycles["t_end"].iloc[0])]
    gains = {"g_pa": 0.0, "g_pb": 0.0, "g_pt": 0.0, "g_ps": 0.0}
    params = ParameterSet.from_file_or_name(str(SAMPLE_FIT)).with_values(gains)

    def sim(tol):
        return Simulator.for_run(
            run.meta, data[["t", "val1", "val2", "val3"]], "replay",
            params=params, solver={"rtol": tol, "atol": tol},
        )  # fmt: skip

    kernel = sim(KERNEL_TOL).run()
    baseline = simulate_solve_ivp(sim(BASELINE_TOL), BASELINE_TOL, BASELINE_TOL)
    return kernel[:, :8], baseline


def test_the_run_moves_the_piston_and_fills_the_tank(both):
    """The compared cycle is a real one: a full stroke out and back, the tank filled."""
    kernel, _ = both
    x = kernel[:, X_COL]
    assert x.max() == pytest.approx(0.2, abs=1e-6) and x[-1] == pytest.approx(0.0, abs=1e-6)
    assert kernel[-1, 2] - kernel[0, 2] > 0.5e5  # p_t rose by more than 0.5 bar


def test_kernel_and_solve_ivp_agree_on_a_real_run(both):
    kernel, baseline = both
    assert np.isfinite(baseline).all()
    diff = np.abs(kernel - baseline)
    assert diff[:, X_COL].max() < X_M, diff[:, X_COL].max()
    assert diff[:, P_COLS].max() < P_PA, diff[:, P_COLS].max(axis=0)
    assert diff[:, F_COL].max() < FORCE_N, diff[:, F_COL].max()
    assert diff[:, Q_COLS].max() < Q_KG_S, diff[:, Q_COLS].max(axis=0)
