"""Figures of the report: plot functions (``ax=None`` in, axes out) and embedding.

Figures are embedded in the HTML as PNG data URIs written with the project's
style (``pipeline.plotting``) and no software stamp, so the same inputs give
the same bytes. Pressures are shown in bar gauge (as on the bench),
positions in mm, times in s.
"""

from __future__ import annotations

import base64
import io

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator

from pipeline.plotting import new_figure
from pipeline.report.display import COLORS, residual, to_display

#: PNG resolution of embedded figures [dpi]: sharp at A4 print width, small files.
DPI = 110
LINESTYLES = {"measured": "-", "replay": "-", "predict": "--"}
#: Drawing order: predict below the measurement, replay (the primary check) on top.
ZORDER = {"predict": 1.5, "measured": 2.0, "replay": 2.5}
#: Axis labels of the compared signals (display units).
SIGNAL_LABELS = {
    "x": "x [mm]",
    "p_a": "p_a [bar g]",
    "p_b": "p_b [bar g]",
    "p_t": "p_t [bar g]",
    "p_s": "p_s [bar g]",
}
RESIDUAL_LABELS = {
    "x": "Δx [mm]",
    "p_a": "Δp_a [bar]",
    "p_b": "Δp_b [bar]",
    "p_t": "Δp_t [bar]",
    "p_s": "Δp_s [bar]",
}


def png_data_uri(fig, dpi: int = DPI) -> str:
    """Return ``fig`` as a ``data:image/png;base64,...`` URI and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int
        Resolution [dots per inch].
    """
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    finally:
        plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def plot_run_traces(data: pd.DataFrame, simulated: dict, p_amb: float, axes=None):
    """Measured and simulated x, p_a, p_b, p_t, p_s over time, with residuals.

    Parameters
    ----------
    data : DataFrame
        Measured run table (``t`` [s], ``x`` [m], pressures absolute [Pa]).
    simulated : dict of str to DataFrame
        Simulated run tables by mode (``replay``, ``predict``); may be empty.
    p_amb : float
        Ambient pressure, absolute [Pa].
    axes : ndarray of Axes, optional
        Shape (5, 2): left column signals, right column residuals
        (simulated - measured); shape (5, 1) when there is no simulation.

    Returns
    -------
    ndarray of Axes, shape (5, 2) or (5, 1)
    """
    from pipeline.schema import TRACE_SIGNALS

    ncols = 2 if simulated else 1
    if axes is None:
        _, axes = new_figure(
            len(TRACE_SIGNALS),
            ncols,
            width=7.0,
            height=6.4,
            sharex="col",
            squeeze=False,
            gridspec_kw={"width_ratios": [2.2, 1.0][:ncols]},
        )
    t = data["t"].to_numpy(float)
    for i, sig in enumerate(TRACE_SIGNALS):
        ax = axes[i, 0]
        measured = to_display(sig, data[sig], p_amb) if sig in data else None
        if measured is not None:
            ax.plot(
                t,
                measured,
                color=COLORS["measured"],
                lw=0.8,
                label="measured",
                zorder=ZORDER["measured"],
            )
        for mode, sim in simulated.items():
            if sig not in sim or "t" not in sim:
                continue
            ts = sim["t"].to_numpy(float)
            ys = to_display(sig, sim[sig], p_amb)
            color = COLORS.get(mode, "tab:green")
            z = ZORDER.get(mode, 1.0)
            ax.plot(ts, ys, color=color, ls=LINESTYLES.get(mode, "-"), lw=0.8, label=mode, zorder=z)
            if measured is not None:
                axes[i, 1].plot(t, residual(t, measured, ts, ys), color=color, lw=0.6, zorder=z)
        ax.set_ylabel(SIGNAL_LABELS[sig])
        if ncols == 2:
            axes[i, 1].set_ylabel(RESIDUAL_LABELS[sig])
            axes[i, 1].axhline(0.0, color="0.5", lw=0.5)
    fig = axes[0, 0].figure
    handles, labels = axes[0, 0].get_legend_handles_labels()
    labels = [lab if lab == "measured" else f"simulated ({lab})" for lab in labels]
    fig.legend(
        handles,
        labels,
        loc="upper left",
        ncols=3,
        frameon=False,
        fontsize=8,
        bbox_to_anchor=(0.08, 1.0),
    )
    if ncols == 2:
        axes[0, 1].set_title("residual (simulated − measured)", fontsize=8)
        axes[-1, 1].set_xlabel("t [s]")
        axes[-1, 1].xaxis.set_major_locator(MaxNLocator(5))
    axes[-1, 0].set_xlabel("t [s]")
    fig.align_ylabels(axes[:, 0])
    # fixed margins (tight_layout would cost a third of the figure's time; 36 of them)
    fig.subplots_adjust(left=0.1, right=0.985, top=0.935, bottom=0.07, hspace=0.12, wspace=0.32)
    return axes


def plot_factorial_heatmap(
    grid: pd.DataFrame,
    holdout: pd.DataFrame | None = None,
    *,
    vmax: float | None = None,
    title: str = "",
    ax=None,
):
    """Heat map of one value over the factorial, annotated; held-out cells outlined.

    Parameters
    ----------
    grid : DataFrame
        Values (e.g. NRMSE [%]); index: row labels (supply x critical
        pressure), columns: tank volumes. NaN cells are grey.
    holdout : DataFrame of bool, optional
        Same shape; True cells get a thick outline.
    vmax : float, optional
        Top of the colour scale (shared between panels).
    title : str
        Axes title.
    ax : Axes, optional
    """
    if ax is None:
        _, ax = new_figure(width=2.2, height=3.6)
    values = grid.to_numpy(float)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    image = ax.imshow(np.ma.masked_invalid(values), cmap=cmap, vmin=0.0, vmax=vmax, aspect="auto")
    ax.set_xticks(range(values.shape[1]), [str(c) for c in grid.columns])
    ax.set_yticks(range(values.shape[0]), [str(r) for r in grid.index])
    ax.grid(False)
    top = vmax if vmax else np.nanmax(values) if np.isfinite(values).any() else 1.0
    for (i, j), v in np.ndenumerate(values):
        text = "–" if not np.isfinite(v) else f"{v:.1f}" if v < 100 else f"{v:.0f}"
        color = "black" if (np.isfinite(v) and v > 0.6 * top) else "white"
        if not np.isfinite(v):
            color = "0.3"
        ax.text(j, i, text, ha="center", va="center", fontsize=6.5, color=color)
        if holdout is not None and bool(holdout.iat[i, j]):
            ax.add_patch(Rectangle((j - 0.46, i - 0.46), 0.92, 0.92, fill=False, ec="red", lw=1.6))
    ax.set_title(title)
    return ax, image


def plot_correlation(names: list[str], matrix, ax=None):
    """Correlation matrix of the fitted parameters as a heat map.

    Parameters
    ----------
    names : list of str
        Parameter names (rows and columns).
    matrix : array_like, shape (n, n)
        Correlation coefficients [-], NaN where unknown.
    ax : Axes, optional
    """
    n = len(names)
    if ax is None:
        size = min(6.5, 1.6 + 0.38 * n)
        _, ax = new_figure(width=size + 0.9, height=size)
    m = np.asarray(matrix, dtype=float)
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.85")
    image = ax.imshow(np.ma.masked_invalid(m), cmap=cmap, vmin=-1.0, vmax=1.0)
    ax.set_xticks(range(n), names, rotation=60, ha="right")
    ax.set_yticks(range(n), names)
    ax.grid(False)
    if n <= 20:
        for (i, j), v in np.ndenumerate(m):
            if np.isfinite(v):
                ax.text(
                    j,
                    i,
                    f"{v:.2f}",
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="white" if abs(v) > 0.6 else "black",
                )
    ax.figure.colorbar(image, ax=ax, shrink=0.8, label="correlation [-]")
    return ax


def plot_energy_vs_critical(
    energy_runs: pd.DataFrame, column: str, ylabel: str, scale: float = 1.0, ax=None
):
    """A per-run energy quantity vs critical pressure, one line per supply pressure.

    Paper Fig. 11 style; error bars are the standard uncertainty (``<column>_u``).

    Parameters
    ----------
    energy_runs : DataFrame
        ``energy_runs.csv`` rows of one tank volume (recovery runs).
    column : str
        Column to plot (e.g. ``E_rec_J`` [J], ``efficiency`` [-]).
    ylabel : str
        Axis label with its unit.
    scale : float
        Display factor (100 for percent).
    ax : Axes, optional
    """
    if ax is None:
        _, ax = new_figure(width=3.3, height=2.6)
    for i, (ps, group) in enumerate(energy_runs.groupby("supply_pressure_bar", sort=True)):
        g = group.sort_values("critical_pressure_bar")
        err = g[f"{column}_u"].to_numpy(float) * scale if f"{column}_u" in g else None
        ax.errorbar(
            g["critical_pressure_bar"],
            g[column].to_numpy(float) * scale,
            yerr=err,
            marker="os^dv"[i % 5],
            ms=4,
            capsize=2,
            lw=1.0,
            label=f"p_s {ps:g} bar",
        )
    ax.set_xlabel("critical pressure p_b [bar]")
    ax.set_ylabel(ylabel)
    ax.legend(frameon=False)
    return ax


def plot_tank_pressure_cycles(
    cycles: pd.DataFrame, ax=None, *, label_by: str = "tank_volume_l", title: str = ""
):
    """Tank pressure at the end of each cycle vs cycle index, one line per run.

    Parameters
    ----------
    cycles : DataFrame
        ``energy_cycles.csv`` rows (``run_id, cycle, p_t_end_bar`` [bar gauge]),
        joined with the run's operating point.
    ax : Axes, optional
    label_by : str
        Column whose value colours and labels the lines.
    title : str
        Axes title.
    """
    if ax is None:
        _, ax = new_figure(width=3.3, height=2.6)
    levels = sorted(cycles[label_by].dropna().unique()) if label_by in cycles else []
    cmap = plt.get_cmap("viridis")
    styles = ["-", "--", ":", "-."]
    pbs = (
        sorted(cycles["critical_pressure_bar"].dropna().unique())
        if "critical_pressure_bar" in cycles
        else []
    )
    seen = set()
    for _run_id, g in cycles.groupby("run_id", sort=True):
        g = g.sort_values("cycle")
        lev = g[label_by].iloc[0] if label_by in g else None
        k = levels.index(lev) if lev in levels else 0
        pb = g["critical_pressure_bar"].iloc[0] if "critical_pressure_bar" in g else None
        ls = styles[pbs.index(pb) % 4] if pb in pbs else "-"
        color = cmap(k / max(1, len(levels) - 1) * 0.85)
        label = f"{lev:g} L" if lev is not None and lev not in seen else None
        seen.add(lev)
        ax.plot(
            g["cycle"],
            g["p_t_end_bar"],
            marker="o",
            ms=2.5,
            lw=0.9,
            ls=ls,
            color=color,
            label=label,
        )
    ax.set_xlabel("cycle [-]")
    ax.set_ylabel("p_t at cycle end [bar g]")
    if title:
        ax.set_title(title)
    return ax


def plot_predicted_vs_measured(
    frame: pd.DataFrame,
    measured: str,
    predicted: str,
    label: str,
    ax=None,
    discrete: bool = False,
):
    """Simulated vs measured scatter with the identity line; fit and holdout marked.

    Parameters
    ----------
    frame : DataFrame
        Columns ``measured``, ``predicted``, ``mode`` and ``split``.
    measured, predicted : str
        Column names.
    label : str
        Quantity with its unit (axis labels).
    ax : Axes, optional
    discrete : bool
        Integer quantity: equal points are drawn once, sized by and labelled with
        their count, the modes offset sideways.
    """
    if ax is None:
        _, ax = new_figure(width=3.3, height=3.0)
    markers = {"fit": "o", "holdout": "^"}
    offsets = {"replay": -0.12, "predict": 0.12} if discrete else {}
    for (mode, split), g in frame.groupby(["mode", "split"], sort=True):
        color = COLORS.get(mode, "tab:green")
        face = "none" if split == "holdout" else color
        style = {"marker": markers.get(split, "s"), "color": color, "facecolors": face}
        if not discrete:
            ax.scatter(g[measured], g[predicted], s=16, lw=0.9, label=f"{mode}, {split}", **style)
            continue
        counts = g.groupby([measured, predicted]).size().reset_index(name="n")
        x = counts[measured] + offsets.get(mode, 0.0)
        ax.scatter(
            x, counts[predicted], s=14 + 10 * counts["n"], lw=0.9, label=f"{mode}, {split}", **style
        )
        for xi, yi, n in zip(x, counts[predicted], counts["n"], strict=True):
            if n > 1:
                ax.annotate(
                    str(n),
                    (xi, yi),
                    xytext=(5, 3),
                    textcoords="offset points",
                    fontsize=6,
                    color=color,
                )
    vals = pd.concat([frame[measured], frame[predicted]]).to_numpy(float)
    vals = vals[np.isfinite(vals)]
    if vals.size:
        lo, hi = vals.min(), vals.max()
        pad = 0.05 * (hi - lo) + (0.3 if discrete else 1e-9)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.5", lw=0.7, zorder=0)
    if discrete:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(f"measured {label}")
    ax.set_ylabel(f"simulated {label}")
    ax.legend(frameon=False, fontsize=7)
    return ax


def interactive_run(
    run,
    sim_dir=None,
    *,
    simulated: dict | None = None,
    n_points: int | None = None,
    title: str | None = None,
):
    """The interactive (plotly) figure of one run, as ``index.html`` shows it.

    For notebooks: ``interactive_run("data/runs/ps6_pb1.0_vt4.parquet",
    "data/validate/sim").show()``. Panels: x [mm], p_a, p_b, p_t, p_s [bar gauge],
    force [N] and the valve commands against t [s], and the residuals (simulated −
    measured: [mm], [bar], [N]) on the right; one time axis for all panels; legend
    groups toggle measured, replay, predict and their cycle-aligned views.

    Parameters
    ----------
    run : str, Path or MeasuredRun
        The run's Parquet file written by ``eer ingest`` (run table: ``t`` [s],
        ``x`` [m], pressures absolute [Pa], ``force`` [N], ``val1..3``), or a
        :class:`~pipeline.report.traces.MeasuredRun`.
    sim_dir : str or Path, optional
        Folder of the simulated run tables ``eer validate`` stored
        (``<run_id>.<mode>.parquet``, e.g. ``data/validate/sim``).
    simulated : dict of str to DataFrame, optional
        Simulated run tables by mode (``replay``, ``predict``; same columns and units
        as the run table), instead of or on top of ``sim_dir``'s.
    n_points : int, optional
        Points per trace after MinMaxLTTB decimation; default every sample.
    title : str, optional
        Figure title; default the run id.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    from pipeline.report.interactive import run_figure
    from pipeline.report.traces import MeasuredRun, read_measured, read_simulated

    measured = run if isinstance(run, MeasuredRun) else read_measured(run)
    traces = read_simulated(sim_dir, measured.run_id) if sim_dir is not None else {}
    traces.update(simulated or {})
    return run_figure(
        measured.data,
        traces,
        measured.ambient_pressure_pa,
        n_points=n_points,
        title=measured.run_id if title is None else title,
    )
