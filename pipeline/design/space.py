"""The design space: factor levels from a SPEC, or the fitted campaign's ranges by default.

SPEC (``eer design --space``): comma-separated ``factor=start:stop:step`` over
:data:`~pipeline.design.campaign.FACTORS` in bench units (bar gauge, L, kg); a
factor given as one value is held fixed. ``stop`` is included when it lies on the
step's grid (to 1e-9 of a step). Factors the SPEC does not name take their default
levels.

Default: each factor spans the values of the runs the parameters were fitted on
(the sample campaign: p_s 5-7 bar, p_b 0.5-1.5 bar, V_t 2-5 L) with the campaign's
own step, and the step of the factor with the fewest levels is halved until the
grid has at least :data:`MIN_POINTS` points (sample campaign: 5 x 5 x 4 = 100,
all 36 measured points among them). The load is held at the campaign's.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.design.campaign import FACTORS, SETTINGS, Campaign
from pipeline.errors import ParameterError

#: fewest points of the default design
MIN_POINTS = 100
#: most points of a grid; a larger space is searched (``--search nsga2``)
MAX_GRID_POINTS = 20_000
#: relative tolerance of "on the grid" and "inside the fitted range" [-]
TOL = 1e-9


@dataclass(frozen=True)
class Space:
    """Levels of every factor [bench units]; a factor with one level is held fixed.

    Attributes
    ----------
    levels : dict
        ``factor -> ndarray`` of increasing values, for every name of ``FACTORS``.
    spans : dict
        ``factor -> (min, max)`` the model was fitted on.
    """

    levels: dict
    spans: dict

    @property
    def n_points(self) -> int:
        """Points of the full grid."""
        return math.prod(len(v) for v in self.levels.values())

    @property
    def varied(self) -> list[str]:
        """Factors with more than one level."""
        return [f for f in FACTORS if len(self.levels[f]) > 1]

    def bounds(self, factor: str) -> tuple[float, float]:
        """Smallest and largest level of ``factor`` [its unit]."""
        v = self.levels[factor]
        return float(v[0]), float(v[-1])

    def grid(self) -> pd.DataFrame:
        """Every combination of the levels, one row per point (``FACTORS`` columns)."""
        mesh = np.meshgrid(*(self.levels[f] for f in FACTORS), indexing="ij")
        return pd.DataFrame({f: m.ravel() for f, m in zip(FACTORS, mesh, strict=True)})

    def outside(self) -> dict[str, list[float]]:
        """Levels outside the fitted spans, per factor (empty: no extrapolation)."""
        out = {}
        for f in FACTORS:
            lo, hi = self.spans[f]
            bad = [float(v) for v in self.levels[f] if not _within(v, lo, hi)]
            if bad:
                out[f] = bad
        return out

    def extrapolated(self, points: pd.DataFrame) -> np.ndarray:
        """True for each row of ``points`` with a factor outside the fitted span."""
        mask = np.zeros(len(points), dtype=bool)
        for f in FACTORS:
            lo, hi = self.spans[f]
            v = points[f].to_numpy(dtype=float)
            mask |= ~np.array([_within(x, lo, hi) for x in v], dtype=bool)
        return mask


def _within(v: float, lo: float, hi: float) -> bool:
    scale = max(abs(lo), abs(hi), 1.0)
    return lo - TOL * scale <= v <= hi + TOL * scale


def levels_from_range(start: float, stop: float, step: float) -> np.ndarray:
    """``start, start + step, ...`` up to ``stop`` (included when on the grid) [unit]."""
    n = math.floor((stop - start) / step + TOL) + 1
    return np.round(start + step * np.arange(n), 12)


def parse_spec(text: str) -> dict[str, np.ndarray]:
    """Parse a SPEC into ``factor -> levels``.

    Parameters
    ----------
    text : str
        ``"supply_pressure_bar=5:7:0.5,tank_volume_l=4"`` [bench units].

    Raises
    ------
    ParameterError
        One line naming the item and its defect (unknown factor with the nearest
        valid name, a number that does not parse, a step that is not positive, a
        stop below the start, a factor given twice).
    """
    out: dict[str, np.ndarray] = {}
    items = [s.strip() for s in (text or "").split(",")]
    if not any(items):
        raise ParameterError("--space: empty SPEC (expected factor=start:stop:step, ...)")
    for item in items:
        if not item:
            raise ParameterError(f"--space {text!r}: empty item (two commas in a row?)")
        if item.count("=") != 1:
            raise ParameterError(
                f"--space item {item!r}: expected factor=start:stop:step or factor=value"
            )
        name, rhs = (s.strip() for s in item.split("="))
        if name not in FACTORS:
            near = difflib.get_close_matches(name, FACTORS, n=1, cutoff=0.4)
            hint = f"; did you mean {near[0]}?" if near else ""
            raise ParameterError(
                f"--space item {item!r}: unknown factor {name!r}{hint} (factors: {', '.join(FACTORS)})"
            )
        if name in out:
            raise ParameterError(f"--space: factor {name} given twice")
        parts = rhs.split(":")
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise ParameterError(
                f"--space item {item!r}: {rhs!r} is not start:stop:step or a number"
            ) from None
        if len(nums) not in (1, 3) or not all(math.isfinite(v) for v in nums):
            raise ParameterError(
                f"--space item {item!r}: expected start:stop:step (3 finite numbers) or one value"
            )
        if len(nums) == 1:
            out[name] = np.array(nums)
            continue
        start, stop, step = nums
        if step <= 0:
            raise ParameterError(f"--space item {item!r}: step {step:g} must be positive")
        if stop < start:
            raise ParameterError(f"--space item {item!r}: stop {stop:g} is below start {start:g}")
        out[name] = levels_from_range(start, stop, step)
    for name, v in out.items():
        if name != "critical_pressure_bar" and np.any(v <= 0):
            raise ParameterError(f"--space: {name} must be positive (got {v.min():g})")
        if np.any(v < 0):
            raise ParameterError(f"--space: {name} must not be negative (got {v.min():g})")
    return out


def default_levels(campaign: Campaign, min_points: int = MIN_POINTS) -> dict[str, np.ndarray]:
    """The fitted campaign's ranges, refined to at least ``min_points`` points.

    Each of ``SETTINGS`` starts at its campaign values' span with the smallest
    spacing between them; the step of the factor with the fewest levels (the
    first in ``SETTINGS`` order on a tie) is halved until the grid is large
    enough. A factor with one campaign value stays fixed. The load is fixed at
    the campaign's median.
    """
    steps: dict[str, float] = {}
    spans: dict[str, tuple[float, float]] = {}
    for f in SETTINGS:
        vals = campaign.values(f)
        spans[f] = (float(vals[0]), float(vals[-1]))
        steps[f] = float(np.min(np.diff(vals))) if vals.size > 1 else 0.0

    def levels(f):
        lo, hi = spans[f]
        return np.array([lo]) if steps[f] == 0 else levels_from_range(lo, hi, steps[f])

    out = {f: levels(f) for f in SETTINGS}
    refinable = [f for f in SETTINGS if steps[f] > 0]
    while refinable and math.prod(len(v) for v in out.values()) < min_points:
        f = min(refinable, key=lambda k: (len(out[k]), SETTINGS.index(k)))
        steps[f] /= 2.0
        out[f] = levels(f)
    out["load_mass_kg"] = np.array([campaign.base()["load_mass_kg"]])
    return out


def design_space(
    campaign: Campaign, spec: str | None = None, load_kg: float | None = None
) -> Space:
    """The space of a design: SPEC levels over the campaign's defaults, ``--load`` fixed.

    Raises
    ------
    ParameterError
        A malformed SPEC, a load given both ways, or a grid of more than
        :data:`MAX_GRID_POINTS` points.
    """
    levels = default_levels(campaign)
    given = parse_spec(spec) if spec else {}
    if load_kg is not None:
        if "load_mass_kg" in given:
            raise ParameterError("give the load either in --space or with --load, not both")
        if not math.isfinite(load_kg) or load_kg <= 0:
            raise ParameterError(f"--load {load_kg:g}: the moving mass must be positive [kg]")
        given["load_mass_kg"] = np.array([float(load_kg)])
    levels.update(given)
    spans = {f: campaign.span(f) for f in FACTORS}
    return Space(levels=levels, spans=spans)


def describe_outside(outside: dict[str, list[float]], spans: dict) -> str:
    """One line: which factor levels lie outside the fitted spans."""
    parts = []
    for f, vals in outside.items():
        lo, hi = spans[f]
        shown = ", ".join(f"{v:g}" for v in vals[:4]) + (" ..." if len(vals) > 4 else "")
        parts.append(f"{f} {shown} outside the fitted {lo:g} to {hi:g}")
    return "; ".join(parts)
