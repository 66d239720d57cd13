"""The calibration's friction figure: the measured friction map beside the fitted curve.

It reads stored results only (``friction_map.csv`` and params.json's
``friction_curve``, both written by ``eer fit``), so the report draws it without the
calibration or the model; it takes ``ax=None`` and returns the axes. matplotlib is
imported here (through :mod:`pipeline.plotting`), never by the physics.
"""

from __future__ import annotations

import numpy as np

#: Legend text of each pressure correction of the map.
_GAINS_TEXT = {"raw": "raw readings", "end-stop": "end-stop gains", "fit": "fitted gains"}
#: Marker and colour per stroke direction.
_DIRECTION_STYLE = {
    "extend": {"marker": "o", "color": "tab:blue"},
    "retract": {"marker": "s", "color": "tab:orange"},
}


def plot_friction_map(
    fmap, curve=None, gains: str = "end-stop", ax=None, title: str = "", holds=None, f_s=None
):
    """The measured friction map of one pressure correction beside a fitted curve.

    Parameters
    ----------
    fmap : DataFrame
        ``friction_map.csv`` (:data:`pipeline.identify.friction_map.MAP_COLUMNS`).
    curve : list of dict or None
        params.json's ``friction_curve`` rows (``v_m_s``, ``force_n``, ``lo_n``,
        ``hi_n``); None draws the map alone.
    gains : str
        Which map to draw (``raw``, ``end-stop``, ``fit``).
    ax : matplotlib Axes or None
        Where to draw; None makes a new figure.
    title : str
    holds : list of dict or None
        force_checks.json's ``stall_holds[gains]["holds"]`` rows (``held_n``, ``sys_n``
        [N]): drawn at u = 0 as the forces the seals held standing still, with
        +- 1.96 ``sys_n``.
    f_s : tuple or None
        The fitted break-away force and its 95 % interval ``(value, lo, hi)`` [N],
        drawn at u = 0 beside the holds.

    Returns
    -------
    matplotlib Axes
        Median per bin (markers at the bins' median speed), the 16-84 % spread as
        error bars, the systematic band (+- sys_n) as a light box per bin; the fitted
        curve as a line with its 95 % band shaded.
    """
    from pipeline.plotting import new_figure

    if ax is None:
        _fig, ax = new_figure(width=6.0, height=4.0)
    part = fmap[fmap["gains"] == gains]
    for direction, style in _DIRECTION_STYLE.items():
        d = part[part["direction"] == direction]
        if d.empty:
            continue
        v = d["v_median_m_s"].to_numpy()
        f = d["force_n"].to_numpy()
        err = np.vstack([f - d["p16_n"].to_numpy(), d["p84_n"].to_numpy() - f])
        ax.errorbar(
            v,
            f,
            yerr=err,
            linestyle="none",
            capsize=2,
            label=f"measured, {direction} ({_GAINS_TEXT.get(gains, gains)})",
            **style,
        )
        for lo, hi, fv, s in zip(d["v_lo_m_s"], d["v_hi_m_s"], f, d["sys_n"], strict=True):
            ax.fill_between(
                [lo, hi], [fv - s] * 2, [fv + s] * 2, color=style["color"], alpha=0.12, lw=0
            )
    if curve:
        v = np.array([r["v_m_s"] for r in curve])
        f = np.array([r["force_n"] for r in curve])
        ax.plot(v, f, color="black", lw=1.5, label="fitted friction_curve")
        lo = np.array([np.nan if r["lo_n"] is None else r["lo_n"] for r in curve])
        hi = np.array([np.nan if r["hi_n"] is None else r["hi_n"] for r in curve])
        if np.isfinite(lo).any():
            ax.fill_between(v, lo, hi, color="black", alpha=0.15, lw=0, label="95 % band")
    if holds:
        held = np.array([h["held_n"] for h in holds], dtype=float)
        err = 1.959963984540054 * np.array([h["sys_n"] for h in holds], dtype=float)
        ax.errorbar(
            np.zeros(held.size), held, yerr=err, linestyle="none", marker="v",
            color="tab:red", capsize=2,
            label=f"held standing still ({held.size} stall holds), +- 95 %",
        )
    if f_s is not None:
        v, lo, hi = (float(x) for x in f_s)
        ax.errorbar(
            [0.008], [v], yerr=[[v - lo], [hi - v]], linestyle="none", marker="D",
            color="black", capsize=3, label="fitted break-away force f_s, 95 %",
        )
    ax.set_xlabel("piston speed |u| [m/s]")
    ax.set_ylabel("friction force |F_f| [N]")
    at_rest = bool(holds) or f_s is not None
    ax.set_xlim(left=-0.015 if at_rest else 0.0)  # room for the forces at u = 0
    if title:
        ax.set_title(title)
    ax.legend(loc="upper right" if at_rest else "best", fontsize="small", framealpha=0.8)
    return ax
