"""The solver's options, apart from the experiment they simulate.

A :class:`SolverOptions` is every numerical choice of one simulation: the tolerances,
the step methods, whether steps span controller ticks, whether the cut-off exhaust
line is held at ambient, the knot spacing of a measured supply boundary and the first
trial step. It is frozen and compares by value, so one instance can serve many
simulators and be pickled to workers. docs/model.md, "Solver options", explains each.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass

from pipeline.errors import ParameterError

#: the options of ``eer design``'s draws and of quick looks (rtol 1e-5 to 1e-6): the
#: cheaper methods there (docs/model.md, "Solver options")
LOOSE_METHODS = {"explicit": "bs23", "at_rest": "rosenbrock-w"}
#: the explicit steps in motion: Dormand-Prince 5(4) (6 right-hand sides per step) or
#: Bogacki-Shampine 3(2) (3)
EXPLICIT_METHODS = ("dp45", "bs23")
#: the step while the piston is held at rest: the explicit method's, or the
#: Rosenbrock-W step of Shampine and Reichelt (ode23s), linearly implicit
AT_REST_METHODS = ("explicit", "rosenbrock-w")


@dataclass(frozen=True)
class SolverOptions:
    """Numerical options of one simulation [SI].

    Attributes
    ----------
    rtol : float
        Relative tolerance [-] (default 1e-7, the fit's and validate's).
    atol : float
        Absolute tolerance, times the per-state scale (0.2 m, 1 m/s, 1e5 Pa, 300 K,
        0.01 kg/s) (default 1e-9).
    explicit : {"dp45", "bs23"}
        The explicit step in motion: Dormand-Prince 5(4) (default) or Bogacki-Shampine
        3(2). At rtol >= 1e-6 the stiff exhaust line, not accuracy, holds the step
        back, and Bogacki-Shampine is as accurate against a rtol 1e-10 reference for
        1.2-1.3 times less CPU; at tighter tolerances accuracy sets the step and
        Dormand-Prince's order 5 keeps the mass balance 100 times closer.
    at_rest : {"explicit", "rosenbrock-w"}
        The step while the piston is held at rest (an end stop, or stuck):
        ``"explicit"`` (default) the explicit method's; ``"rosenbrock-w"`` the
        linearly implicit step (order 2, L-stable), which pays from rtol 1e-6 up, where
        the small chamber at the stop relaxes in microseconds (stiff), and takes more
        steps below (the fit's replay of ps6_pb1.0_vt3 at rtol 1e-7: 173 against 90 ms).
        Its steps end at every tick (their dense output is of order 2 only).
    span_ticks : bool
        Let a step span controller ticks (default; with a measured supply pressure only
        when it is knotted): the ticks inside a step read its dense output. False ends a
        step at every tick.
    settle_line : bool
        Hold the exhaust line at ambient pressure while it is cut off from chamber a and
        open only to the silencer, once near ambient (default;
        physics.settle_exhaust_line). False leaves its pressure to the solver.
    supply_spacing : int
        With a measured supply pressure (REPLAY): 1 (default) replays the samples,
        linear within each tick; more makes the boundary a least-squares line with a
        knot every that many ticks (pipeline.model.boundary.knotted_supply).
    h0 : float
        First trial step [s] (default 1e-5).

    Raises
    ------
    ParameterError
        A tolerance or step that is not a positive finite number, an unknown method,
        a spacing below 1.
    """

    rtol: float = 1e-7
    atol: float = 1e-9
    explicit: str = "dp45"
    at_rest: str = "explicit"
    span_ticks: bool = True
    settle_line: bool = True
    supply_spacing: int = 1
    h0: float = 1e-5

    def __post_init__(self):
        for name in ("rtol", "atol", "h0"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v > 0)
            ):
                raise ParameterError(f"solver option {name} = {v!r}: expected a positive number")
            object.__setattr__(self, name, float(v))
        for name, valid in (("explicit", EXPLICIT_METHODS), ("at_rest", AT_REST_METHODS)):
            if getattr(self, name) not in valid:
                raise ParameterError(
                    f"solver option {name} = {getattr(self, name)!r}: expected one of "
                    f"{', '.join(valid)}"
                )
        spacing = self.supply_spacing
        if isinstance(spacing, bool) or not isinstance(spacing, int) or spacing < 1:
            raise ParameterError(
                f"solver option supply_spacing = {spacing!r}: expected an integer >= 1"
            )
        for name in ("span_ticks", "settle_line"):
            object.__setattr__(self, name, bool(getattr(self, name)))

    @classmethod
    def of(cls, solver: SolverOptions | Mapping | None) -> SolverOptions:
        """``solver`` itself, the defaults with a mapping's values by name (a
        configuration's ``solver:`` section), or the defaults for None.

        Raises
        ------
        ParameterError
            An unknown option name (with the nearest valid one), or a bad value.
        """
        if solver is None:
            return cls()
        if isinstance(solver, SolverOptions):
            return solver
        valid = [f.name for f in dataclasses.fields(cls)]
        for name in solver:
            if name not in valid:
                near = difflib.get_close_matches(str(name), valid, n=1, cutoff=0.6)
                hint = f"; did you mean {near[0]}?" if near else ""
                raise ParameterError(
                    f"unknown solver option {name!r}{hint} (valid: {', '.join(valid)})"
                )
        return cls(**dict(solver))
