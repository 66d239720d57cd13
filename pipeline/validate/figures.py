"""Figures of measured vs simulated runs (reads stored results; matplotlib only here)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PA_PER_BAR = 1e5
SIGNAL_AXES = (("p_a", "p_b"), ("p_t", "p_s"), ("x",), ("force",))
UNITS = {"x": ("x [mm]", 1e3), "force": ("force [N]", 1.0)}


def plot_overlay(measured, sims: dict, axes=None, title: str = ""):
    """Measured signals (solid) and each simulation (dashed) on stacked axes.

    Parameters
    ----------
    measured : DataFrame
        Run table of the measurement.
    sims : dict of str to DataFrame
        Simulated run tables by label (e.g. ``replay``, ``predict``).
    axes : sequence of matplotlib Axes, optional
        Five axes (pressures a/b, tank/supply, x, force, residuals); made if None.

    Returns
    -------
    sequence of Axes
    """
    from pipeline.plotting import new_figure

    if axes is None:
        _, axes = new_figure(5, 1, width=9.0, height=11.0, sharex=True)
    t = measured["t"].to_numpy()
    styles = {"replay": "--", "predict": ":"}
    for ax, group in zip(axes[:4], SIGNAL_AXES, strict=True):
        for s in group:
            label, scale = UNITS.get(s, ("p [bar abs]", 1.0 / PA_PER_BAR))
            (line,) = ax.plot(t, measured[s] * scale, lw=0.7, label=f"{s} measured")
            for name, sim in sims.items():
                ax.plot(
                    sim["t"],
                    sim[s] * scale,
                    lw=0.7,
                    ls=styles.get(name, "-."),
                    color=line.get_color(),
                    label=f"{s} {name}",
                )
            ax.set_ylabel(label)
        ax.legend(ncol=3, loc="best")
    ax = axes[4]
    for name, sim in sims.items():
        for s in ("p_a", "p_b", "p_t"):
            y = np.interp(t, sim["t"], sim[s]) - measured[s].to_numpy()
            ax.plot(t, y / PA_PER_BAR, lw=0.6, label=f"{s} {name} - measured")
    ax.set_ylabel("residual [bar]")
    ax.set_xlabel("t [s]")
    ax.legend(ncol=3, loc="best")
    if title:
        axes[0].set_title(title)
    return axes


def save_overlays(
    runs, params, folder, modes, solver=None, controller=None, supply="measured"
) -> list[Path]:
    """Simulate and plot each run (``<folder>/<run_id>.png`` and ``.svg``); returns the files."""
    from pipeline.plotting import new_figure, save_figure
    from pipeline.validate.core import simulate_run

    written = []
    for run in runs:
        sims = {m: simulate_run(run, params, m, solver, controller, supply) for m in modes}
        fig, axes = new_figure(5, 1, width=9.0, height=11.0, sharex=True)
        plot_overlay(run.data, sims, axes, title=run.meta.run_id)
        # run ids hold dots (ps5_pb0.5_vt2): give save_figure a suffix to replace
        written += save_figure(fig, Path(folder) / f"{run.meta.run_id}.overlay")
    return written
