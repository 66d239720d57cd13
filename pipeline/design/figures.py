"""Static figures of a design (matplotlib): the Pareto scatter for pareto.png/svg and the PDF.

Plot functions read the design table only (habit 8), take ``ax=None`` and return the
axes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.design.pareto import DEFAULT_OBJECTIVES

#: axis labels of the columns a Pareto figure usually shows
LABELS = {
    "efficiency": "efficiency $E_{rec}/E_W$ [%]",
    "t_3cycles_s": "time of three cycles [s]",
    "supply_pressure_bar": "supply pressure $p_s$ [bar]",
    "critical_pressure_bar": "critical pressure $p_b$ [bar]",
    "tank_volume_l": "tank volume $V_t$ [L]",
    "air_nl_per_cycle": "air per cycle [NL]",
    "E_rec_J": "recovered energy [J]",
}
#: columns shown in percent
PERCENT = ("efficiency",)


def _scaled(frame: pd.DataFrame, col: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = 100.0 if col in PERCENT else 1.0
    v = frame[col].to_numpy(dtype=float) * k
    lo = frame[f"{col}_lo"].to_numpy(dtype=float) * k if f"{col}_lo" in frame else v
    hi = frame[f"{col}_hi"].to_numpy(dtype=float) * k if f"{col}_hi" in frame else v
    return v, lo, hi


def axis_constraints(recommendation: dict | None, columns) -> list:
    """The recommendation's constraints on any of ``columns`` (``Constraint`` objects)."""
    from pipeline.design.recommend import parse_constraint
    from pipeline.design.table import numeric_columns

    texts = (recommendation or {}).get("constraints") or []
    return [
        c for c in (parse_constraint(t, numeric_columns()) for t in texts) if c.column in columns
    ]


def plot_pareto(
    frame: pd.DataFrame,
    objectives=DEFAULT_OBJECTIVES,
    color_by: str = "tank_volume_l",
    recommendation: dict | None = None,
    ax=None,
):
    """Scatter of the first two objectives with 95 % bars, the front joined, the pick marked.

    Parameters
    ----------
    frame : DataFrame
        The design table (objective columns with ``_lo``/``_hi``, ``pareto``, ``status``).
    objectives : sequence of (column, sense)
        The first is drawn on y, the second on x.
    color_by : str
        Factor that colours the points.
    recommendation : dict, optional
        recommendation.json's document; its point is ringed.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    from pipeline.plotting import new_figure

    if ax is None:
        _, ax = new_figure(width=6.5, height=4.2)
    (ycol, _), (xcol, _) = objectives[0], objectives[1]
    ok = frame[frame["status"] == "ok"]
    x, xlo, xhi = _scaled(ok, xcol)
    y, ylo, yhi = _scaled(ok, ycol)
    xerr = np.vstack([np.clip(x - xlo, 0, None), np.clip(xhi - x, 0, None)])
    yerr = np.vstack([np.clip(y - ylo, 0, None), np.clip(yhi - y, 0, None)])
    ax.errorbar(
        x,
        y,
        xerr=np.nan_to_num(xerr),
        yerr=np.nan_to_num(yerr),
        fmt="none",
        ecolor="0.75",
        elinewidth=0.6,
        zorder=1,
    )
    c = ok[color_by].to_numpy(dtype=float)
    sc = ax.scatter(x, y, c=c, cmap="viridis", s=18, zorder=2, edgecolors="none")
    cb = ax.figure.colorbar(sc, ax=ax, pad=0.02)
    cb.set_label(LABELS.get(color_by, color_by))
    flag = "pareto" if "pareto" in ok else None
    if flag:
        front = ok[ok[flag].astype(bool)]
        fx, _, _ = _scaled(front, xcol)
        fy, _, _ = _scaled(front, ycol)
        order = np.argsort(fx)
        ax.plot(
            fx[order],
            fy[order],
            color="crimson",
            lw=1.0,
            zorder=3,
            marker="o",
            ms=4,
            mfc="none",
            label=f"Pareto front ({len(front)} point{'s' if len(front) != 1 else ''})",
        )
    if recommendation and recommendation.get("point_id") in set(ok["point_id"]):
        r = ok[ok["point_id"] == recommendation["point_id"]]
        rx, _, _ = _scaled(r, xcol)
        ry, _, _ = _scaled(r, ycol)
        ax.scatter(
            rx,
            ry,
            s=140,
            facecolors="none",
            edgecolors="black",
            lw=1.5,
            zorder=4,
            label=f"recommended: {recommendation['point_id']}",
        )
    for c in axis_constraints(recommendation, (xcol, ycol)):
        line = ax.axvline if c.column == xcol else ax.axhline
        k = 100.0 if c.column in PERCENT else 1.0
        line(c.value * k, color="0.3", ls="--", lw=0.8, zorder=0, label=f"constraint {c}")
    n_failed = int((frame["status"] != "ok").sum())
    title = f"{len(ok)} predicted points" + (f", {n_failed} not simulated" if n_failed else "")
    ax.set_title(title + "; bars: 95 % from the fit's uncertainty")
    ax.set_xlabel(LABELS.get(xcol, xcol))
    ax.set_ylabel(LABELS.get(ycol, ycol))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")
    return ax


def pareto_figure_bytes(frame, objectives=DEFAULT_OBJECTIVES, recommendation=None) -> dict:
    """pareto.png and pareto.svg as bytes (written later, with the other outputs)."""
    from pipeline.plotting import figure_bytes, new_figure

    fig, ax = new_figure(width=6.5, height=4.2)
    plot_pareto(frame, objectives, recommendation=recommendation, ax=ax)
    return figure_bytes(fig, ("png", "svg"))
