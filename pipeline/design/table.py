"""The design table (design.csv): factors, nominal predictions, their 95 % bands, status.

Bands: ``<col>_lo`` / ``<col>_hi`` are the 2.5 and 97.5 percentiles (numpy's linear
interpolation) of ``<col>`` over the parameter draws that simulated; with the default
32 draws they are close to the draws' second-smallest and second-largest values, a
rough but honest 95 % band (more draws: ``--samples``). The same draws are used at
every point (common random numbers), so differences between points are less noisy
than each band.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.design.campaign import FACTORS
from pipeline.design.evaluate import OUTCOMES, point_id

#: percentiles of the 95 % band [%]
BAND = (2.5, 97.5)


def band_columns() -> list[str]:
    """Every predicted column and its band, in design.csv order."""
    return [c for col in OUTCOMES for c in (col, f"{col}_lo", f"{col}_hi")]


def numeric_columns() -> list[str]:
    """Columns a constraint or an objective may name: factors, predictions, bands."""
    return [*FACTORS, *band_columns()]


def design_table(
    points: pd.DataFrame, results: list[dict], extrapolated: np.ndarray
) -> tuple[pd.DataFrame, np.ndarray]:
    """Assemble design.csv and the draws' predictions.

    Parameters
    ----------
    points : DataFrame
        One row per point, ``FACTORS`` columns [bench units].
    results : list of dict
        ``evaluate_point`` results, in the order of ``points``.
    extrapolated : ndarray of bool
        Points outside the fitted ranges.

    Returns
    -------
    frame : DataFrame
        ``point_id``, factors, each outcome with ``_lo``/``_hi``, ``n_draws``,
        ``n_draws_failed``, ``extrapolated``, ``status``, ``error``.
    draws : ndarray
        ``(n_points, n_draws, len(OUTCOMES))``, NaN where a draw (or the point) failed.
    """
    n_draws = max((len(r["draws"]) for r in results), default=0)
    cols = list(OUTCOMES)
    draws = np.full((len(results), n_draws, len(cols)), np.nan)
    rows = []
    for i, (res, (_, p)) in enumerate(zip(results, points.iterrows(), strict=True)):
        row = {"point_id": point_id(p), **{f: float(p[f]) for f in FACTORS}}
        nominal = res["nominal"] or {}
        for k, d in enumerate(res["draws"]):
            draws[i, k] = [d[c] for c in cols]
        ok = np.isfinite(draws[i]).any(axis=1)
        with np.errstate(all="ignore"):
            lo, hi = (
                np.nanpercentile(draws[i][ok], BAND, axis=0)
                if ok.any()
                else np.full((2, len(cols)), np.nan)
            )
        for j, c in enumerate(cols):
            row[c] = float(nominal.get(c, np.nan))
            row[f"{c}_lo"], row[f"{c}_hi"] = float(lo[j]), float(hi[j])
        row["n_draws"] = int(ok.sum())
        row["n_draws_failed"] = len(res["draws"]) - int(ok.sum())
        row["extrapolated"] = bool(extrapolated[i])
        error = res["error"]
        if res["draw_errors"]:
            error = (
                f"{len(res['draw_errors'])} of {len(res['draws'])} parameter draws did not "
                f"simulate (first: {res['draw_errors'][0]})"
            )
        row["status"], row["error"] = res["status"], error
        rows.append(row)
    frame = pd.DataFrame(rows)
    return frame, draws


def draws_table(frame: pd.DataFrame, draws: np.ndarray) -> pd.DataFrame:
    """Long table of the draws' predictions (design_draws.csv): point_id, draw, outcomes."""
    n_points, n_draws, _ = draws.shape
    out = pd.DataFrame(draws.reshape(n_points * n_draws, len(OUTCOMES)), columns=list(OUTCOMES))
    out.insert(0, "draw", np.tile(np.arange(n_draws), n_points))
    out.insert(0, "point_id", np.repeat(frame["point_id"].to_numpy(), n_draws))
    return out


def read_design(folder) -> tuple[pd.DataFrame, np.ndarray, dict]:
    """An earlier design: its table, its draws' predictions, its design.json.

    The numbers are design.csv's (6 significant digits). Raises ``InputError`` when a
    file is missing or the draws do not match the table's points.
    """
    import json
    from pathlib import Path

    from pipeline.errors import InputError

    folder = Path(folder)
    try:
        frame = pd.read_csv(folder / "design.csv", keep_default_na=True)
        long = pd.read_csv(folder / "design_draws.csv")
        info = json.loads((folder / "design.json").read_text("utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(folder, f"not a complete eer design folder ({exc})") from None
    missing = [c for c in ("point_id", *FACTORS, *OUTCOMES, "status") if c not in frame]
    if missing:
        raise InputError(folder / "design.csv", f"lacks column(s) {', '.join(missing)}")
    frame["error"] = frame["error"].astype(object).fillna("") if "error" in frame else ""
    n_draws = int(long["draw"].max()) + 1 if len(long) else 0
    draws = np.full((len(frame), n_draws, len(OUTCOMES)), np.nan)
    pos = {p: i for i, p in enumerate(frame["point_id"])}
    if not set(long["point_id"]) <= set(pos):
        raise InputError(folder / "design_draws.csv", "names points design.csv does not have")
    i = long["point_id"].map(pos).to_numpy()
    draws[i, long["draw"].to_numpy(dtype=int)] = long[list(OUTCOMES)].to_numpy(dtype=float)
    return frame, draws, info
