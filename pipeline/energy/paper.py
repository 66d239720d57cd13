"""The paper's campaign results (Yu et al. 2021, abstract, Sections 4-5) next to ours.

``PAPER`` holds the published numbers with where they are printed;
:func:`paper_tables` puts our values from ``energy_runs.csv`` and
``energy_cycles.csv`` beside them and says where and by how much they differ.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from pipeline.formatting import fmt_num

#: tolerance for "agrees": half a unit of the paper's last printed digit, plus
#: twice our standard uncertainty
TIME_ROUNDING_S = 0.05  # printed to 0.1 s
PRESSURE_ROUNDING_BAR = 0.005  # printed to 0.01 bar
EFFICIENCY_ROUNDING = 0.0005  # printed to 0.1 %
#: standard uncertainty of a time read on the 1 kHz clock [s]
TIME_U_S = 0.001
#: standard uncertainty of a tank pressure at a cycle's end: the sensor's 0.01 MPa [bar]
PRESSURE_U_BAR = 0.1

_T3_SUPPLY = "Abstract; Sec. 5.1 (Fig. 10); Conclusion 5"
_T3_CRIT = "Abstract; Sec. 5.2 (Fig. 12); Conclusion 4"
_CYC = "Abstract; Sec. 5.3 (Fig. 13); Conclusion 6"

#: (group, condition, key of the run, paper value, unit, where printed)
PAPER = (
    ("t_3cycles vs supply pressure", "p_s 5 bar, p_b 1.0 bar, V_t 4 L", (5, 1.0, 4), 5.2, "s", _T3_SUPPLY),
    ("t_3cycles vs supply pressure", "p_s 6 bar, p_b 1.0 bar, V_t 4 L", (6, 1.0, 4), 5.3, "s", _T3_SUPPLY),
    ("t_3cycles vs supply pressure", "p_s 7 bar, p_b 1.0 bar, V_t 4 L", (7, 1.0, 4), 5.9, "s", _T3_SUPPLY),
    ("t_3cycles vs critical pressure", "p_s 6 bar, p_b 0 bar, V_t 4 L", (6, 0.0, 4), 4.9, "s", _T3_CRIT),
    ("t_3cycles vs critical pressure", "p_s 6 bar, p_b 0.5 bar, V_t 4 L", (6, 0.5, 4), 5.1, "s", _T3_CRIT),
    ("t_3cycles vs critical pressure", "p_s 6 bar, p_b 1.0 bar, V_t 4 L", (6, 1.0, 4), 5.2, "s", _T3_CRIT),
    ("t_3cycles vs critical pressure", "p_s 6 bar, p_b 1.5 bar, V_t 4 L", (6, 1.5, 4), 5.3, "s", _T3_CRIT),
    ("cycles vs tank volume", "p_s 6 bar, p_b 1.0 bar, V_t 2 L", (6, 1.0, 2), 3, "cycles", _CYC),
    ("cycles vs tank volume", "p_s 6 bar, p_b 1.0 bar, V_t 3 L", (6, 1.0, 3), 4, "cycles", _CYC),
    ("cycles vs tank volume", "p_s 6 bar, p_b 1.0 bar, V_t 4 L", (6, 1.0, 4), 5, "cycles", _CYC),
    ("cycles vs tank volume", "p_s 6 bar, p_b 1.0 bar, V_t 5 L", (6, 1.0, 5), 6, "cycles", _CYC),
    ("tank pressure after 5 cycles", "p_s 6 bar, p_b 1.5 bar, V_t 4 L", (6, 1.5, 4), 4.36, "bar (gauge)", "Sec. 4 (Fig. 6)"),
)  # fmt: skip
#: the efficiency range: "about 23-28.7 %" (Sec. 5.1, Fig. 11b); "exceeded 23 %" (abstract)
PAPER_EFFICIENCY = (0.23, 0.287)
PAPER_EFFICIENCY_WHERE = "Abstract; Sec. 5.1 (Fig. 11b); Conclusion 3"
#: Fig. 11 trends (Sec. 5.1), on the 4 L series: (quantity, versus, paper's word)
PAPER_TRENDS = (
    ("E_rec_J", "supply_pressure_bar", "increases"),
    ("E_rec_J", "critical_pressure_bar", "decreases"),
    ("efficiency", "supply_pressure_bar", "decreases"),
    ("efficiency", "critical_pressure_bar", "decreases"),
)
#: tank volume of the Fig. 11 series (Sec. 5.1 holds V_t at 4 L)
FIG11_TANK_L = 4.0

COLUMNS = (
    "group",
    "condition",
    "paper",
    "ours",
    "ours_u",
    "unit",
    "difference",
    "relative_difference",
    "agrees",
    "where_ours_differ",
    "run_id",
    "paper_source",
    "paper_statement",
)


def _find(runs: pd.DataFrame, key) -> pd.Series | None:
    ps, pb, vt = key
    sel = runs[
        np.isclose(runs["supply_pressure_bar"].astype(float), ps)
        & np.isclose(runs["critical_pressure_bar"].astype(float), pb)
        & np.isclose(runs["tank_volume_l"].astype(float), vt)
        & runs["recovery"].astype(str).str.lower().eq("true")
    ]
    return None if sel.empty else sel.iloc[0]


def _compare(paper, ours, u, unit, rounding) -> tuple[float, float, object, str]:
    if ours is None or not math.isfinite(ours):
        return np.nan, np.nan, "", "no value of ours"
    diff = ours - paper
    rel = diff / paper if paper else np.nan
    tol = rounding + 2.0 * (u if math.isfinite(u) else 0.0)
    agrees = abs(diff) <= tol + 1e-12
    word = "higher" if diff > 0 else "lower"
    unit = unit.split(" ")[0]  # "bar (gauge)" -> "bar"
    if unit == "-":  # efficiencies: in percentage points
        size, tol_txt = f"{100 * abs(diff):.1f} percentage points", f"{100 * tol:.1f} pp"
    else:
        size, tol_txt = f"{abs(diff):.3g} {unit}", f"{tol:.3g} {unit}"
    if diff == 0:
        text = "same"
    elif agrees:
        text = f"agrees (ours {size} {word}, within {tol_txt})"
    else:
        text = f"ours {size} {word} ({rel:+.1%})"
    return diff, rel, bool(agrees), text


def paper_tables(runs: pd.DataFrame, cycles: pd.DataFrame) -> pd.DataFrame:
    """The paper's Section 4-5 numbers beside ours.

    Parameters
    ----------
    runs : DataFrame
        ``energy_runs.csv``.
    cycles : DataFrame
        ``energy_cycles.csv``.

    Returns
    -------
    DataFrame
        :data:`COLUMNS`; ``difference`` = ours - paper, ``agrees`` within the
        paper's rounding plus twice our uncertainty, ``where_ours_differ`` in words.
    """
    rows = []
    for group, cond, key, paper, unit, where in PAPER:
        run = _find(runs, key)
        note = ""
        ours = u = np.nan
        rid = "" if run is None else run["run_id"]
        if group.startswith("t_3cycles"):
            rounding = TIME_ROUNDING_S
            if run is not None:
                ours, u = float(run["t_3cycles_s"]), TIME_U_S
            if key == (6, 1.0, 4):
                note = (
                    "; the paper prints 5.3 s (Sec. 5.1) and 5.2 s (Sec. 5.2) for this same setting"
                )
        elif group.startswith("cycles"):
            rounding = 0.0
            if run is not None:
                ours, u = float(run["setting_cycle"]), 0.0
                note = (
                    f"; ours = cycle in which the tank reached its setting; "
                    f"{int(run['cycles_to_setting'])} retraction(s) exhausted into the tank, "
                    f"{int(run['n_cycles'])} cycles run"
                )
        else:
            rounding = PRESSURE_ROUNDING_BAR
            if run is not None:
                c5 = cycles[(cycles["run_id"] == rid) & (cycles["cycle"] == 5)]
                if not c5.empty:
                    ours, u = float(c5["p_t_end_bar"].iloc[0]), PRESSURE_U_BAR
        if run is None:
            note = "; the campaign has no run at this setting" + (
                " (its critical pressures are 0.5-1.5 bar, as the paper's own Sec. 4 test matrix)"
                if key[1] == 0.0
                else ""
            )
        diff, rel, agrees, text = _compare(paper, ours, u, unit, rounding)
        rows.append(
            dict(
                group=group, condition=cond, paper=paper, ours=ours, ours_u=u, unit=unit,
                difference=diff, relative_difference=rel, agrees=agrees,
                where_ours_differ=text + note, run_id=rid, paper_source=where,
            )
        )  # fmt: skip
    rows.extend(_efficiency_rows(runs))
    rows.extend(_trend_rows(runs))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _efficiency_rows(runs: pd.DataFrame) -> list[dict]:
    rec = runs[runs["recovery"].astype(str).str.lower().eq("true")]
    fig11 = rec[np.isclose(rec["tank_volume_l"].astype(float), FIG11_TANK_L)]
    subsets = (
        (rec, f"the {len(rec)} recovery runs"),
        (fig11, f"the Fig. 11 series ({FIG11_TANK_L:g} L, {len(fig11)} runs)"),
    )
    rows = []
    for col, label in (
        ("efficiency", "E_rec / E_W"),
        ("efficiency_stored", "E_stored / E_W"),
        ("efficiency_eq12", "Eq. 12 as printed / E_W"),
    ):
        if col not in runs.columns:
            continue  # an energy table without this variant
        for subset, over in subsets:
            vals = subset[[col, f"{col}_u", "run_id"]].dropna(subset=[col])
            for end, paper in zip(("min", "max"), PAPER_EFFICIENCY, strict=True):
                ours, u, rid = np.nan, np.nan, ""
                if not vals.empty:
                    i = vals[col].idxmin() if end == "min" else vals[col].idxmax()
                    ours, u = float(vals.at[i, col]), float(vals.at[i, f"{col}_u"])
                    rid = vals.at[i, "run_id"]
                diff, rel, agrees, text = _compare(paper, ours, u, "-", EFFICIENCY_ROUNDING)
                rows.append(
                    dict(
                        group=f"efficiency range ({label})", condition=f"{end} over {over}",
                        paper=paper, ours=ours, ours_u=u, unit="-", difference=diff,
                        relative_difference=rel, agrees=agrees, where_ours_differ=text,
                        run_id=rid, paper_source=PAPER_EFFICIENCY_WHERE,
                    )
                )  # fmt: skip
    return rows


def trend_word(x, y) -> str:
    """'increases', 'decreases' or 'not monotonic' for ``y`` along increasing ``x``."""
    order = np.argsort(np.asarray(x, dtype=float))
    d = np.diff(np.asarray(y, dtype=float)[order])
    if d.size == 0 or not np.isfinite(d).all():
        return "undetermined"
    if (d > 0).all():
        return "increases"
    if (d < 0).all():
        return "decreases"
    return "not monotonic"


def _trend_rows(runs: pd.DataFrame) -> list[dict]:
    rec = runs[
        runs["recovery"].astype(str).str.lower().eq("true")
        & np.isclose(runs["tank_volume_l"].astype(float), FIG11_TANK_L)
    ]
    rows = []
    for qty, along, word in PAPER_TRENDS:
        other = "critical_pressure_bar" if along == "supply_pressure_bar" else "supply_pressure_bar"
        found = []
        for level, grp in rec.groupby(other):
            if grp[along].nunique() < 2:
                continue  # a single point has no trend
            found.append(
                f"{trend_word(grp[along], grp[qty])} at {other.split('_')[0]} {level:g} bar"
            )
        n_same = sum(f.startswith(word) for f in found)
        rows.append(
            dict(
                group="Fig. 11 trend", condition=f"{qty} vs {along}, V_t {FIG11_TANK_L:g} L",
                paper=np.nan, ours=np.nan, ours_u=np.nan, unit="", difference=np.nan,
                relative_difference=np.nan, agrees=bool(found) and n_same == len(found),
                where_ours_differ=f"same trend in {n_same} of {len(found)} series: "
                + "; ".join(found),
                paper_statement=word,
                run_id="", paper_source="Sec. 5.1 (Fig. 11)",
            )
        )  # fmt: skip
    return rows


def to_markdown(table: pd.DataFrame) -> str:
    """The comparison as a Markdown document (efficiencies in percent)."""
    lines = [
        "# The paper's campaign results next to ours",
        "",
        "Yu et al. 2021, abstract and Sections 4-5, beside `eer energy` on this campaign.",
        "`ours_u` is our standard uncertainty; *agrees* means |ours - paper| is within "
        "half the paper's last printed digit plus 2 `ours_u`. Definitions: docs/energy.md.",
        "",
        "| group | condition | paper | ours | ours u | unit | agrees | where ours differ |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples(index=False):
        pct = r.unit == "-"
        lines.append(
            "| "
            + " | ".join(
                [
                    r.group,
                    r.condition,
                    r.paper_statement if isinstance(r.paper_statement, str) else _fmt(r.paper, pct),
                    _fmt(r.ours, pct),
                    _fmt(r.ours_u, pct),
                    "%" if pct else r.unit,
                    {True: "yes", False: "no"}.get(r.agrees, ""),
                    str(r.where_ours_differ).replace("|", "/"),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


def _fmt(v, pct: bool) -> str:
    if isinstance(v, str):
        return v
    return fmt_num(v, ".1f", 100.0, missing="") if pct else fmt_num(v, ".4g", missing="")
