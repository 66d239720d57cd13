"""Shared figure helpers: one style, deterministic bytes, atomic saves.

matplotlib is imported here, never by the physics modules. Figures written
twice from the same inputs give the same bytes (fixed SVG hash salt, no date
or software stamp), so DVC sees no change where there is none.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from pipeline.atomic import atomic_path

STYLE = {
    "svg.hashsalt": "eer-pipeline",
    "svg.fonttype": "path",
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "savefig.bbox": "tight",
}
matplotlib.rcParams.update(STYLE)

_METADATA = {
    "svg": {"Date": None, "Creator": None},
    "png": {"Software": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None},
}


def new_figure(
    nrows: int = 1, ncols: int = 1, *, width: float = 6.5, height: float = 3.2, **kwargs
):
    """Return ``(fig, axes)`` with the project's style (size in inches)."""
    return plt.subplots(nrows, ncols, figsize=(width, height), **kwargs)


def save_figure(fig, stem: str | Path, formats: tuple[str, ...] = ("svg", "png")) -> list[Path]:
    """Save ``fig`` as ``stem.<fmt>`` for each format, atomically and deterministically.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; it is closed afterwards.
    stem : str or Path
        Path without extension.
    formats : tuple of str
        Any of ``svg``, ``png``, ``pdf``.

    Returns
    -------
    list of Path
        The files written.
    """
    stem = Path(stem)
    written = []
    try:
        for fmt in formats:
            path = stem.with_suffix(f".{fmt}")
            with atomic_path(path) as tmp:
                fig.savefig(tmp, format=fmt, metadata=_METADATA.get(fmt))
            written.append(path)
    finally:
        plt.close(fig)
    return written


def figure_bytes(fig, formats: tuple[str, ...] = ("svg", "png")) -> dict[str, bytes]:
    """``fig`` rendered to bytes per format, deterministically (as :func:`save_figure`).

    For outputs written together later (all atomically, after every step succeeded).
    The figure is closed afterwards.
    """
    import io

    out = {}
    try:
        for fmt in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, metadata=_METADATA.get(fmt))
            out[fmt] = buf.getvalue()
    finally:
        plt.close(fig)
    return out
