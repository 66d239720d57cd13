"""One worker pool for several sets of runs (the fit's stages) gives each set its own runs.

Real runs of the sample campaign, cut short: the screen-like set (every 20th sample,
the first cycle) and the fit-like set (every 5th sample) live in the same two worker
processes; every simulation must equal the one of a serial evaluator of that set alone,
to the bit (the fit's result must not depend on how its workers are shared), also
with two serial evaluators alive at once.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.calibrate.evaluators import Evaluator, EvaluatorPool, RunSubset
from pipeline.calibrate.objective import Objective
from pipeline.calibrate.problem import Residuals, prepare_run
from pipeline.model import ParameterSet

SIG = ("x", "p_a", "p_b", "p_t")
NAMES = ["A_bo", "f_s", "g_pa"]
SOLVER = {"rtol": 1e-7, "atol": 1e-9}


@pytest.fixture(scope="module")
def sets(raw_dir):
    from pipeline import read_run

    runs = []
    for rid in ("ps5_pb1.5_vt2", "ps7_pb0.5_vt4", "ps6_pb1.0_vt3"):
        r = read_run(raw_dir / f"{rid}.mcap")
        runs.append(SimpleNamespace(meta=r.meta, data=r.data[r.data["t"] <= 2.5]))
    fit = [prepare_run(r, SIG, 5, supply=True) for r in runs]
    screen = [prepare_run(r, SIG, 20, 1, supply=True) for r in runs[:2]]
    return {"fit": fit, "screen": screen}


def _base():
    return ParameterSet.named("yu2021-table1")


def test_shared_pool_equals_one_serial_evaluator_per_set(sets):
    vectors = [np.array([6.5e-6, 120.0, 0.01]), np.array([1.2e-5, 90.0, -0.005])]
    with EvaluatorPool(sets, _base(), NAMES, SOLVER, workers=2) as pool:
        assert pool.workers == 2
        shared = {k: pool.evaluator(k).simulate(vectors) for k in sets}
        # an evaluator of the pool does not own it: closing one keeps the workers
        pool.evaluator("screen").close()
        again = pool.evaluator("fit").simulate(vectors[:1], runs=[2])
        sub = RunSubset(pool.evaluator("fit"), [2, 0]).simulate(vectors[1:])
        # the workers' state went through one file, which lives as long as the pool
        state = Path(pool._payload) / "state.pickle"
        assert state.is_file() and state.stat().st_size > 0
    assert not state.parent.exists()
    # two serial evaluators alive at once, called in turn: each keeps its own runs
    with (
        Evaluator(sets["fit"], _base(), NAMES, SOLVER, 1) as ev_fit,
        Evaluator(sets["screen"], _base(), NAMES, SOLVER, 1) as ev_screen,
    ):
        alone = {"screen": ev_screen.simulate(vectors), "fit": ev_fit.simulate(vectors)}
    for k in sets:
        for a, b in zip(alone[k], shared[k], strict=True):
            for x, y in zip(a, b, strict=True):
                assert isinstance(x, np.ndarray) and np.array_equal(x, y)
    # the two sets really are different runs in the workers (cut and decimated apart)
    assert shared["screen"][0][0].shape[0] < shared["fit"][0][0].shape[0]
    assert np.array_equal(again[0][0], shared["fit"][0][2])
    assert np.array_equal(sub[0][0], shared["fit"][1][2])
    assert np.array_equal(sub[0][1], shared["fit"][1][0])


def test_jacobian_of_some_columns_equals_those_of_the_full_one(sets):
    items = sets["screen"]
    v = np.array([6.5e-6, 120.0, 0.01])
    with Evaluator(items, _base(), NAMES, SOLVER, 1) as ev:
        res = Residuals(items, list(SIG), [5e-6, 1e4, 1e4, 1e4], [1.0] * 4)
        obj = Objective(
            ev,
            res,
            range(len(items)),
            NAMES,
            [6.5e-9, 0.12, 1e-4],
            [1e-6, 10, -0.03],
            [1e-4, 500, 0.03],
        )
        full = obj.jacobian_at(v)
        n0 = ev.n_sim
        part = obj.jacobian_at(v, columns=[1])
        assert ev.n_sim - n0 == len(items)  # f_s only: one perturbed simulation per run
    assert np.abs(full[:, 1]).max() > 0
    assert np.array_equal(part[:, 1], full[:, 1])
    assert not part[:, 0].any() and not part[:, 2].any()


def test_every_batch_is_reported_to_on_batch(sets):
    """``on_batch`` hears the number of simulations of each ``simulate`` call, also
    through a ``RunSubset`` (the fit's progress bar advances batch by batch)."""
    v = np.array([6.5e-6, 120.0, 0.01])
    heard: list[int] = []
    with EvaluatorPool(sets, _base(), NAMES, SOLVER, workers=1) as pool:
        ev = pool.evaluator("screen")
        sub = RunSubset(pool.evaluator("fit"), [2, 0])
        assert ev.on_batch is None and sub.on_batch is None
        ev.simulate([v, v, v])  # 2 runs x 3 vectors
        ev.on_batch = heard.append
        sub.on_batch = heard.append  # set on the wrapped evaluator
        ev.simulate([v, v])
        sub.simulate([v])
    assert heard == [4, 2]
    assert ev.n_sim == 10 and sub.n_sim == 2
