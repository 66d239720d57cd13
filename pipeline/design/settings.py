"""Settings of the design's simulations that its options show (light: ``eer design
--help`` reads them without loading numpy)."""

from __future__ import annotations

from pipeline.model.options import LOOSE_METHODS

#: Solver tolerances of the draws' simulations (``--draw-rtol``, ``--draw-atol``). The
#: nominal point is simulated at ``eer validate``'s (rtol 1e-7, atol 1e-9), so that it
#: equals validate's predict mode; the draws only spread it. At rtol 1e-5 the step in
#: motion is Bogacki-Shampine 3(2), the Rosenbrock-W step at rest (``model.options.
#: LOOSE_METHODS``). Measured on 32
#: draws of data/fit/params.json at five operating points (ps5_pb0.5_vt2, ps6_pb1.0_vt4,
#: ps7_pb1.5_vt5, ps7_pb0.5_vt3, ps5_pb1.5_vt5): the counts equal those at rtol 1e-7,
#: t_3cycles_s is within one tick, and every other outcome agrees within 3.4e-5 relative,
#: against band half-widths of 1e-3 at the narrowest (1.5e-3 to 3e-3 median); a draw
#: costs 0.62 times a simulation at rtol 1e-7 (docs/design.md, "Cost").
DRAW_SOLVER = {"rtol": 1e-5, "atol": 1e-7, **LOOSE_METHODS}
