"""Interactive figures of the HTML report (plotly) and their compact encoding in the page.

Each figure is a plotly :class:`~plotly.graph_objects.Figure` built here from stored
results; :func:`run_figure` is the one of a run (``pipeline.report.figures.interactive_run``
opens it from a run file for notebook users). In ``index.html`` a figure is a ``<div>``
and a JSON ``<script>`` (:func:`page_spec`), turned into a plot by the page's script
(``templates/interactive.js``) when it scrolls into view; plotly.js is inlined once.

Traces are decimated with MinMaxLTTB (tsdownsample): every local minimum and maximum
of a window survives, so no spike, valve switch or watchdog stop disappears from the
full view; below the budget a trace keeps every sample. In the page the values are
16-bit integers with a per-trace scale (1/65532 of the trace's range: 0.1 mbar on a
7 bar trace, 3 µm on the 200 mm stroke) and the times indices into the run's sample
grid, both stored as steps from the previous point and gzip-packed into one block per
figure (about 2 bytes a point; the page inflates it with the browser's
``DecompressionStream``).

Display units: time [s], position [mm], pressures [bar gauge], force [N].
"""

from __future__ import annotations

import base64
import json

import numpy as np
import pandas as pd

from pipeline.formatting import MISSING
from pipeline.report.display import COLORS, to_display
from pipeline.schema import RUN_SIGNALS, VALVES

# RUN_SIGNALS: the signals of a run's figure, top to bottom (run-table columns); then
# the VALVES, the valve command columns drawn as steps in the bottom panel.
#: Axis title and hover unit of each signal (display units) and of its residual.
UNITS = {"x": "mm", "p_a": "bar g", "p_b": "bar g", "p_t": "bar g", "p_s": "bar g", "force": "N"}
RESIDUAL_UNITS = {"x": "mm", "force": "N"}  # pressures: bar (a difference has no gauge)
#: Hover number formats (d3-format) per display unit.
HOVER_FORMAT = {"mm": ".2f", "bar g": ".4f", "bar": ".4f", "N": ".1f"}
DASH = {"measured": "solid", "replay": "solid", "predict": "dash"}
#: Bytes the traces of all runs may take in index.html: with plotly.js (4.8 MB), the
#: campaign figures and tables (about 1 MB) the page stays under the issue's 15 MB.
TRACE_BUDGET_BYTES = 6_500_000
#: Fewest points a decimated trace keeps, whatever the budget [-].
MIN_POINTS = 400
#: Arrays of one run's figure that carry data in the page: 6 measured signals, 6 per
#: simulation mode and 6 residuals per mode (the valve steps are a few hundred bytes).
ARRAYS_PER_RUN = len(RUN_SIGNALS) * 5
#: Bytes per stored point: a 16-bit index step and a 16-bit value step, gzip-packed
#: (2.0 bytes on the 36-run sample campaign at 1 600 points), base64 (4/3).
BYTES_PER_POINT = 2.0 * 4 / 3
#: Bytes of a run's figure besides its points: layout, trace styles, hover texts [bytes].
RUN_OVERHEAD_BYTES = 25_000
#: Integer code of a missing value (NaN) in the page's 16-bit values.
NAN_CODE = -32768
_Q_HALF = 32766
#: Height of a run's figure [px].
RUN_HEIGHT = 1020
#: Plotly options of every figure in the page (no logo, no link to plotly's cloud).
CONFIG = {"displaylogo": False, "responsive": True, "scrollZoom": False}


def points_per_trace(n_runs: int, budget: float = TRACE_BUDGET_BYTES) -> int:
    """Points each trace of a run keeps so that ``n_runs`` runs fit ``budget`` [bytes]."""
    per_run = budget / max(1, n_runs) - RUN_OVERHEAD_BYTES
    return max(MIN_POINTS, int(per_run / (ARRAYS_PER_RUN * BYTES_PER_POINT)))


def decimate(t: np.ndarray, y: np.ndarray, n_points: int | None) -> np.ndarray:
    """Indices of the samples of ``y(t)`` a plot keeps (MinMaxLTTB, NaN gaps kept).

    Parameters
    ----------
    t : ndarray
        Time [s], increasing.
    y : ndarray
        Values (any unit; NaN for missing samples).
    n_points : int or None
        Points to keep; None or at least ``len(y)``: every sample.
    """
    n = len(y)
    if n_points is None or n <= n_points or n < 4:
        return np.arange(n)
    from tsdownsample import NaNMinMaxLTTBDownsampler

    y = np.ascontiguousarray(y, dtype=np.float64)
    if not np.isfinite(y).any():
        return np.array([0, n - 1])
    idx = NaNMinMaxLTTBDownsampler().downsample(
        np.ascontiguousarray(t, dtype=np.float64), y, n_out=max(4, int(n_points))
    )
    return np.unique(np.asarray(idx, dtype=np.int64))


def _steps(values: np.ndarray) -> np.ndarray:
    """Indices where a step signal changes (with the first and last sample)."""
    v = np.asarray(values)
    if not len(v):
        return np.arange(0)
    change = np.flatnonzero(v[1:] != v[:-1]) + 1
    return np.unique(np.concatenate([[0], change - 1, change, [len(v) - 1]]))


def _residual_on(t: np.ndarray, y: np.ndarray, sim_t: np.ndarray, sim_y: np.ndarray):
    from pipeline.report.display import residual

    return residual(t, y, sim_t, sim_y)


def cycle_windows(measured: pd.DataFrame, sim: pd.DataFrame) -> list[list[float]]:
    """Where each simulated cycle goes in the cycle-aligned view.

    Simulated cycle k is shifted in time so that it starts with measured cycle k
    (the alignment of the ``nrmse_cyc_*`` metrics, ``pipeline.validate.metrics``) and
    is cut at the measured cycle's length.

    Returns
    -------
    list of [t_lo, t_hi, shift]
        Simulated time window [s] of cycle k and the shift [s] to subtract from it;
        cycles present in both only.
    """
    from pipeline.cycles import find_cycles

    try:
        c_exp, c_sim = find_cycles(measured), find_cycles(sim)
    except (KeyError, ValueError):
        return []
    out = []
    for k in range(min(len(c_exp), len(c_sim))):
        t0e, t1e = float(c_exp["t_start"].iloc[k]), float(c_exp["t_end"].iloc[k])
        t0s = float(c_sim["t_start"].iloc[k])
        if np.isfinite([t0e, t1e, t0s]).all():
            out.append([t0s, t0s + (t1e - t0e), t0s - t0e])
    return out


def align_cycles(t: np.ndarray, y: np.ndarray, windows: list[list[float]]):
    """The points of ``y(t)`` inside each window, shifted; NaN between the cycles.

    Parameters
    ----------
    t, y : ndarray
        Simulated time [s] and values.
    windows : list of [t_lo, t_hi, shift]
        From :func:`cycle_windows`.

    Returns
    -------
    (ndarray, ndarray)
        Aligned time [s] and values. ``templates/interactive.js`` does the same in the page.
    """
    ts, ys = [], []
    for lo, hi, shift in windows:
        sel = (t >= lo) & (t < hi)
        ts += [t[sel] - shift, [np.nan]]
        ys += [y[sel], [np.nan]]
    if not ts:
        return np.array([]), np.array([])
    return np.concatenate(ts), np.concatenate(ys)


def _color(source: str) -> str:
    """The static figures' colour of a source (``figures.COLORS``) as CSS hex."""
    from matplotlib.colors import to_hex

    return to_hex(COLORS.get(source, "tab:green"))


def _hover(name: str, unit: str) -> str:
    fmt = HOVER_FORMAT.get(unit, ".4g")
    return f"%{{y:{fmt}}} {unit}<extra>{name}</extra>"


def run_figure(
    data: pd.DataFrame,
    simulated: dict[str, pd.DataFrame] | None,
    p_amb: float,
    *,
    n_points: int | None = None,
    title: str = "",
):
    """The interactive figure of one run: signals, valves and residuals on one time axis.

    Left column, top to bottom: x, p_a, p_b, p_t, p_s, force and the valve commands;
    right column: the residuals (simulated − measured, on the measured time base) of
    the six signals. Every panel shares the time axis (zoom one, all follow). Legend
    groups toggle measured, each simulation mode and its cycle-aligned view (each
    simulated cycle shifted to start with its measured cycle; hidden at first).

    Parameters
    ----------
    data : DataFrame
        Measured run table: ``t`` [s], ``x`` [m], pressures absolute [Pa],
        ``force`` [N], ``val1..3`` (bool).
    simulated : dict of str to DataFrame, optional
        Simulated run tables by mode (``replay``, ``predict``), same columns.
    p_amb : float
        Ambient pressure, absolute [Pa] (pressures are shown gauge).
    n_points : int, optional
        Points per trace (MinMaxLTTB); default every sample.
    title : str
        Figure title.

    Returns
    -------
    plotly.graph_objects.Figure
        Traces carry ``meta`` = ``{"base": source}`` (their sample grid) and the
        cycle-aligned ones ``{"source": i, "windows": [...]}``, used by :func:`page_spec`.
    """
    simulated = simulated or {}
    rows = len(RUN_SIGNALS) + 1
    fig = _run_subplots(rows)
    t = data["t"].to_numpy(float)
    add, index = _trace_adder(fig)
    for mode_sim in [("measured", data), *simulated.items()]:
        source, table = mode_sim
        if "t" not in table:
            continue
        ts = table["t"].to_numpy(float)
        legend = source if source == "measured" else f"simulated ({source})"
        _add_signals(add, data, t, source, table, ts, legend, p_amb, n_points)
        if source != "measured":
            _add_aligned(add, fig, index, data, source, table, ts, legend, p_amb, n_points)
        _add_valves(add, source, table, ts, legend, rows)
    _run_layout(fig, rows, title)
    return fig


def _signal(sig: str, table: pd.DataFrame, p_amb: float) -> np.ndarray:
    """One signal of a run table in display units (force as is, in N).

    Parameters
    ----------
    sig : str
        Column name (one of :data:`RUN_SIGNALS`).
    table : DataFrame
        Run table, SI units, pressures absolute [Pa].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    ndarray
        The signal in :data:`UNITS` (pressures gauge).
    """
    return to_display(sig, table[sig], p_amb) if sig != "force" else table[sig].to_numpy(float)


def _run_subplots(rows: int):
    """The empty grid of :func:`run_figure`: signals and valves left, residuals right.

    Parameters
    ----------
    rows : int
        Rows: one per signal and one for the valves.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    from plotly.subplots import make_subplots

    specs = [[{}, {}] for _ in RUN_SIGNALS] + [[{}, None]]
    return make_subplots(
        rows=rows,
        cols=2,
        shared_xaxes="all",
        column_widths=[0.62, 0.38],
        row_heights=[1.0] * len(RUN_SIGNALS) + [0.6],
        vertical_spacing=0.012,
        horizontal_spacing=0.07,
        specs=specs,
    )


def _trace_adder(fig):
    """A function adding one line trace to ``fig``, and the index it fills.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        The figure of :func:`run_figure`.

    Returns
    -------
    add : callable
        ``add(x, y, row, col, source, name, unit, *, base, ...)``; the first trace of
        a legend group shows in the legend.
    index : dict
        ``(group, row, col)`` to the position of the trace in ``fig.data``.
    """
    import plotly.graph_objects as go

    shown: set[str] = set()
    index: dict[tuple[str, int], int] = {}

    def add(
        x,
        y,
        row,
        col,
        source,
        name,
        unit,
        *,
        base,
        group=None,
        dash=None,
        shape="linear",
        hover=None,
        **extra,
    ):
        group = group or source
        fig.add_trace(
            go.Scatter(
                x=x,
                y=y,
                mode="lines",
                name=name,
                legendgroup=group,
                showlegend=group not in shown,
                line={"color": _color(source), "width": 1.1, "dash": dash, "shape": shape},
                hovertemplate=hover or _hover(name if col == 1 else f"Δ {name}", unit),
                meta={"base": base},
                **extra,
            ),
            row=row,
            col=col,
        )
        shown.add(group)
        index[(group, row, col)] = len(fig.data) - 1

    return add, index


def _add_signals(add, data, t, source, table, ts, legend, p_amb, n_points) -> None:
    """The signals of one source (left column) and their residuals (right column).

    Parameters
    ----------
    add : callable
        From :func:`_trace_adder`.
    data : DataFrame
        Measured run table (SI, pressures absolute [Pa]).
    t : ndarray
        Measured time [s].
    source : str
        ``measured`` or a simulation mode.
    table : DataFrame
        That source's run table.
    ts : ndarray
        That source's time [s].
    legend : str
        Legend name of the source.
    p_amb : float
        Ambient pressure, absolute [Pa].
    n_points : int or None
        Points per trace (MinMaxLTTB); None for every sample.
    """
    for row, sig in enumerate(RUN_SIGNALS, start=1):
        if sig not in table:
            continue
        y = _signal(sig, table, p_amb)
        keep = decimate(ts, y, n_points)
        add(
            ts[keep],
            y[keep],
            row,
            1,
            source,
            legend,
            UNITS[sig],
            base=source,
            dash=DASH.get(source),
        )
        if source != "measured" and sig in data:
            ym = _signal(sig, data, p_amb)
            r = _residual_on(t, ym, ts, y)
            keep_r = decimate(t, r, n_points)
            add(
                t[keep_r],
                r[keep_r],
                row,
                2,
                source,
                legend,
                RESIDUAL_UNITS.get(sig, "bar"),
                base="measured",
                dash=DASH.get(source),
            )


def _add_aligned(add, fig, index, data, source, table, ts, legend, p_amb, n_points) -> None:
    """A simulation's cycle-aligned signals (hidden at first), left column.

    Parameters
    ----------
    add, index : callable, dict
        From :func:`_trace_adder`.
    fig : plotly.graph_objects.Figure
        The figure ``add`` fills.
    data : DataFrame
        Measured run table (SI, pressures absolute [Pa]).
    source : str
        Simulation mode.
    table : DataFrame
        Its run table.
    ts : ndarray
        Its time [s].
    legend : str
        Legend name of the source.
    p_amb : float
        Ambient pressure, absolute [Pa].
    n_points : int or None
        Points per trace (MinMaxLTTB); None for every sample.
    """
    windows = cycle_windows(data, table)
    for row, sig in enumerate(RUN_SIGNALS, start=1):
        if sig not in table or not windows:
            continue
        y = _signal(sig, table, p_amb)
        keep = decimate(ts, y, n_points)
        xa, ya = align_cycles(ts[keep], y[keep], windows)
        src = index[(source, row, 1)]
        add(
            xa,
            ya,
            row,
            1,
            source,
            f"{legend}, cycle-aligned",
            UNITS[sig],
            base=source,
            group=f"{source}-cycles",
            dash="dot",
            visible="legendonly",
        )
        fig.data[-1].meta = {"base": source, "source": src, "windows": windows}


def _add_valves(add, source, table, ts, legend, rows: int) -> None:
    """The valve commands of one source as steps: val1 at 0-0.8, val2 at 1-1.8, val3 at 2-2.8.

    Parameters
    ----------
    add : callable
        From :func:`_trace_adder`.
    source : str
        ``measured`` or a simulation mode (``replay`` runs the logged valves: none drawn).
    table : DataFrame
        That source's run table, ``val1..3`` (bool).
    ts : ndarray
        That source's time [s].
    legend : str
        Legend name of the source.
    rows : int
        The valves' row (the last).
    """
    for k, v in enumerate(VALVES):
        if v not in table or (source == "replay"):  # replay runs the logged valves
            continue
        vals = table[v].to_numpy(bool)
        keep = _steps(vals)
        add(
            ts[keep],
            k + 0.8 * vals[keep].astype(float),
            rows,
            1,
            source,
            legend,
            "",
            base=source,
            dash=DASH.get(source),
            shape="hv",
            hover=f"{v} %{{customdata}}<extra>{legend}</extra>",
            customdata=np.where(vals[keep], "on", "off"),
        )


def _run_layout(fig, rows: int, title: str) -> None:
    for row, sig in enumerate(RUN_SIGNALS, start=1):
        fig.update_yaxes(title_text=f"{sig} [{UNITS[sig]}]", row=row, col=1)
        fig.update_yaxes(title_text=f"Δ{sig} [{RESIDUAL_UNITS.get(sig, 'bar')}]", row=row, col=2)
    fig.update_yaxes(
        title_text="valves",
        tickvals=[0.4, 1.4, 2.4],
        ticktext=list(VALVES),
        range=[-0.2, 3.0],
        fixedrange=True,
        row=rows,
        col=1,
    )
    fig.update_xaxes(hoverformat=".3f")  # the hover's time [s], to the millisecond sample
    fig.update_xaxes(title_text="t [s]", row=rows, col=1)
    fig.update_xaxes(title_text="t [s]", row=rows - 1, col=2)
    fig.update_xaxes(showticklabels=True, row=rows - 1, col=2)
    fig.update_layout(
        title={"text": title, "x": 0.01, "font": {"size": 13}} if title else None,
        height=RUN_HEIGHT,
        margin={"l": 60, "r": 15, "t": 95 if title else 70, "b": 40},
        hovermode="x unified",
        legend={
            "orientation": "h",
            "x": 0.0,
            "y": 1.035,
            "yanchor": "bottom",
            "font": {"size": 11},
        },
        template=TEMPLATE,
        annotations=[
            {
                "text": "residual (simulated − measured)",
                "xref": "x2 domain",
                "yref": "paper",
                "x": 0.5,
                "y": 1.0,
                "yanchor": "bottom",
                "showarrow": False,
                "font": {"size": 11},
            }
        ],
    )


# --------------------------------------------------------------------------- campaign


#: The page's plotly template: white, light grid, the report's font.
TEMPLATE = {
    "layout": {
        "font": {"family": "DejaVu Sans, Liberation Sans, Arial, sans-serif", "size": 11},
        "paper_bgcolor": "white",
        "plot_bgcolor": "white",
        "xaxis": {
            "gridcolor": "#e4e4e4",
            "linecolor": "#888",
            "zeroline": False,
            "ticks": "outside",
        },
        "yaxis": {
            "gridcolor": "#e4e4e4",
            "linecolor": "#888",
            "zeroline": False,
            "ticks": "outside",
        },
        "hoverlabel": {"font": {"size": 11}},
        "colorway": ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"],
    }
}


def energy_figure(rows: pd.DataFrame):
    """E_rec and η against the critical pressure, one line per supply pressure, one
    column per tank volume (the paper's Fig. 11); hover names the run.

    Parameters
    ----------
    rows : DataFrame
        Recovery runs: ``run_id``, ``anchor``, ``supply_pressure_bar``,
        ``critical_pressure_bar``, ``tank_volume_l`` [bar, bar, L], ``E_rec_J`` [J],
        ``efficiency`` [-] and their ``_u`` standard uncertainties.
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    volumes = sorted(rows["tank_volume_l"].dropna().unique())
    fig = make_subplots(
        rows=2,
        cols=len(volumes),
        shared_xaxes=True,
        shared_yaxes=True,
        subplot_titles=[f"V_t = {v:g} L" for v in volumes],
        vertical_spacing=0.08,
        horizontal_spacing=0.03,
    )
    supplies = sorted(rows["supply_pressure_bar"].dropna().unique())
    colors = TEMPLATE["layout"]["colorway"]
    panels = (("E_rec_J", "E_rec", "J", 1.0, ".0f"), ("efficiency", "η", "%", 100.0, ".1f"))
    legend: set = set()
    for j, vt in enumerate(volumes, start=1):
        for i, ps in enumerate(supplies):
            g = rows[(rows["tank_volume_l"] == vt) & (rows["supply_pressure_bar"] == ps)]
            g = g.sort_values("critical_pressure_bar")
            for r, (col, name, unit, scale, fmt) in enumerate(panels, start=1):
                if col not in g or g.empty:
                    continue
                err = g[f"{col}_u"].to_numpy(float) * scale if f"{col}_u" in g else None
                fig.add_trace(
                    go.Scatter(
                        x=g["critical_pressure_bar"].to_numpy(float),
                        y=g[col].to_numpy(float) * scale,
                        error_y={"type": "data", "array": err, "visible": err is not None},
                        mode="lines+markers",
                        name=f"p_s {ps:g} bar",
                        legendgroup=f"ps{ps:g}",
                        showlegend=r == 1 and ps not in legend,
                        marker={"color": colors[i % len(colors)], "size": 7},
                        line={"color": colors[i % len(colors)], "width": 1.2},
                        customdata=np.stack(
                            [g["run_id"], g["anchor"], err if err is not None else g[col] * 0],
                            axis=-1,
                        ),
                        hovertemplate=f"<b>%{{customdata[0]}}</b><br>{name} %{{y:{fmt}}} ± "
                        f"%{{customdata[2]:{fmt}}} {unit}<br>p_b %{{x:g}} bar<extra></extra>",
                    ),
                    row=r,
                    col=j,
                )
                legend.add(ps)
    fig.update_xaxes(title_text="critical pressure p_b [bar]", row=2)
    fig.update_yaxes(title_text="E_rec [J]", row=1, col=1)
    fig.update_yaxes(title_text="η [%]", row=2, col=1)
    fig.update_layout(
        height=580,
        template=TEMPLATE,
        margin={"l": 60, "r": 15, "t": 85, "b": 45},
        legend={"orientation": "h", "y": 1.06, "yanchor": "bottom", "x": 0.0},
    )
    return fig


def heatmap_figure(grids: list, titles: list[str], vmax: float, colorbar: str):
    """Heat maps over the factorial (one per signal), hover and click naming the run.

    Parameters
    ----------
    grids : list of (DataFrame, DataFrame, DataFrame)
        Per panel: values (rows: supply / critical pressure, columns: tank volume),
        run ids of the cells and their split (same shape; "" where no run).
    titles : list of str
        Panel titles.
    vmax : float
        Top of the shared colour scale (same unit as the values).
    colorbar : str
        Colour bar title with its unit.
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=1,
        cols=len(grids),
        shared_yaxes=True,
        subplot_titles=titles,
        horizontal_spacing=0.02,
    )
    for j, (grid, ids, split) in enumerate(grids, start=1):
        z = grid.to_numpy(float)
        text = np.where(np.isfinite(z), np.char.mod("%.1f", np.nan_to_num(z)), MISSING)
        fig.add_trace(
            go.Heatmap(
                z=z,
                x=[f"{c} L" for c in grid.columns],
                y=list(grid.index),
                zmin=0.0,
                zmax=vmax,
                colorscale="Viridis",
                showscale=j == len(grids),
                colorbar={"title": {"text": colorbar}},
                text=text,
                texttemplate="%{text}",
                customdata=np.stack([ids.to_numpy(str), split.to_numpy(str)], axis=-1),
                hovertemplate="<b>%{customdata[0]}</b> (%{customdata[1]})<br>"
                + titles[j - 1]
                + " %{z:.2f}"
                + f" {colorbar.split('[')[-1].rstrip(']')}"
                + "<br>p_s / p_b %{y} bar, V_t %{x}<extra></extra>",
                xgap=1,
                ygap=1,
            ),
            row=1,
            col=j,
        )
        # held-out runs outlined in red, as in the static figure
        rows_, cols_ = np.nonzero(split.to_numpy(str) == "holdout")
        suffix = "" if j == 1 else str(j)
        for i, k in zip(rows_, cols_, strict=True):
            fig.add_shape(
                type="rect",
                x0=k - 0.46,
                x1=k + 0.46,
                y0=i - 0.46,
                y1=i + 0.46,
                xref=f"x{suffix}",
                yref=f"y{suffix}",
                line={"color": "red", "width": 2.5},
            )
    fig.update_yaxes(title_text="p_s / p_b [bar]", autorange="reversed", row=1, col=1)
    fig.update_layout(height=380, template=TEMPLATE, margin={"l": 80, "r": 10, "t": 40, "b": 40})
    return fig


def correlation_figure(names: list[str], matrix):
    """Correlation matrix of the fitted parameters, hover naming both parameters.

    Parameters
    ----------
    names : list of str
        Parameter names.
    matrix : array_like, shape (n, n)
        Correlation coefficients [-], NaN where unknown.
    """
    import plotly.graph_objects as go

    m = np.asarray(matrix, dtype=float)
    n = len(names)
    text = np.where(np.isfinite(m), np.char.mod("%+.2f", np.nan_to_num(m)), "")
    fig = go.Figure(
        go.Heatmap(
            z=m,
            x=list(names),
            y=list(names),
            zmin=-1.0,
            zmax=1.0,
            colorscale="RdBu_r",
            text=text,
            texttemplate="%{text}" if n <= 20 else None,
            colorbar={"title": {"text": "correlation [-]"}},
            hovertemplate="%{y} × %{x}: %{z:+.3f}<extra></extra>",
            xgap=1,
            ygap=1,
        )
    )
    size = min(720, 160 + 34 * n)
    fig.update_yaxes(autorange="reversed", scaleanchor="x")
    fig.update_layout(
        height=size,
        width=size + 120,
        template=TEMPLATE,
        margin={"l": 90, "r": 10, "t": 20, "b": 90},
    )
    return fig


# --------------------------------------------------------------------------- page encoding


def _b64(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array).tobytes()).decode("ascii")


def quantize(y) -> tuple[np.ndarray, float, float]:
    """Values as 16-bit integers: ``(q, scale, offset)`` with ``y = (q + 32766) * scale + offset``.

    The step ``scale`` is 1/65532 of the finite range; ``q = -32768`` is NaN.
    """
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    lo = float(y[ok].min()) if ok.any() else 0.0
    hi = float(y[ok].max()) if ok.any() else 0.0
    scale = (hi - lo) / (2 * _Q_HALF) if hi > lo else 1.0
    q = np.full(y.shape, NAN_CODE, dtype=np.int64)
    q[ok] = np.rint((y[ok] - lo) / scale).astype(np.int64) - _Q_HALF
    return q, scale, lo


def grid_indices(x, grid: dict | None) -> np.ndarray | None:
    """Indices of the times ``x`` [s] in a uniform ``grid`` (:func:`time_grid`), or None
    when ``x`` is not on it or a step between kept points exceeds 16 bits."""
    x = np.asarray(x, dtype=float)
    if grid is None or not len(x) or not np.isfinite(x).all():
        return None
    idx = np.rint((x - grid["t0"]) / grid["dt"]).astype(np.int64)
    steps = np.diff(idx, prepend=0)
    on_grid = np.allclose(grid["t0"] + idx * grid["dt"], x, rtol=0.0, atol=grid["dt"] * 1e-3)
    return idx if on_grid and steps.min() >= 0 and steps.max() < 65536 else None


class Pack:
    """Arrays of 16-bit steps (each value minus the previous one, mod 2^16) in one block.

    ``add`` returns the ``[start, count]`` of an array in 16-bit words; ``block()`` is
    the gzip of all of them, base64 (fixed gzip header: same arrays, same bytes).
    """

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._words = 0

    def add(self, values: np.ndarray, signed: bool) -> list[int]:
        steps = np.diff(np.asarray(values, dtype=np.int64), prepend=0)
        self._parts.append(steps.astype("<i2" if signed else "<u2").tobytes())
        start, self._words = self._words, self._words + len(steps)
        return [start, len(steps)]

    def block(self) -> str | None:
        if not self._parts:
            return None
        import gzip

        return _b64(np.frombuffer(gzip.compress(b"".join(self._parts), 9, mtime=0), np.uint8))


def encode_line(x, y, grid: dict | None, pack: Pack) -> tuple[dict, dict]:
    """The page's ``x`` and ``y`` records of a line trace (see ``templates/interactive.js``).

    ``x``: ``{"d": [start, count]}`` index steps into ``grid`` in ``pack``, or
    ``{"f": base64 float32}`` [s] off a grid. ``y``: ``{"d": [start, count], "s": scale,
    "o": offset}`` (:func:`quantize`).
    """
    idx = grid_indices(x, grid)
    xrec = (
        {"d": pack.add(idx, signed=False)}
        if idx is not None
        else {"f": _b64(np.asarray(x, dtype="<f4"))}
    )
    q, scale, offset = quantize(y)
    return xrec, {"d": pack.add(q, signed=True), "s": scale, "o": offset}


def time_grid(t) -> dict | None:
    """``{"t0", "dt", "n"}`` when ``t`` [s] is a uniform grid (to 0.1 % of a step), else None."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2 or not np.isfinite(t).all():
        return None
    dt = (t[-1] - t[0]) / (len(t) - 1)
    if dt <= 0 or np.abs(t - (t[0] + dt * np.arange(len(t)))).max() > 1e-3 * dt:
        return None
    return {"t0": float(t[0]), "dt": float(dt), "n": len(t)}


def _plain(obj):
    """JSON-ready copy of a plotly JSON dict (numpy arrays and scalars to lists/floats)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def page_spec(fig, grids: dict | None = None) -> dict:
    """A figure as the page stores it: layout without template, compact trace arrays.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        From :func:`run_figure` or a campaign figure.
    grids : dict of str to dict, optional
        Sample grids by source (:func:`time_grid`); traces whose ``meta["base"]``
        names one store their times as indices into it.

    Returns
    -------
    dict
        ``{"data": [...], "layout": {...}, "grids": {...}, "block": ...}`` ready for
        ``json.dumps``; line traces carry ``x``/``y`` as :func:`encode_line` records
        into ``block``, and the cycle-aligned traces only their source trace and windows
        (the page rebuilds them).
    """
    spec = fig.to_plotly_json()
    layout = _plain(spec["layout"])
    layout.pop("template", None)
    data = []
    pack = Pack()
    for obj, trace in zip(fig.data, spec["data"], strict=True):
        meta = obj.meta if isinstance(obj.meta, dict) else {}
        # other arrays stay plotly's typed-array records, which plotly.js decodes
        out = _plain({k: v for k, v in trace.items() if k != "meta"})
        if "source" in meta:
            out.pop("x", None)
            out.pop("y", None)
            out["derive"] = {"source": meta["source"], "windows": _plain(meta["windows"])}
        elif obj.type == "scatter" and "base" in meta:
            out["x"], out["y"] = encode_line(obj.x, obj.y, (grids or {}).get(meta["base"]), pack)
            out["grid"] = meta["base"]
        data.append(out)
    out = {"data": data, "layout": layout, "grids": _plain(grids or {})}
    block = pack.block()
    if block:
        out["block"] = block
    return out


def spec_json(spec: dict) -> str:
    """Compact, deterministic JSON of a page spec, safe inside ``<script>``."""
    text = json.dumps(spec, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def plotly_js() -> str:
    """The plotly.js bundle shipped with the plotly package (minified, offline)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def template_json() -> str:
    """The page's shared plotly template as JSON (applied to every figure by the page)."""
    return spec_json(TEMPLATE)


def config_json() -> str:
    """The page's plotly config as JSON."""
    return spec_json(CONFIG)
