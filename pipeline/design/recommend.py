"""The recommended point: best feasible objective, and how sure that choice is.

Constraints (``--constraint "COL<=VALUE"`` / ``"COL>=VALUE"``) and the objective
(``--maximize`` / ``--minimize COL``, default: maximise ``efficiency``) act on the
nominal predictions. The choice is then checked against the fit's uncertainty with
the parameter draws: every draw is a plausible rig, the same at every point, so in
each draw the constraints and the objective pick a winner of their own. ``why``
says in how many draws the recommended point is still the best feasible one and
still meets the constraints; below :data:`SURE_SHARE` of the draws it says the
choice is unsure and names the points that win in the other draws. Without draws
(``--samples 0``) the check is not possible and ``why`` says so.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.design.campaign import SETTINGS
from pipeline.design.evaluate import OUTCOMES
from pipeline.design.pareto import check_column
from pipeline.errors import EERError, ParameterError
from pipeline.formatting import finite_or_none

#: share of the draws in which the chosen point must stay best to call the choice sure [-]
SURE_SHARE = 0.8
_CONSTRAINT = re.compile(
    r"^\s*([A-Za-z_]\w*)\s*(<=|>=)\s*([-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)\s*$"
)


class NoFeasiblePoint(EERError):
    """No point of the design meets the constraints."""


@dataclass(frozen=True)
class Constraint:
    """``column <= value`` or ``column >= value`` [the column's unit]."""

    column: str
    op: str
    value: float

    def __str__(self) -> str:
        return f"{self.column}{self.op}{self.value:g}"

    def holds(self, x) -> np.ndarray:
        """Where ``x`` meets the constraint (NaN never does)."""
        x = np.asarray(x, dtype=float)
        with np.errstate(invalid="ignore"):
            return x <= self.value if self.op == "<=" else x >= self.value


def parse_constraint(text: str, valid) -> Constraint:
    """Parse ``"t_3cycles_s<=5.4"``.

    Raises
    ------
    ParameterError
        Not ``COL<=VALUE`` / ``COL>=VALUE``, or an unknown column (nearest name given).
    """
    m = _CONSTRAINT.match(text or "")
    if not m:
        raise ParameterError(
            f"--constraint {text!r}: expected COL<=VALUE or COL>=VALUE (e.g. t_3cycles_s<=5.4)"
        )
    col = check_column(m.group(1), valid, f"--constraint {text!r}")
    return Constraint(col, m.group(2), float(m.group(3)))


def feasible(frame: pd.DataFrame, constraints) -> np.ndarray:
    """Points that simulated and meet every constraint at their nominal prediction."""
    ok = (frame["status"] == "ok").to_numpy().copy()
    for c in constraints:
        ok &= c.holds(frame[c.column])
    return ok


def _closest_miss(frame: pd.DataFrame, constraints) -> str:
    """What the design can reach for each constraint (for the no-feasible message)."""
    good = frame[frame["status"] == "ok"]
    parts = []
    for c in constraints:
        v = pd.to_numeric(good[c.column], errors="coerce")
        if v.notna().any():
            i = v.idxmin() if c.op == "<=" else v.idxmax()
            word = "smallest" if c.op == "<=" else "largest"
            parts.append(f"the {word} {c.column} is {v[i]:.4g} ({frame.at[i, 'point_id']})")
    return "; ".join(parts)


def _values(frame, draws, column, k):
    """``column`` in draw ``k`` at every point (factors and bands are the same in every draw)."""
    if column in OUTCOMES:
        return draws[:, k, list(OUTCOMES).index(column)]
    return frame[column].to_numpy(dtype=float)


def draw_winners(frame, draws, objective, sense, constraints) -> list[int | None]:
    """Per draw, the row that is best and feasible under that draw's predictions."""
    winners = []
    status_ok = (frame["status"] == "ok").to_numpy()
    for k in range(draws.shape[1]):
        ok = status_ok.copy()
        for c in constraints:
            ok &= c.holds(_values(frame, draws, c.column, k))
        y = _values(frame, draws, objective, k)
        ok &= np.isfinite(y)
        if not ok.any():
            winners.append(None)
            continue
        idx = np.flatnonzero(ok)
        best = idx[np.argmax(y[idx]) if sense == "max" else np.argmin(y[idx])]
        winners.append(int(best))
    return winners


#: predicted counts whose change between draws explains a jump of the others
DISCRETE = ("n_cycles", "setting_cycle")


def _discrete_changes(frame, draws, i, objective) -> list[str]:
    """Sentences on draws in which point ``i`` runs another number of cycles."""
    out = []
    cols = list(OUTCOMES)
    for c in DISCRETE:
        nominal = frame.at[i, c]
        vals = draws[i, :, cols.index(c)]
        ok = np.isfinite(vals)
        other = ok & (vals != nominal)
        if not other.any() or not np.isfinite(nominal):
            continue
        alt = pd.Series(vals[other]).mode().iloc[0]
        sel = other & (vals == alt)
        y = draws[i, sel, cols.index(objective)] if objective in OUTCOMES else np.array([])
        moved = f", {objective} {np.nanmean(y):.4g} in those" if y.size else ""
        word = "the bench controller runs" if c == "n_cycles" else "the setting is reached in"
        unit = " cycles" if c == "n_cycles" else f" cycle {alt:g} instead of {nominal:g}"
        if c == "n_cycles":
            out.append(
                f"In {int(sel.sum())} of {int(ok.sum())} draws {word} {alt:g}{unit} "
                f"instead of {nominal:g}{moved}."
            )
        else:
            out.append(f"In {int(sel.sum())} of {int(ok.sum())} draws {word}{unit}{moved}.")
    return out


def _fmt(frame, i, col) -> str:
    v, lo, hi = (frame.at[i, c] if c in frame else np.nan for c in (col, f"{col}_lo", f"{col}_hi"))
    band = f" [{lo:.4g}, {hi:.4g}]" if np.isfinite(lo) and np.isfinite(hi) else ""
    return f"{v:.4g}{band}"


def recommend(
    frame: pd.DataFrame,
    draws: np.ndarray,
    objective: str = "efficiency",
    sense: str = "max",
    constraints=(),
) -> dict:
    """The recommendation.json document.

    Parameters
    ----------
    frame : DataFrame
        The design table.
    draws : ndarray
        ``(n_points, n_draws, len(OUTCOMES))`` predictions of the parameter draws.
    objective : str
        Column to optimise.
    sense : {"max", "min"}
    constraints : sequence of Constraint

    Raises
    ------
    NoFeasiblePoint
        No point that simulated meets the constraints (the message says what the
        design can reach).
    """
    word = "maximize" if sense == "max" else "minimize"
    idx, best = _nominal_best(frame, objective, sense, constraints)
    row = frame.loc[best]
    why = _nominal_why(frame, idx, best, objective, sense, constraints)
    confidence: dict = {"n_draws": int(draws.shape[1])}
    alternatives = []
    if draws.shape[1]:
        why += _draw_check(frame, draws, best, objective, sense, constraints, confidence, alternatives)
    else:
        why.append(
            "No parameter draws (--samples 0, or a parameter file without stderr or ci95): "
            "how sure the choice is was not checked."
        )
    if bool(row.get("extrapolated", False)):
        why.append("The point lies outside the ranges the model was fitted on (--extrapolate).")
    predicted = {c: finite_or_none(row[c]) for c in OUTCOMES}
    for c in OUTCOMES:
        predicted[f"{c}_lo"], predicted[f"{c}_hi"] = (
            finite_or_none(row[f"{c}_lo"]),
            finite_or_none(row[f"{c}_hi"]),
        )
    return {
        "point": {f: float(row[f]) for f in SETTINGS},
        "predicted": predicted,
        "objective": f"{word} {objective}",
        "constraints": [str(c) for c in constraints],
        "why": " ".join(why),
        "point_id": str(row["point_id"]),
        "load_mass_kg": float(row["load_mass_kg"]),
        "n_points": len(frame),
        "n_feasible": len(idx),
        "confidence": confidence,
        "alternatives": alternatives,
        "extrapolated": bool(row.get("extrapolated", False)),
    }


def _nominal_best(frame, objective: str, sense: str, constraints) -> tuple[np.ndarray, int]:
    """The feasible rows and the best of them at the nominal predictions.

    Parameters
    ----------
    frame : DataFrame
        The design table.
    objective : str
        Column to optimise.
    sense : {"max", "min"}
    constraints : sequence of Constraint

    Returns
    -------
    idx : ndarray of int
        Rows that simulated, meet the constraints and have a finite objective.
    best : int
        The best of them.

    Raises
    ------
    NoFeasiblePoint
        No such row (the message says what the design can reach).
    """
    ok = feasible(frame, constraints) & np.isfinite(frame[objective].to_numpy(dtype=float))
    n_ok = int((frame["status"] == "ok").sum())
    if not ok.any():
        cons = " and ".join(map(str, constraints)) or "(none)"
        reach = _closest_miss(frame, constraints)
        raise NoFeasiblePoint(
            f"no point of the {len(frame)} ({n_ok} simulated) meets {cons}"
            + (f": {reach}" if reach else "")
        )
    idx = np.flatnonzero(ok)
    y = frame[objective].to_numpy(dtype=float)
    best = int(idx[np.argmax(y[idx]) if sense == "max" else np.argmin(y[idx])])
    return idx, best


def _nominal_why(frame, idx, best: int, objective: str, sense: str, constraints) -> list[str]:
    """The first sentences of ``why``: the choice and the runner-up at nominal.

    Parameters
    ----------
    frame : DataFrame
        The design table.
    idx : ndarray of int
        The feasible rows.
    best : int
        The chosen row.
    objective : str
        Column optimised.
    sense : {"max", "min"}
    constraints : sequence of Constraint

    Returns
    -------
    list of str
    """
    y = frame[objective].to_numpy(dtype=float)
    cons_text = " and ".join(map(str, constraints))
    why = [
        f"{'Highest' if sense == 'max' else 'Lowest'} predicted {objective} "
        f"({_fmt(frame, best, objective)}) among the {len(idx)} of {len(frame)} points"
        + (f" that meet {cons_text}" if constraints else "")
        + "."
    ]
    # the runner-up at nominal, for scale
    rest = idx[idx != best]
    if rest.size:
        second = int(rest[np.argmax(y[rest]) if sense == "max" else np.argmin(y[rest])])
        why.append(
            f"Next best: {frame.at[second, 'point_id']} ({objective} {_fmt(frame, second, objective)})."
        )
    return why


def _draw_check(
    frame, draws, best: int, objective: str, sense: str, constraints, confidence, alternatives
) -> list[str]:
    """The choice checked in the parameter draws: ``why``'s sentences on it.

    Parameters
    ----------
    frame : DataFrame
        The design table.
    draws : ndarray
        ``(n_points, n_draws, len(OUTCOMES))`` predictions of the parameter draws (n_draws > 0).
    best : int
        The chosen row.
    objective : str
        Column optimised.
    sense : {"max", "min"}
    constraints : sequence of Constraint
    confidence : dict
        Updated in place with ``best_in_draws`` and ``meets_constraints_in_draws``.
    alternatives : list
        Filled in place with the other points that win in some draws, most wins first.

    Returns
    -------
    list of str
    """
    why = []
    winners = draw_winners(frame, draws, objective, sense, constraints)
    valid = [w for w in winners if w is not None]
    n = len(winners)
    wins = sum(1 for w in valid if w == best)
    meets = np.ones(n, dtype=bool)
    for c in constraints:
        meets &= np.array(
            [bool(c.holds(_values(frame, draws, c.column, k)[best])) for k in range(n)]
        )
    confidence.update(best_in_draws=wins, meets_constraints_in_draws=int(meets.sum()))
    counts = pd.Series(valid, dtype=int).value_counts() if valid else pd.Series(dtype=int)
    for i, k in counts.items():
        if int(i) != best:
            alternatives.append(
                {
                    "point_id": str(frame.at[int(i), "point_id"]),
                    "point": {f: float(frame.at[int(i), f]) for f in SETTINGS},
                    "best_in_draws": int(k),
                    objective: float(frame.at[int(i), objective]),
                }
            )
    share = wins / n if n else 0.0
    if objective not in OUTCOMES:
        why.append(
            f"{objective} is the same in every parameter draw (a factor or a band), so "
            "the draws do not test the choice."
        )
    elif share >= SURE_SHARE:
        why.append(f"It stays the best feasible point in {wins} of {n} parameter draws.")
    else:
        why.append(_unsure(frame, best, objective, sense, alternatives, wins, n))
    why += _discrete_changes(frame, draws, best, objective)
    if constraints:
        cons_text = " and ".join(map(str, constraints))
        why.append(f"It meets {cons_text} in {int(meets.sum())} of {n} draws.")
        if meets.sum() < n:
            why.append("Its prediction is close to a constraint: in the other draws it misses it.")
    return why


def _unsure(frame, best: int, objective: str, sense: str, alternatives, wins: int, n: int) -> str:
    """The sentence of an unsure choice: its rivals and how to choose among them.

    Parameters
    ----------
    frame : DataFrame
        The design table.
    best : int
        The chosen row.
    objective : str
        Column optimised.
    sense : {"max", "min"}
    alternatives : list of dict
        The other winners, most wins first.
    wins, n : int
        Draws in which ``best`` wins, and all draws.

    Returns
    -------
    str
    """
    others = ", ".join(f"{a['point_id']} ({a['best_in_draws']})" for a in alternatives[:4])
    rival = "it is"
    if alternatives:
        alt = alternatives[0]["point_id"]
        j = frame.index[frame["point_id"] == alt][0]
        rival = (
            f"its {objective} band ({_fmt(frame, best, objective)}) overlaps that of "
            f"{alt} ({_fmt(frame, j, objective)}), and it is"
        )
    return (
        f"The choice is unsure: {rival} the best feasible point in only {wins} of {n} "
        f"parameter draws (best in the others: {others or 'no feasible point'}). "
        "Choose among them by another criterion, or measure them"
        + (
            f"; --maximize {objective}_lo picks the best worst case."
            if sense == "max" and f"{objective}_lo" in frame
            else "."
        )
    )


def no_recommendation(message: str, objective: str, sense: str, constraints, n_points: int) -> dict:
    """recommendation.json when no point meets the constraints: no point, the reason."""
    word = "maximize" if sense == "max" else "minimize"
    return {
        "point": None,
        "predicted": {},
        "objective": f"{word} {objective}",
        "constraints": [str(c) for c in constraints],
        "why": message[:1].upper() + message[1:] + ". Relax a constraint or widen --space.",
        "n_points": n_points,
        "n_feasible": 0,
    }
