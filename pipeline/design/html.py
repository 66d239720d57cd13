"""design.html: the interactive, offline view of a design (plotly, its JavaScript inlined).

Top: the Pareto scatter of the first two objectives with 95 % error bars and hover
values, coloured by a factor chosen in a dropdown, the front joined, the recommended
point ringed. Below: each of the two objectives over each varied factor. The views
are linked: clicking a point, or box/lasso-selecting points, in any panel highlights
the same design points in every panel (double-click clears). A table lists the
recommendation and the Pareto front.
"""

from __future__ import annotations

import html as _html
import json

import numpy as np
import pandas as pd

from pipeline.design.campaign import FACTORS
from pipeline.design.evaluate import OUTCOMES
from pipeline.design.pareto import DEFAULT_OBJECTIVES

#: hover/axis names and the factor to show a column in (percent for efficiency)
TITLES = {
    "efficiency": ("efficiency [%]", 100.0),
    "t_3cycles_s": ("time of three cycles [s]", 1.0),
    "supply_pressure_bar": ("supply pressure p_s [bar]", 1.0),
    "critical_pressure_bar": ("critical pressure p_b [bar]", 1.0),
    "tank_volume_l": ("tank volume V_t [L]", 1.0),
    "load_mass_kg": ("load mass [kg]", 1.0),
}
#: linking: every trace with customdata holds the design points in one order
LINK_JS = """
var gd = document.getElementById('{plot_id}');
function linked() {
  var idx = [];
  gd.data.forEach(function (t, i) { if (t.meta === 'points') idx.push(i); });
  return idx;
}
function highlight(rows) {
  var idx = linked();
  var sel = idx.map(function (i) {
    if (rows === null) return null;
    var cd = gd.data[i].customdata, pts = [];
    for (var k = 0; k < cd.length; k++) if (rows.has(cd[k][0])) pts.push(k);
    return pts;
  });
  Plotly.restyle(gd, {selectedpoints: sel}, idx);
}
gd.on('plotly_click', function (ev) {
  highlight(new Set(ev.points.map(function (p) { return p.customdata[0]; })));
});
gd.on('plotly_selected', function (ev) {
  if (ev && ev.points.length) highlight(new Set(ev.points.map(function (p) { return p.customdata[0]; })));
});
gd.on('plotly_doubleclick', function () { highlight(null); });
gd.on('plotly_deselect', function () { highlight(null); });
"""


def _label(col: str) -> tuple[str, float]:
    return TITLES.get(col, (col, 1.0))


def _hover(frame: pd.DataFrame) -> list[str]:
    """One hover text per point: settings, predictions with bands, status."""
    texts = []
    for _, r in frame.iterrows():
        lines = [f"<b>{r['point_id']}</b>"]
        lines += [f"{f} = {r[f]:g}" for f in FACTORS]
        for c in OUTCOMES:
            k = 100.0 if c == "efficiency" else 1.0
            unit = " %" if c == "efficiency" else ""
            lo, hi = r[f"{c}_lo"] * k, r[f"{c}_hi"] * k
            band = f" [{lo:.4g}, {hi:.4g}]" if np.isfinite(lo) and np.isfinite(hi) else ""
            lines.append(f"{c} = {r[c] * k:.4g}{unit}{band}")
        if r.get("extrapolated", False):
            lines.append("<i>outside the fitted ranges</i>")
        texts.append("<br>".join(lines))
    return texts


def design_figure(frame: pd.DataFrame, objectives=DEFAULT_OBJECTIVES, recommendation=None):
    """The plotly figure of design.html (see the module docstring)."""
    ok = frame[frame["status"] == "ok"].reset_index(drop=True)
    varied = [f for f in FACTORS if frame[f].nunique() > 1] or ["tank_volume_l"]
    (ycol, _), (xcol, _) = objectives[0], objectives[1]
    fig = _design_subplots(len(varied))
    custom = np.arange(len(ok)).reshape(-1, 1)
    hover = _hover(ok)
    color0 = varied[-1] if "tank_volume_l" not in varied else "tank_volume_l"
    _add_scatter(fig, ok, xcol, ycol, color0, custom, hover)
    _add_recommended(fig, ok, recommendation, xcol, ycol)
    _add_factor_panels(fig, ok, varied, (ycol, xcol), color0, custom, hover)
    _design_layout(fig, ok, varied, color0, xcol, ycol)
    return fig


def _design_subplots(n: int):
    """The empty grid of :func:`design_figure`: the scatter on top, two rows of ``n`` panels.

    Parameters
    ----------
    n : int
        Number of varied factors (panels per lower row).

    Returns
    -------
    plotly.graph_objects.Figure
    """
    from plotly.subplots import make_subplots

    return make_subplots(
        rows=3,
        cols=n,
        specs=[[{"colspan": n}, *([None] * (n - 1))], [{}] * n, [{}] * n],
        row_heights=[0.5, 0.25, 0.25],
        vertical_spacing=0.08,
    )


def _values(ok: pd.DataFrame, col: str):
    """A column of the design in display units and its 95 % error bars.

    Parameters
    ----------
    ok : DataFrame
        The design points that simulated (``status == "ok"``).
    col : str
        Column name (SI or as stored; scaled by :func:`_label`'s factor).

    Returns
    -------
    values : ndarray
        The column times its display factor.
    error : dict or None
        A plotly ``error_x``/``error_y`` spec from ``col_lo``/``col_hi``; None without them.
    """
    k = _label(col)[1]
    v = ok[col].to_numpy(dtype=float) * k
    if f"{col}_lo" not in ok:
        return v, None
    lo = ok[f"{col}_lo"].to_numpy(dtype=float) * k
    hi = ok[f"{col}_hi"].to_numpy(dtype=float) * k
    err = {
        "type": "data",
        "array": np.nan_to_num(np.clip(hi - v, 0, None)).tolist(),
        "arrayminus": np.nan_to_num(np.clip(v - lo, 0, None)).tolist(),
        "color": "rgba(120,120,120,0.45)",
        "thickness": 1,
        "width": 0,
    }
    return v, err


def _add_scatter(fig, ok, xcol: str, ycol: str, color0: str, custom, hover) -> None:
    """The top panel: the points of the two objectives with error bars, and the Pareto front.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        From :func:`_design_subplots`.
    ok : DataFrame
        The design points that simulated.
    xcol, ycol : str
        The objectives on the x and y axes.
    color0 : str
        The factor colouring the points at first.
    custom : ndarray
        Point numbers (``customdata``, for the linked selection).
    hover : list of str
        Hover text per point.
    """
    import plotly.graph_objects as go

    x, xerr = _values(ok, xcol)
    y, yerr = _values(ok, ycol)
    marker = {
        "color": ok[color0].to_numpy(dtype=float),
        "colorscale": "Viridis",
        "size": 8,
        "colorbar": {"title": {"text": _label(color0)[0]}, "len": 0.45, "y": 0.78},
        "showscale": True,
    }
    fig.add_trace(
        go.Scatter(
            x=x,
            y=y,
            error_x=xerr,
            error_y=yerr,
            mode="markers",
            marker=marker,
            customdata=custom,
            hovertext=hover,
            hoverinfo="text",
            name="design points (bars: 95 % from the fit's uncertainty)",
            meta="points",
            selected={"marker": {"color": "crimson", "size": 11}},
            unselected={"marker": {"opacity": 0.25}},
        ),
        row=1,
        col=1,
    )
    if "pareto" in ok:
        front = ok[ok["pareto"].astype(bool)].sort_values(xcol)
        fig.add_trace(
            go.Scatter(
                x=front[xcol] * _label(xcol)[1],
                y=front[ycol] * _label(ycol)[1],
                mode="lines",
                line={"color": "crimson", "width": 1.5},
                name=f"Pareto front ({len(front)} point{'s' if len(front) != 1 else ''})",
                hoverinfo="skip",
            ),
            row=1,
            col=1,
        )


def _add_recommended(fig, ok, recommendation, xcol: str, ycol: str) -> None:
    """The recommended point ringed and the constraints on the two axes as dashed lines.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        From :func:`_design_subplots`.
    ok : DataFrame
        The design points that simulated.
    recommendation : dict or None
        The recommendation (``point_id``, ``constraints``).
    xcol, ycol : str
        The objectives on the x and y axes.
    """
    import plotly.graph_objects as go

    from pipeline.design.figures import axis_constraints

    if recommendation and recommendation.get("point_id") in set(ok["point_id"]):
        r = ok[ok["point_id"] == recommendation["point_id"]]
        fig.add_trace(
            go.Scatter(
                x=r[xcol] * _label(xcol)[1],
                y=r[ycol] * _label(ycol)[1],
                mode="markers",
                marker={
                    "symbol": "circle-open",
                    "size": 18,
                    "color": "black",
                    "line": {"width": 2},
                },
                name=f"recommended: {recommendation['point_id']}",
                hoverinfo="skip",
            ),
            row=1,
            col=1,
        )
    for c in axis_constraints(recommendation, (xcol, ycol)):
        where = (
            {"x": c.value * _label(xcol)[1]}
            if c.column == xcol
            else {"y": c.value * _label(ycol)[1]}
        )
        add = fig.add_vline if c.column == xcol else fig.add_hline
        add(
            **where,
            line_dash="dash",
            line_color="gray",
            row=1,
            col=1,
            annotation_text=f"constraint {c}",
            annotation_font_size=10,
        )


def _add_factor_panels(fig, ok, varied, objectives, color0: str, custom, hover) -> None:
    """The lower rows: each objective over each varied factor.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        From :func:`_design_subplots`.
    ok : DataFrame
        The design points that simulated.
    varied : list of str
        The varied factors (one column each).
    objectives : tuple of str
        ``(ycol, xcol)``: the objective of row 2, then of row 3.
    color0 : str
        The factor colouring the points at first.
    custom : ndarray
        Point numbers (``customdata``, for the linked selection).
    hover : list of str
        Hover text per point.
    """
    import plotly.graph_objects as go

    for i, col in enumerate(objectives):
        yv, ye = _values(ok, col)
        for j, f in enumerate(varied):
            fig.add_trace(
                go.Scatter(
                    x=ok[f],
                    y=yv,
                    error_y=ye,
                    mode="markers",
                    marker={
                        "color": ok[color0].to_numpy(dtype=float),
                        "colorscale": "Viridis",
                        "size": 6,
                    },
                    customdata=custom,
                    hovertext=hover,
                    hoverinfo="text",
                    showlegend=False,
                    meta="points",
                    selected={"marker": {"color": "crimson", "size": 9}},
                    unselected={"marker": {"opacity": 0.25}},
                ),
                row=2 + i,
                col=1 + j,
            )
            fig.update_xaxes(title_text=_label(f)[0], row=2 + i, col=1 + j)
            if j == 0:
                fig.update_yaxes(title_text=_label(col)[0], row=2 + i, col=1)


def _design_layout(fig, ok, varied, color0: str, xcol: str, ycol: str) -> None:
    """The top panel's axis titles, the colour dropdown and the page layout.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        The filled figure.
    ok : DataFrame
        The design points that simulated.
    varied : list of str
        The varied factors (the dropdown's choices, ``color0`` first).
    color0 : str
        The factor colouring the points at first.
    xcol, ycol : str
        The objectives on the x and y axes.
    """
    fig.update_xaxes(title_text=_label(xcol)[0], row=1, col=1)
    fig.update_yaxes(title_text=_label(ycol)[0], row=1, col=1)
    point_traces = [i for i, t in enumerate(fig.data) if t.meta == "points"]
    buttons = [
        {
            "label": f"colour: {_label(f)[0]}",
            "method": "restyle",
            "args": [
                {
                    "marker.color": [ok[f].to_numpy(dtype=float)] * len(point_traces),
                    "marker.colorbar.title.text": _label(f)[0],
                },
                point_traces,
            ],
        }
        for f in [color0, *[v for v in varied if v != color0]]
    ]
    fig.update_layout(
        height=1100,
        template="plotly_white",
        dragmode="select",
        hovermode="closest",
        legend={"orientation": "h", "y": 1.04, "x": 0.0},
        updatemenus=[
            {
                "buttons": buttons,
                "x": 1.0,
                "xanchor": "right",
                "y": 1.08,
                "yanchor": "top",
                "direction": "down",
            }
        ],
        margin={"t": 110, "l": 70, "r": 30, "b": 50},
    )


def _table(frame: pd.DataFrame, cols: list[str]) -> str:
    head = "".join(f"<th>{_html.escape(c)}</th>" for c in cols)
    body = []
    for _, r in frame.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            cells.append(
                f"<td>{v:.4g}</td>" if isinstance(v, float) else f"<td>{_html.escape(str(v))}</td>"
            )
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def design_html(
    frame: pd.DataFrame,
    recommendation: dict | None,
    info: dict,
    objectives=DEFAULT_OBJECTIVES,
) -> str:
    """The whole design.html page (offline: plotly.js inlined, no network access)."""
    fig = design_figure(frame, objectives, recommendation)
    div = fig.to_html(
        full_html=False,
        include_plotlyjs=True,
        div_id="eer-design",
        post_script=LINK_JS,
        config={"displaylogo": False, "responsive": True},
    )
    rec = recommendation or {}
    rec_html = (
        f"<p><b>Recommended: {_html.escape(str(rec.get('point_id', 'none')))}</b> "
        f"({_html.escape(json.dumps(rec.get('point')))}) for "
        f"{_html.escape(rec.get('objective', ''))}"
        + (
            f" with {_html.escape(', '.join(rec.get('constraints') or []))}"
            if rec.get("constraints")
            else ""
        )
        + f".</p><p>{_html.escape(rec.get('why', ''))}</p>"
    )
    front_cols = [
        "point_id",
        *[f for f in FACTORS if frame[f].nunique() > 1],
        "efficiency",
        "efficiency_lo",
        "efficiency_hi",
        "t_3cycles_s",
        "t_3cycles_s_lo",
        "t_3cycles_s_hi",
        "air_nl_per_cycle",
        "setting_cycle",
    ]
    front = frame[frame["pareto"].astype(bool)] if "pareto" in frame else frame.iloc[:0]
    front = front.sort_values("t_3cycles_s")
    meta = " &middot; ".join(f"{_html.escape(k)}: {_html.escape(str(v))}" for k, v in info.items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>eer design</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.85em; }}
td, th {{ border: 1px solid #ccc; padding: 2px 6px; text-align: right; }}
th {{ background: #f3f3f3; }}
.meta {{ color: #555; font-size: 0.85em; }}
</style></head><body>
<h1>eer design</h1>
<p class="meta">{meta}</p>
{rec_html}
<p class="meta">Click or box-select points in any panel to see them in all; double-click clears.
The dropdown colours the points by a factor.</p>
{div}
<h2>Pareto front ({len(front)} point{"s" if len(front) != 1 else ""})</h2>
{_table(front, [c for c in front_cols if c in frame])}
</body></html>
"""
