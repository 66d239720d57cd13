"""Figures of the energy step, drawn from the stored tables only.

- :func:`plot_vs_critical`: recovered energy or efficiency vs critical pressure,
  one line per supply pressure (the paper's Fig. 11), for one tank volume.
- :func:`plot_tank_pressure`: tank pressure at the end of each cycle vs cycle
  (the paper's Figs. 6 and 7).

Each takes ``ax=None`` and returns the axes. A run whose value is NaN (a
missing channel) is left out of that panel only, and the caller is told.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.plotting import new_figure, save_figure

#: Fig. 6: 6 bar, 1.5 bar, 4 L; the paper reads 4.36 bar after 5 cycles
FIG6_RUN = (6.0, 1.5, 4.0)
FIG6_PAPER_BAR = 4.36
#: Fig. 7: 5, 6, 7 bar at 1 bar, 4 L
FIG7_RUNS = ((5.0, 1.0, 4.0), (6.0, 1.0, 4.0), (7.0, 1.0, 4.0))
#: the paper's efficiency range, Sec. 5.1 [-]
PAPER_EFFICIENCY = (0.23, 0.287)

_QUANTITY = {
    "E_rec_J": ("recovered energy $E_{rec}$ [kJ]", 1e-3),
    "E_stored_J": ("stored exergy $E_{stored}$ [kJ]", 1e-3),
    "efficiency": (r"efficiency $\eta = E_{rec}/E_W$ [%]", 100.0),
    "efficiency_stored": (r"$E_{stored}/E_W$ [%]", 100.0),
}


_SHORT = {
    "E_rec_J": "$E_{rec}$",
    "E_stored_J": "$E_{stored}$",
    "efficiency": "$E_{rec}/E_W$",
    "efficiency_stored": "$E_{stored}/E_W$",
}
#: one colour per supply pressure in every figure [bar gauge -> colour]
_COLOURS = {5.0: "tab:blue", 6.0: "tab:orange", 7.0: "tab:green"}


def _recovery(runs: pd.DataFrame) -> pd.DataFrame:
    return runs[runs["recovery"].astype(str).str.lower().eq("true")]


def _select(runs, ps, pb, vt):
    sel = runs[
        np.isclose(runs["supply_pressure_bar"].astype(float), ps)
        & np.isclose(runs["critical_pressure_bar"].astype(float), pb)
        & np.isclose(runs["tank_volume_l"].astype(float), vt)
    ]
    return sel


def plot_vs_critical(
    runs: pd.DataFrame,
    quantity: str,
    tank_volume_l: float,
    ax=None,
    *,
    dashed: bool = False,
    named: bool = False,
):
    """``quantity`` vs critical pressure, one line per supply pressure (paper Fig. 11).

    Parameters
    ----------
    runs : DataFrame
        ``energy_runs.csv``.
    quantity : str
        ``E_rec_J``, ``E_stored_J``, ``efficiency`` or ``efficiency_stored``;
        its ``*_u`` column gives the error bars (one standard uncertainty).
    tank_volume_l : float
        Tank volume of the series [L].
    ax : matplotlib Axes, optional
    dashed : bool
        Dashed lines, open markers, the quantity's name in the legend (a
        second quantity on the same axes); colours follow the supply pressure.
    named : bool
        The quantity's name in the legend (implied by ``dashed``).

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = new_figure()
    label, scale = _QUANTITY[quantity]
    style = {"linestyle": "--", "markerfacecolor": "white"} if dashed else {}
    suffix = f" ({_SHORT[quantity]})" if dashed or named else ""
    rec = _recovery(runs)
    rec = rec[np.isclose(rec["tank_volume_l"].astype(float), tank_volume_l)]
    drawn = 0
    for ps, grp in rec.groupby("supply_pressure_bar"):
        grp = grp.sort_values("critical_pressure_bar")
        ok = grp[np.isfinite(grp[quantity].astype(float))]
        if ok.empty:
            continue
        ax.errorbar(
            ok["critical_pressure_bar"],
            ok[quantity].astype(float) * scale,
            yerr=ok[f"{quantity}_u"].astype(float) * scale,
            marker="o",
            capsize=3,
            color=_COLOURS.get(float(ps)),
            label=f"$p_s$ = {ps:g} bar{suffix}",
            **style,
        )
        drawn += 1
    if not drawn:
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel("critical pressure $p_b$ [bar]")
    ax.set_ylabel(label)
    ax.set_title(f"$V_t$ = {tank_volume_l:g} L")
    if drawn:
        ax.legend()
    return ax


def plot_tank_pressure(cycles: pd.DataFrame, runs: pd.DataFrame, keys, ax=None, paper=None):
    """Tank pressure (gauge) at the end of each cycle vs cycle (paper Figs. 6 and 7).

    Parameters
    ----------
    cycles : DataFrame
        ``energy_cycles.csv``.
    runs : DataFrame
        ``energy_runs.csv`` (to find the runs of ``keys``).
    keys : sequence of (supply bar, critical bar, tank L)
        The runs to draw.
    ax : matplotlib Axes, optional
    paper : (cycle, bar), optional
        A published point to mark.

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = new_figure()
    drawn = 0
    for ps, pb, vt in keys:
        sel = _select(_recovery(runs), ps, pb, vt)
        if sel.empty:
            continue
        rid = sel["run_id"].iloc[0]
        c = cycles[cycles["run_id"] == rid].sort_values("cycle")
        c = c[np.isfinite(c["p_t_end_bar"].astype(float))]
        if c.empty:
            continue
        ax.plot(c["cycle"], c["p_t_end_bar"], marker="o", label=f"{rid} (measured)")
        drawn += 1
    if paper is not None:
        ax.plot(*paper, marker="*", markersize=12, linestyle="none", color="k", label="paper")
    if not drawn:
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel("cycle")
    ax.set_ylabel("tank pressure at cycle end $p_t$ [bar gauge]")
    ax.xaxis.get_major_locator().set_params(integer=True)
    if drawn or paper is not None:  # (a legend of nothing warns)
        ax.legend()
    return ax


def missing_for_figures(runs: pd.DataFrame) -> list[str]:
    """One message per recovery run that a figure panel has to leave out, and why."""
    msgs = []
    for r in _recovery(runs).itertuples(index=False):
        lacks = [q for q in ("E_rec_J", "efficiency") if not np.isfinite(float(getattr(r, q)))]
        if lacks:
            panels = "all energy figures" if len(lacks) == 2 else f"the {lacks[0]} panels"
            why = f" ({r.message})" if isinstance(r.message, str) and r.message else ""
            msgs.append(f"run {r.run_id}: {' and '.join(lacks)} NaN, left out of {panels}{why}")
    return msgs


def write_figures(runs: pd.DataFrame, cycles: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    """Draw every figure of the energy step into ``out_dir`` (SVG and PNG).

    Returns
    -------
    list of Path
        Files written.
    """
    out_dir = Path(out_dir)
    written = []
    fig, axes = new_figure(1, 2, width=8.0, height=3.6)
    plot_vs_critical(runs, "E_rec_J", 4.0, ax=axes[0])
    plot_vs_critical(runs, "efficiency", 4.0, ax=axes[1], named=True)
    plot_vs_critical(runs, "efficiency_stored", 4.0, ax=axes[1], dashed=True)
    lo, hi = 100 * np.array(PAPER_EFFICIENCY)
    axes[1].axhspan(lo, hi, color="0.85", zorder=0, label=f"paper: {lo:g}-{hi:g} %")
    axes[1].set_ylabel("efficiency [%]")
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    axes[0].set_title("(a) recovered energy, $V_t$ = 4 L")
    axes[1].set_title("(b) efficiency, $V_t$ = 4 L")
    written += save_figure(fig, out_dir / "fig11_energy_efficiency")

    volumes = sorted(_recovery(runs)["tank_volume_l"].dropna().astype(float).unique())
    if volumes:
        fig, axes = new_figure(
            2,
            len(volumes),
            width=2.3 * len(volumes),
            height=5.0,
            sharey="row",
            squeeze=False,
            layout="constrained",
        )
        for j, vt in enumerate(volumes):
            plot_vs_critical(runs, "E_rec_J", vt, ax=axes[0, j])
            plot_vs_critical(runs, "efficiency", vt, ax=axes[1, j])
            axes[0, j].set_xlabel("")
            axes[1, j].set_title("")
            if j:
                axes[0, j].set_ylabel("")
                axes[1, j].set_ylabel("")
                for ax in axes[:, j]:
                    if ax.get_legend() is not None:
                        ax.get_legend().remove()
        written += save_figure(fig, out_dir / "fig11_all_volumes")

    fig, axes = new_figure(1, 2, width=7.5, height=3.2, sharey=True)
    plot_tank_pressure(cycles, runs, [FIG6_RUN], ax=axes[0], paper=(5, FIG6_PAPER_BAR))
    plot_tank_pressure(cycles, runs, FIG7_RUNS, ax=axes[1])
    axes[0].set_title("(a) Fig. 6: 6 bar, $p_b$ 1.5 bar, 4 L")
    axes[1].set_title("(b) Fig. 7: 5/6/7 bar, $p_b$ 1 bar, 4 L")
    axes[1].set_ylabel("")
    written += save_figure(fig, out_dir / "tank_pressure_vs_cycle")
    return written
