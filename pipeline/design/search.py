"""Which points a design evaluates: the full grid, or an NSGA-II search of the box.

``grid`` (default): every combination of the SPEC's levels; right for three factors
at the bench's setting resolution.

``nsga2``: pymoo's NSGA-II over the box the levels span (each factor's first to last
level), for finer or larger spaces. Decision variables are rounded to the SPEC's
step (the bench's setting resolution), so the search proposes settings one can dial
in. Each generation's population is simulated in parallel (nominal parameters, no
draws); constraints on predicted columns become NSGA-II inequality constraints
(constraints on bands are left to the recommendation). The final population, without
duplicates, is the design's points; they then get their bands like grid points.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from pipeline.design.campaign import FACTORS
from pipeline.design.evaluate import OUTCOMES
from pipeline.design.space import Space

SEARCHES = ("grid", "nsga2")
#: objective value given to a point that does not simulate (NSGA-II minimises) [-]
PENALTY = 1e9


def _steps(space: Space) -> dict[str, float]:
    """Rounding resolution per factor: the spacing of its levels (0 for a fixed factor)."""
    return {f: float(np.min(np.diff(v))) if len(v) > 1 else 0.0 for f, v in space.levels.items()}


def nsga2_points(
    space: Space,
    evaluate: Callable[[pd.DataFrame], list[dict]],
    objectives,
    constraints=(),
    *,
    population: int = 24,
    generations: int = 8,
    seed: int = 0,
) -> pd.DataFrame:
    """Points of an NSGA-II search (pymoo) of ``space``'s box.

    Parameters
    ----------
    space : Space
        Levels; the varied factors span the box, fixed ones stay fixed.
    evaluate : callable
        ``points -> list of evaluate_point results`` (nominal only), one per row.
    objectives : sequence of (column, "max" | "min")
        Predicted columns of :data:`OUTCOMES` (factors allowed too).
    constraints : sequence of Constraint
    population, generations : int
        NSGA-II population size and number of generations.
    seed : int

    Returns
    -------
    DataFrame
        The final population's distinct points (``FACTORS`` columns).
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    varied = space.varied
    steps = _steps(space)
    fixed = {f: float(space.levels[f][0]) for f in FACTORS if f not in varied}
    lows = np.array([space.bounds(f)[0] for f in varied])
    highs = np.array([space.bounds(f)[1] for f in varied])
    usable = [c for c in constraints if c.column in OUTCOMES or c.column in FACTORS]

    def to_points(x: np.ndarray) -> pd.DataFrame:
        cols = {}
        for j, f in enumerate(varied):
            lo = lows[j]
            v = lo + np.round((x[:, j] - lo) / steps[f]) * steps[f]
            cols[f] = np.round(np.clip(v, lows[j], highs[j]), 12)
        for f, v in fixed.items():
            cols[f] = np.full(len(x), v)
        return pd.DataFrame({f: cols[f] for f in FACTORS})

    def column(points, results, col):
        if col in FACTORS:
            return points[col].to_numpy(dtype=float)
        return np.array([(r["nominal"] or {}).get(col, np.nan) for r in results], dtype=float)

    class DesignProblem(Problem):
        def __init__(self):
            super().__init__(
                n_var=len(varied),
                n_obj=len(objectives),
                n_ieq_constr=len(usable),
                xl=lows,
                xu=highs,
            )

        def _evaluate(self, x, out, *args, **kwargs):
            points = to_points(np.atleast_2d(x))
            results = evaluate(points)
            f = []
            for col, sense in objectives:
                y = column(points, results, col) * (-1.0 if sense == "max" else 1.0)
                f.append(np.where(np.isfinite(y), y, PENALTY))
            out["F"] = np.column_stack(f)
            if usable:
                g = []
                for c in usable:
                    y = column(points, results, c.column)
                    gi = y - c.value if c.op == "<=" else c.value - y
                    g.append(np.where(np.isfinite(gi), gi, PENALTY))
                out["G"] = np.column_stack(g)

    res = minimize(
        DesignProblem(),
        NSGA2(pop_size=int(population)),
        ("n_gen", int(generations)),
        seed=int(seed),
        verbose=False,
    )
    x = res.pop.get("X")
    return to_points(np.atleast_2d(x)).drop_duplicates().reset_index(drop=True)
