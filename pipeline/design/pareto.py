"""Pareto front of a design table: the points no other point beats in every objective.

Non-dominated sorting is pymoo's (``find_non_dominated``); objectives to maximise are
negated. Only points that simulated (``status == "ok"``) with finite objective values
take part; the others are never on the front. Two points with equal objectives are
both on the front.
"""

from __future__ import annotations

import difflib

import numpy as np
import pandas as pd

from pipeline.errors import ParameterError

#: the issue's pair: efficiency up, three-cycle time down
DEFAULT_OBJECTIVES = (("efficiency", "max"), ("t_3cycles_s", "min"))
SENSES = ("max", "min")


def check_column(name: str, valid, what: str) -> str:
    """``name`` if it is a valid column, else a ParameterError with the nearest name."""
    if name in valid:
        return name
    near = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    hint = f"; did you mean {near[0]}?" if near else ""
    raise ParameterError(f"{what}: unknown column {name!r}{hint}")


def parse_objectives(text: str, valid) -> tuple[tuple[str, str], ...]:
    """``"efficiency:max,air_nl_per_cycle:min"`` to ``(("efficiency", "max"), ...)``.

    Raises
    ------
    ParameterError
        Fewer than two objectives, an unknown column (nearest name given), a sense
        other than max/min, a column given twice.
    """
    out = []
    for item in (s.strip() for s in text.split(",")):
        col, _, sense = item.partition(":")
        col, sense = col.strip(), sense.strip().lower()
        if sense not in SENSES:
            raise ParameterError(f"--objectives item {item!r}: expected COL:max or COL:min")
        out.append((check_column(col, valid, f"--objectives {item!r}"), sense))
    if len(out) < 2 or len({c for c, _ in out}) != len(out):
        raise ParameterError(f"--objectives {text!r}: need two or more different columns")
    return tuple(out)


def pareto_mask(frame: pd.DataFrame, objectives=DEFAULT_OBJECTIVES) -> np.ndarray:
    """True for each row of ``frame`` on the Pareto front of ``objectives``.

    Parameters
    ----------
    frame : DataFrame
        The design table (objective columns, optional ``status``).
    objectives : sequence of (column, "max" | "min")
    """
    from pymoo.util.nds.non_dominated_sorting import find_non_dominated

    f = np.column_stack(
        [
            pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float)
            * (-1.0 if sense == "max" else 1.0)
            for c, sense in objectives
        ]
    )
    ok = np.isfinite(f).all(axis=1)
    if "status" in frame:
        ok &= (frame["status"] == "ok").to_numpy()
    mask = np.zeros(len(frame), dtype=bool)
    idx = np.flatnonzero(ok)
    if idx.size:
        mask[idx[find_non_dominated(f[idx])]] = True
    return mask


def pareto_column(objectives) -> str:
    """Name of the flag column of an objective set (``pareto`` for the default pair)."""
    if tuple(objectives) == DEFAULT_OBJECTIVES:
        return "pareto"
    return "pareto_" + "_".join(f"{c}_{s}" for c, s in objectives)
