"""PREDICT's end-of-stroke detection follows the declared stroke.

The bench controller counts the piston as extended at the stroke less 0.5 mm and as
retracted at 0.5 mm (``ControllerSettings.end_margin_m``), on any cylinder the run's
metadata declares (``stroke_mm``), unless ``x_extended_m``/``x_retracted_m`` are set.
Checked on a simulated 150 mm cylinder (yu2021-table1, conventional exhaust, whose
stop rule runs exactly ``conventional_cycles`` = 4 cycles; and a recovery run).

Tolerances: END_MM, the arrival threshold's 0.5 mm plus the distance the piston moves
in the 1 ms tick between crossing it and the controller reading it (at most
0.4 m/s x 1 ms = 0.4 mm): an extension's Val2 stays on until x >= stroke - 0.5 mm,
so the furthest extension of every cycle lies within 0.5 mm of the stroke end (the
piston then rests on its stop: exactly the stroke).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.cycles import find_cycles
from pipeline.errors import ModelError
from pipeline.model import ControllerSettings, OperatingPoint, ParameterSet, Simulator
from pipeline.model.layout import K_NAMES

STROKE_MM = 150.0
END_MM = 0.5


@pytest.fixture(scope="module")
def table1():
    return ParameterSet.named("yu2021-table1")


def _predict(table1, recovery):
    op = OperatingPoint(6.0, 1.0, 4.0, recovery=recovery, stroke_mm=STROKE_MM)
    res = Simulator(op, table1).run_result()
    assert res.status == 0, res.status  # the run ended by the controller's stop rules
    return res.frame()


@pytest.mark.parametrize("recovery", [False, True])
def test_a_150_mm_cylinder_reaches_its_ends_and_counts_its_cycles(table1, recovery):
    df = _predict(table1, recovery)
    stroke = STROKE_MM * 1e-3
    cyc = find_cycles(df, stroke=stroke)
    if not recovery:
        assert len(cyc) == 4  # ControllerSettings.conventional_cycles
    else:  # one cycle after the one in which the tank reached its setting
        assert 2 <= len(cyc) <= 10
        reached = cyc.index[cyc.exhaust == "tank"]
        assert len(reached) >= 1
    # every extension arrived at the 150 mm stop, and every retraction back at 0
    assert np.all(np.abs(cyc.x_max - stroke) <= END_MM * 1e-3)
    assert cyc.extend_s.notna().all() and cyc.retract_s.notna().all()
    # Val2 goes off (the retraction starts) only once the piston is past 149.5 mm,
    # Val2 comes on again (the next extension) only once it is back below 0.5 mm
    x = df.x.to_numpy()
    v2 = df.val2.to_numpy()
    off = np.flatnonzero(v2[:-1] & ~v2[1:])
    on = np.flatnonzero(~v2[:-1] & v2[1:])[1:]
    assert off.size == len(cyc) and on.size == len(cyc) - 1
    assert np.all(x[off] >= stroke - END_MM * 1e-3)
    assert np.all(x[on + 1] <= END_MM * 1e-3)


def test_end_positions_follow_the_stroke_unless_set():
    k = dict(zip(K_NAMES, ControllerSettings().vector(0.2), strict=True))
    assert k["x_extended_m"] == 0.1995 and k["x_retracted_m"] == 0.0005
    assert ControllerSettings().end_positions(0.15) == (0.1495, 0.0005)
    assert ControllerSettings(end_margin_m=1e-3).end_positions(0.1) == (0.099, 0.001)
    assert ControllerSettings(x_extended_m=0.12).end_positions(0.15) == (0.12, 0.0005)
    with pytest.raises(ModelError, match="within the 100 mm stroke"):
        ControllerSettings(x_extended_m=0.1995).vector(0.1)
