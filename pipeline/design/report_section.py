"""What ``eer report`` shows of a design: the stored Pareto figure, the pick, the front.

Reads only what ``eer design`` stored in its folder (design.csv, recommendation.json,
design.json, pareto.png), never simulates (habit 8). The report turns the plain
structure returned here into its own tables; nothing here depends on the report's
internals.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pandas as pd

from pipeline.design.campaign import FACTORS
from pipeline.formatting import MISSING, fmt_num, is_missing

#: columns of the report's front table: (header, design.csv column, format, scale)
FRONT_COLUMNS = (
    ("p_s [bar]", "supply_pressure_bar", "g", 1.0),
    ("p_b [bar]", "critical_pressure_bar", "g", 1.0),
    ("V_t [L]", "tank_volume_l", "g", 1.0),
    ("η [%]", "efficiency", ".1f", 100.0),
    ("t 3 cycles [s]", "t_3cycles_s", ".3f", 1.0),
    ("setting cycle", "setting_cycle", ".0f", 1.0),
    ("air/cycle [NL]", "air_nl_per_cycle", ".2f", 1.0),
    ("E_rec [J]", "E_rec_J", ".0f", 1.0),
)


def _cell(row, col: str, fmt: str, scale: float) -> str:
    """``value [lo, hi]`` where the design has a band, else the value (:data:`MISSING`
    when there is none)."""
    v = row.get(col)
    if is_missing(v):
        return MISSING
    out = fmt_num(v, fmt, scale)
    lo, hi = row.get(f"{col}_lo"), row.get(f"{col}_hi")
    if not is_missing(lo) and not is_missing(hi) and lo != hi:
        out += f" [{fmt_num(lo, fmt, scale)}, {fmt_num(hi, fmt, scale)}]"
    return out


def design_section(design_dir: str | Path | None) -> dict | None:
    """The report's design section, or None when no design was run there.

    Parameters
    ----------
    design_dir : str or Path or None
        Output folder of ``eer design``.

    Returns
    -------
    dict or None
        ``figure`` (``uri``: pareto.png as a data URI, ``caption``),
        ``recommendation`` (the recommendation.json document), ``summary`` (one
        sentence), ``front`` (``columns``: header strings, ``rows``: formatted
        cells, ``row_classes``: ``"recommended"`` on the pick), ``notes``.
    """
    if design_dir is None:
        return None
    folder = Path(design_dir)
    if not (folder / "design.csv").is_file():
        return None
    notes: list[str] = []
    frame = pd.read_csv(folder / "design.csv")
    rec, info = {}, {}
    for name, target in (("recommendation.json", rec), ("design.json", info)):
        try:
            target.update(json.loads((folder / name).read_text("utf-8")))
        except (OSError, json.JSONDecodeError) as exc:
            notes.append(f"{folder / name}: not readable ({exc})")
    figure = None
    png = folder / "pareto.png"
    if png.is_file():
        figure = {
            "uri": "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii"),
            "caption": (
                "Predicted efficiency against the time of three cycles at every design point "
                "(colour: tank volume), 95 % bars from "
                f"{info.get('samples', '?')} parameter sets drawn from the fit's uncertainty; "
                "red: the Pareto front; ring: the recommended point. Interactive version: "
                f"{folder / 'design.html'}."
            ),
        }
    else:
        notes.append(f"{png}: missing (run `eer design` again)")
    ok = frame[frame["status"] == "ok"]
    failed = len(frame) - len(ok)
    varied = [f for f in FACTORS if frame[f].nunique() > 1]
    summary = (
        f"{len(frame)} operating points predicted with {info.get('params', 'the fitted set')} "
        f"({info.get('search', 'grid')}; varied: {', '.join(varied) or 'none'})"
        + (f", {failed} could not be simulated" if failed else "")
        + (
            f", {int(frame['extrapolated'].sum())} outside the fitted ranges"
            if "extrapolated" in frame and frame["extrapolated"].any()
            else ""
        )
        + "."
    )
    front = (
        ok[ok["pareto"].astype(bool)].sort_values("t_3cycles_s") if "pareto" in ok else ok.iloc[:0]
    )
    columns = ["point", *(h for h, *_ in FRONT_COLUMNS)]
    rows, classes = [], []
    for r in front.to_dict("records"):
        rows.append([str(r["point_id"]), *(_cell(r, c, f, k) for _, c, f, k in FRONT_COLUMNS)])
        classes.append("recommended" if r["point_id"] == rec.get("point_id") else "")
    return {
        "figure": figure,
        "recommendation": rec,
        "summary": summary,
        "front": {"columns": columns, "rows": rows, "row_classes": classes},
        "notes": notes,
    }
