"""The stick state of the friction law (u_tanh = 0, docs/model.md "Friction").

Hand values for the law itself; for the kernel, the replay of a real stall of the
sample campaign: ``ps5_pb0.5_vt2`` stands still at 182.8 mm from 5.66 to 5.98 s (its
recovery stroke stalls as the tank fills), with the committed parameter set
``tests/data/sample_fit.json`` (the default 27-run fit of version 0.5, which used the
smooth law u_tanh = 1 mm/s; here replayed with both laws). The smooth law is the
contrast that shows the stall checks can fail.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import RAW

from pipeline.model.physics import friction, static_friction

FIT = Path(__file__).parent / "data" / "sample_fit.json"
#: f_s f_c beta mu u_s delta u_e, then u_tanh
LAW = (110.0, 80.0, 10.0, 5.0, 0.01, 1.0, 0.1)


def test_static_friction_holds_below_break_away_and_lets_go_above():
    f_s, length = 100.0, 0.2
    # mid-stroke: friction balances the applied force up to f_s, then stays at f_s
    assert static_friction(40.0, 0.1, length, f_s) == 40.0
    assert static_friction(-99.9, 0.1, length, f_s) == -99.9
    assert static_friction(150.0, 0.1, length, f_s) == 100.0
    assert static_friction(-150.0, 0.1, length, f_s) == -100.0
    # on a stop pushed into, the stop carries it all; pulled away, friction holds
    assert static_friction(500.0, length, length, f_s) == 0.0
    assert static_friction(-500.0, 0.0, length, f_s) == 0.0
    assert static_friction(-60.0, length, length, f_s) == -60.0
    assert static_friction(60.0, 0.0, length, f_s) == 60.0


def test_sign_law_at_u_tanh_zero_is_the_stribeck_curve_times_sgn():
    # u = 1 cm/s: 80 + 30 e^-1 + 10 * 0.01 = 91.136 N, whatever the sign's smoothing
    assert friction(0.01, *LAW, 0.0) == pytest.approx(91.136, rel=1e-4)
    assert friction(-0.01, *LAW, 0.0) == pytest.approx(-91.136, rel=1e-4)
    # a tiny speed already carries the full break-away force (no creep region) ...
    assert friction(1e-9, *LAW, 0.0) == pytest.approx(110.0, rel=1e-6)
    # ... where the smooth law gives almost nothing
    assert abs(friction(1e-9, *LAW, 1e-3)) < 1e-3
    assert friction(0.0, *LAW, 0.0) == 0.0  # u = 0 is the kernel's stick state


def _replay(u_tanh: float):
    from pipeline import read_run
    from pipeline.model import ParameterSet
    from pipeline.validate.core import simulate_run

    run = read_run(RAW / "ps5_pb0.5_vt2.mcap")
    params = ParameterSet.load(FIT).with_values({"u_tanh": u_tanh})
    sim = simulate_run(run, params, "replay", {"rtol": 1e-7, "atol": 1e-9}, {})
    return run, params, sim


@pytest.fixture(scope="module")
def stall():
    """Replays of the stalling run with the stick law and with the smooth law."""
    return _replay(0.0), _replay(1e-3)


def _still_spans(t, x, length, min_s):
    """(start, end) index pairs where x is exactly constant mid-stroke for >= min_s."""
    still = (np.diff(x) == 0.0) & (x[1:] > 0.005) & (x[1:] < length - 0.005)
    spans, i = [], 0
    while i < still.size:
        if still[i]:
            j = i
            while j < still.size and still[j]:
                j += 1
            if t[j] - t[i] >= min_s:
                spans.append((i, j))
            i = j
        else:
            i += 1
    return spans


def test_stick_state_holds_the_piston_through_the_measured_stall(stall):
    (run, _, sim), (_, _, smooth) = stall
    length = run.meta.stroke_mm * 1e-3
    t, x = sim["t"].to_numpy(), sim["x"].to_numpy()
    spans = _still_spans(t, x, length, 0.2)
    assert len(spans) == 1, spans
    i, j = spans[0]
    # the bench stood still from 5.66 to 5.98 s at 182.8 mm: the model's stall overlaps
    # it by most of its length, within 5 mm (the fit's position error in this stroke)
    overlap = min(t[j], 5.98) - max(t[i], 5.66)
    assert overlap > 0.2, (t[i], t[j])
    assert abs(x[i] - 0.1828) < 5e-3
    # held by friction: the rod carries no force to the load (as the sensor reads,
    # -0.1 to 0.8 N), and the piston does not creep at all
    assert np.abs(sim["force"].to_numpy()[i + 1 : j]).max() < 1e-9
    # the smooth law creeps through the same window: more than 0.2 mm
    xs = smooth["x"].to_numpy()
    assert abs(xs[j] - xs[i]) > 2e-4
    assert not _still_spans(t, xs, length, 0.2)


def test_piston_breaks_away_when_the_pneumatic_force_exceeds_f_s(stall):
    (run, params, sim), _ = stall
    length = run.meta.stroke_mm * 1e-3
    t, x = sim["t"].to_numpy(), sim["x"].to_numpy()
    i, j = _still_spans(t, x, length, 0.2)[0]
    # the pneumatic force from the simulated chamber pressures (true pressures: the
    # sensor gains undone), written out here from the bore and rod
    v = params.values()
    p_amb = run.meta.ambient_pressure_pa
    bore, rod = run.meta.bore_mm * 1e-3, run.meta.rod_mm * 1e-3
    a_a, a_r = math.pi / 4 * bore**2, math.pi / 4 * rod**2
    pa = p_amb + (sim["p_a"].to_numpy() - p_amb) / (1.0 + v["g_pa"])
    pb = p_amb + (sim["p_b"].to_numpy() - p_amb) / (1.0 + v["g_pb"])
    f_app = pa * a_a - pb * (a_a - a_r) - p_amb * a_r
    f_s = v["f_s"]
    held = np.abs(f_app[i + 1 : j])
    assert held.max() <= f_s * (1 + 1e-6)  # never above break-away while held
    # it lets go between the last still tick and the next, as |F| crosses f_s
    assert abs(f_app[j + 1]) > 0.98 * f_s
    assert x[j + 1] != x[j]


def test_stick_law_keeps_the_mechanical_energy_books(stall):
    """Over the whole replay of the stalling run with the stick law:
    W_gas - p_amb A_r dx = E_friction + E_impacts (+ kinetic energy at the end), the
    friction only dissipates, and the impacts and landings on the stick state only
    take energy."""
    from pipeline.model import OperatingPoint, Simulator, SolverOptions, ValveSchedule
    from pipeline.model.layout import Y_EFRIC, Y_EIMPACT, Y_V, Y_WGAS, Y_X

    (run, params, _), _ = stall
    d = run.data
    op = OperatingPoint.from_meta(run.meta)
    t = d["t"].to_numpy(dtype=float)
    sim = Simulator(
        op,
        params,
        valves=ValveSchedule.from_table(d),
        t=t,
        supply=d["p_s"].to_numpy(dtype=float),
        solver=SolverOptions(rtol=1e-7, atol=1e-9),
        record_states=True,
    )
    res = sim.run_result()
    assert res.status == 0
    st = res.states
    w_gas = st[-1, Y_WGAS]
    w_amb = run.meta.ambient_pressure_pa * op.area_r * (st[-1, Y_X] - st[0, Y_X])
    e_kin = 0.5 * (run.meta.load_mass_kg + params.values()["m_p"]) * st[-1, Y_V] ** 2
    balance = w_gas - w_amb - st[-1, Y_EFRIC] - st[-1, Y_EIMPACT] - e_kin
    assert abs(balance) < 1e-6 * abs(w_gas) + 1e-3  # [J]: 154 J of net gas work, closes to ~1e-8 J
    assert np.all(np.diff(st[:, Y_EIMPACT]) >= 0.0)
    assert np.all(np.diff(st[:, Y_EFRIC]) >= -1e-9 * st[-1, Y_EFRIC])
