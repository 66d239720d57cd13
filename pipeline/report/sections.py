"""Build the template's context, section by section, from the stored results.

Each ``*_section`` function takes the :class:`~pipeline.report.inputs.ReportInputs`
(plus what earlier sections found) and returns a plain dict for the Jinja2
template: tables of formatted cells, figures as data URIs and notes. A missing
input gives a note in its section, never an exception.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.fit_record import fit_record
from pipeline.report import figures as fg
from pipeline.report import interactive as ia
from pipeline.report.campaign import (
    anchor,
    date_range,
    factorial_grid,
    factorial_runs,
    is_missing,
    levels_text,
    params_runs,
    splits,
    truthy,
)
from pipeline.report.inputs import ReportInputs
from pipeline.report.tables import MISSING, Table, frame_table, is_number, num, num_u, text
from pipeline.schema import CAMPAIGN_FACTORS as FACTORS
from pipeline.schema import FIT_STATUS_NFEV, METRIC_SIGNALS, MODES, RUN_OK

# --------------------------------------------------------------------------- summary


def failed_runs(inputs: ReportInputs) -> Table:
    """Runs that failed to read, in the energy step, to fit or to validate, with the reason."""
    table = Table(["run", "step", "reason"])
    if inputs.runs is not None:
        for row in inputs.runs.to_dict("records"):
            status = str(row.get("status", RUN_OK) or RUN_OK).strip().lower()
            error = row.get("error")
            if status not in (RUN_OK, "nan", "") or (isinstance(error, str) and error.strip()):
                table.add(
                    [row["run_id"], "ingest", text(error) if not is_missing(error) else status],
                    "failed",
                )
    listed = {row[0] for row in table.rows}
    if inputs.energy_runs is not None and "status" in inputs.energy_runs:
        for row in inputs.energy_runs.to_dict("records"):
            status = str(row.get("status") or RUN_OK).strip().lower()
            if status not in (RUN_OK, "nan", "") and row["run_id"] not in listed:
                table.add([row["run_id"], "energy", text(row.get("message") or status)], "failed")
    record = fit_record(inputs.params) if inputs.params is not None else None
    for item in record.failed_runs if record is not None else ():
        table.add([item.run_id, "fit", item.reason or MISSING], "failed")
    fit = record.stats if record is not None else {}
    # a fit stopped at its evaluation budget wrote its best point, which the other steps
    # used: the summary says so (not converged), it is not a failed step
    if fit and not truthy(fit.get("success", True)) and not record.stopped_at_nfev:
        table.add(["(all)", "fit", str(fit.get("message", "fit did not succeed"))], "failed")
    if inputs.metrics is not None:
        for row in inputs.metrics.to_dict("records"):
            status = str(row.get("status") or RUN_OK).strip().lower()
            error = row.get("error")
            error = error.strip() if isinstance(error, str) else ""
            if status not in (RUN_OK, "nan", "") or error:
                step = f"validate ({row.get('mode', '?')})"
                table.add([row["run_id"], step, error or status], "failed")
    return table


def nrmse_summary(metrics: pd.DataFrame | None) -> Table | None:
    """Median and mean NRMSE [%] per signal, mode and split; timing and cycle counts."""
    if metrics is None:
        return None
    cols = [c for c in (f"nrmse_{s}" for s in METRIC_SIGNALS) if c in metrics]
    cyc = [c for c in (f"nrmse_cyc_{s}" for s in METRIC_SIGNALS) if c in metrics]
    table = Table(
        [
            "mode",
            "split",
            "runs",
            "statistic",
            *[c.replace("nrmse_", "") for c in cols],
            *[c.replace("nrmse_cyc_", "cyc ") for c in cyc],
            "|t3 err| [%]",
            "cycles right",
        ]
    )
    m = metrics.copy()
    if "split" not in m:
        m["split"] = "all"
    order = {mode: i for i, mode in enumerate(MODES)}
    groups = sorted(m.groupby(["mode", "split"]), key=lambda kv: (order.get(kv[0][0], 9), kv[0]))
    for (mode, split), g in groups:
        t3 = g["t_3cycles_err_pct"].abs() if "t_3cycles_err_pct" in g else None
        right = MISSING
        if {"cycles_to_setting_sim", "cycles_to_setting_exp"} <= set(g.columns):
            ok = g[["cycles_to_setting_sim", "cycles_to_setting_exp"]].dropna()
            right = f"{int((ok.iloc[:, 0] == ok.iloc[:, 1]).sum())} of {len(ok)}"
        for stat in ("median", "mean"):
            agg = getattr(g[cols + cyc], stat)() if cols + cyc else pd.Series(dtype=float)
            table.add(
                [
                    mode,
                    split,
                    str(len(g)),
                    stat,
                    *[num(agg[c], ".2f", 100.0) for c in cols + cyc],
                    num(getattr(t3, stat)(), ".2f") if t3 is not None else MISSING,
                    right if stat == "median" else "",
                ]
            )
    return table


def summary_section(inputs: ReportInputs, metas: dict, op: pd.DataFrame, version: str) -> dict:
    """Campaign, rig, software, dates, what was fitted on what, headline numbers."""
    from pipeline import __version__

    dates, last = date_range(metas)
    sources = []
    if inputs.runs is not None and "source" in inputs.runs:
        sources = [str(s) for s in inputs.runs["source"].dropna()]
    folders = sorted({Path(s).parent.name or "." for s in sources})
    rigs = sorted({str(m.get("rig")) for m in metas.values() if m.get("rig")})
    params = inputs.params or {}
    campaign = ", ".join(folders) or inputs.runs_dir.name
    n_failed = sum(1 for c in failed_runs(inputs).rows if c[1] == "ingest")
    items = [
        (
            "Campaign",
            f"{campaign}: {len(op)} runs"
            + (f" ({n_failed} failed to read)" if n_failed else "")
            + ", supply "
            f"{levels_text(op['supply_pressure_bar'])} bar × critical "
            f"{levels_text(op['critical_pressure_bar'])} bar × tank "
            f"{levels_text(op['tank_volume_l'])} L, load {levels_text(op['load_mass_kg'])} kg",
        ),
        ("Rig", ", ".join(rigs) or MISSING),
        ("Recorded", dates),
        (
            "Software",
            f"eer-pipeline {version or __version__}"
            + (
                f" (fit with {params['software_version']})"
                if params.get("software_version")
                else ""
            ),
        ),
    ]
    fit_runs, holdout_runs = params_runs(inputs.params)
    split = splits(inputs)
    n_fit = len(fit_runs) or sum(1 for s in split.values() if s == "fit")
    n_hold = len(holdout_runs) or sum(1 for s in split.values() if s == "holdout")
    free = fitted_parameter_names(params)
    if inputs.params is not None and free:
        items.append(
            (
                "Fitted",
                f"{len(free)} parameters ({', '.join(free)}) "
                f"on {n_fit} runs; {n_hold} runs held out for validation",
            )
        )
    elif inputs.params is not None:
        items.append(
            (
                "Fitted",
                f"nothing: {inputs.params_path.name} is the fixed set "
                f"'{params.get('name', '?')}' (no free parameter)",
            )
        )
    else:
        items.append(("Fitted", "no fit available"))
    headline = []
    er = inputs.energy_runs
    if er is not None and len(er):
        rec = er[er["run_id"].isin(op.loc[op["recovery"], "run_id"])] if len(op) else er
        eff = rec["efficiency"].dropna()
        if len(eff):
            headline.append(
                (
                    "Efficiency (recovery runs)",
                    f"{eff.min() * 100:.1f} % to {eff.max() * 100:.1f} % over "
                    f"{len(eff)} runs (paper: 23 % to 28.7 %)",
                )
            )
    fit = params.get("fit") or {}
    if fit:
        parts = [
            f"{k} {num(fit[k], '.4g')}"
            for k in ("redchi", "chisqr", "aic", "bic", "nfev")
            if k in fit
        ]
        if truthy(fit.get("success")):
            parts.append("success")
        elif fit.get("status") == FIT_STATUS_NFEV:
            parts.append(
                "NOT converged: stopped at the evaluation limit, its best point is the fitted "
                f"set (usable; {fit.get('message', '')})"
            )
        else:
            parts.append(f"NOT successful: {fit.get('message', '')}")
        if fit.get("status") not in (None, "success"):
            parts.append(f"status {fit['status']}")
        headline.append(("Fit quality", ", ".join(parts)))
    return {
        "items": items,
        "headline": headline,
        "nrmse": nrmse_summary(inputs.metrics),
        "failed": failed_runs(inputs),
        "report_date": last,
        "campaign": campaign,
        "rigs": ", ".join(rigs) or MISSING,
        "dates": dates,
        "notes": inputs.notes["summary"],
    }


# --------------------------------------------------------------------------- parameters


def fitted_parameter_names(params: dict) -> list[str]:
    """Names of the fitted parameters: the fit's ``free`` list (then the supply stage's),
    else every parameter marked vary with a stderr."""
    fit = params.get("fit") or {}
    listed = fit.get("free")
    if isinstance(listed, list) and listed:
        supply = (fit.get("supply_stage") or {}).get("free") or []
        return [str(n) for n in listed] + [str(n) for n in supply if n not in listed]
    return [
        k
        for k, v in (params.get("parameters") or {}).items()
        if isinstance(v, dict) and v.get("vary", True) and v.get("stderr") is not None
    ]


def correlation_matrix(params: dict) -> tuple[list[str], np.ndarray] | None:
    """Names and correlation matrix from ``params.json`` (several layouts accepted)."""
    corr = params.get("correlation")
    if not corr:
        return None
    if isinstance(corr, dict) and "names" in corr and "matrix" in corr:
        names = [str(n) for n in corr["names"]]
        m = np.array(
            [[np.nan if v is None else v for v in row] for row in corr["matrix"]], dtype=float
        )
        return names, m
    if isinstance(corr, dict):
        names = list(corr)
        for row in corr.values():
            if isinstance(row, dict):
                names += [k for k in row if k not in names]
        m = np.full((len(names), len(names)), np.nan)
        for i, a in enumerate(names):
            m[i, i] = 1.0
            for b, v in (corr.get(a) or {}).items():
                if is_number(v):
                    j = names.index(b)
                    m[i, j] = m[j, i] = float(v)
        return names, m
    return None


def _flag_entries(params: dict) -> list[str]:
    """Human-readable identifiability flags from ``params.json``."""
    flags = params.get("flags")
    out = []
    if isinstance(flags, dict):
        for key, val in flags.items():
            if isinstance(val, list | tuple):
                for v in val:
                    out.append(f"{key}: {_flag_text(v)}")
            elif val not in (None, False, ""):
                out.append(f"{key}: {_flag_text(val)}")
    elif isinstance(flags, list):
        out = [_flag_text(v) for v in flags]
    return out


def _flag_text(v) -> str:
    if isinstance(v, dict) and "parameter" in v and "reason" in v:
        reason = str(v["reason"])
        detail = {
            "correlation": f"correlated {num(v.get('corr'), '+.3f')} with {v.get('with', '?')}",
            "rel_stderr": f"relative standard error {num(v.get('rel_stderr'), '.0%')}",
            "at_bound": "at a bound",
            "stderr_undefined": "standard error undefined",
        }.get(reason, reason.replace("_", " "))
        return f"{v['parameter']}: {detail}"
    if isinstance(v, dict):
        return ", ".join(
            f"{k} {text(x) if not isinstance(x, list) else ' / '.join(map(str, x))}"
            for k, x in v.items()
        )
    if isinstance(v, list | tuple):
        return " / ".join(map(str, v))
    return str(v)


def parameters_section(inputs: ReportInputs) -> dict:
    """Fitted values, standard errors, units, bound hits, flags, correlation heat map."""
    params = inputs.params
    if params is None:
        return {"notes": inputs.notes["parameters"]}
    flags = _flag_entries(params)
    # the trust stage's verdict where params.json has one, so that this table and the
    # trust section's agree; the flags' words otherwise (older files)
    flagged = {
        name
        for name, p in params["parameters"].items()
        if isinstance(p, dict) and (
            p.get("identified") is False if "identified" in p
            else any(re.search(rf"\b{re.escape(name)}\b", f) for f in flags)
        )
    }

    free_names = fitted_parameter_names(params)
    table = Table(
        [
            "parameter",
            "value",
            "stderr",
            "rel. stderr",
            "unit",
            "stderr method",
            "bounds",
            "at bound",
            "flag",
        ]
    )
    fixed = Table(["parameter", "value", "unit", "provenance"])
    for name, p in params["parameters"].items():
        if not isinstance(p, dict):
            continue
        value, err = p.get("value"), p.get("stderr")
        if name not in free_names:
            fixed.add(
                [name, num(value, ".4g"), str(p.get("unit") or ""), str(p.get("provenance") or "")]
            )
            continue
        rel = (
            abs(float(err) / float(value))
            if is_number(err) and is_number(value) and float(value) != 0
            else None
        )
        bound = p.get("at_bound")
        hit = bound not in (None, False, "")
        table.add(
            [
                name,
                num(value, ".4g"),
                num(err, ".3g"),
                num(rel, ".2g", 100.0) + (" %" if rel is not None else ""),
                str(p.get("unit") or ""),
                str(p.get("stderr_method") or MISSING),
                f"[{num(p.get('min'), '.3g')}, {num(p.get('max'), '.3g')}]",
                ("yes" if bound is True else str(bound)) if hit else "no",
                "poorly identified" if name in flagged else "",
            ],
            "flagged" if name in flagged else ("bound" if hit else ""),
        )
    fit = params.get("fit") or {}
    stats = Table(["statistic", "value"])
    for k, v in fit.items():
        if not isinstance(v, dict | list):
            stats.add([str(k), text(v)])
    corr = correlation_matrix(params)
    corr_uri = corr_plot = None
    if corr is not None and len(corr[0]) >= 2:
        corr_uri = fg.png_data_uri(fg.plot_correlation(*corr).figure)
        corr_plot = ia.spec_json(ia.page_spec(ia.correlation_figure(*corr)))
    notes = list(inputs.notes["parameters"])
    if corr is None:
        notes.append("params.json has no correlation matrix.")
    if not len(table):
        notes.append(f"{inputs.params_path} has no fitted (free) parameter.")
    return {
        "table": table if len(table) else None,
        "fixed": fixed,
        "stats": stats,
        "flags": flags,
        "corr_uri": corr_uri,
        "corr_plot": corr_plot,
        "name": params.get("name", ""),
        "notes": notes,
    }


# --------------------------------------------------------------------------- energy


def energy_section(inputs: ReportInputs, op: pd.DataFrame) -> dict:
    """Per-run energy table, the paper's tables beside ours, Fig. 11 and Fig. 6 plots."""
    notes = list(inputs.notes["energy"])
    out: dict = {"notes": notes}
    er = inputs.energy_runs
    if er is not None:
        table = Table(
            [
                "run",
                "p_s [bar]",
                "p_b [bar]",
                "V_t [L]",
                "recovery",
                "cycles",
                "t 3 cycles [s]",
                "cycles to setting",
                "p_t end [bar g]",
                "E_rec [J]",
                "E_stored [J]",
                "E_W [J]",
                "η [%]",
            ]
        )
        for r in er.to_dict("records"):
            table.add(
                [
                    r["run_id"],
                    num(r.get("supply_pressure_bar"), "g"),
                    num(r.get("critical_pressure_bar"), "g"),
                    num(r.get("tank_volume_l"), "g"),
                    text(truthy(r.get("recovery", True))),
                    num(r.get("n_cycles"), ".0f"),
                    num(r.get("t_3cycles_s"), ".3f"),
                    num(r.get("cycles_to_setting"), ".0f"),
                    num(r.get("p_t_end_bar"), ".2f"),
                    num_u(r.get("E_rec_J"), r.get("E_rec_J_u"), ".0f"),
                    num_u(r.get("E_stored_J"), r.get("E_stored_J_u"), ".0f"),
                    num_u(r.get("E_W_J"), r.get("E_W_J_u"), ".0f"),
                    num_u(r.get("efficiency"), r.get("efficiency_u"), ".1f", 100.0),
                ]
            )
        out["runs"] = table
    out["figures"] = energy_figures(inputs.energy_dir, notes)
    out["plot"] = _energy_plot(er, op) if er is not None else None
    if er is not None and not out["figures"]:
        uri = _fig11(er, op)
        if uri:
            out["figures"] = [
                {
                    "uri": uri,
                    "caption": FIG11_CAPTION + " Redrawn from "
                    "energy_runs.csv (the energy step stored no figure).",
                    "fig11": True,
                }
            ]
    if inputs.paper_tables is not None:
        out["paper"] = paper_table(inputs.paper_tables)
    if inputs.energy_cycles is not None:
        out["tank"] = _tank_figure(inputs.energy_cycles, op)
    return out


#: Columns of paper_tables.csv the compact comparison needs (else every column is shown).
PAPER_COLUMNS = ("group", "condition", "paper", "ours")


def paper_table(pt: pd.DataFrame) -> Table:
    """The paper's results beside ours: one row per compared quantity."""
    if not set(PAPER_COLUMNS) <= set(pt.columns):
        return frame_table(pt)
    table = Table(
        ["quantity", "condition", "paper", "ours", "unit", "agrees", "remark", "paper's source"]
    )
    for r in pt.to_dict("records"):
        paper, ours, agrees = r.get("paper"), r.get("ours"), r.get("agrees")
        table.add(
            [
                text(r["group"]),
                text(r["condition"]),
                num(paper, ".4g") if is_number(paper) else text(paper),
                num_u(ours, r.get("ours_u"), ".4g") if is_number(ours) else text(ours),
                text(r.get("unit")),
                MISSING if is_missing(agrees) else text(truthy(agrees)),
                text(r.get("where_ours_differ")),
                text(r.get("paper_source")),
            ],
            "differs" if not is_missing(agrees) and not truthy(agrees) else "",
        )
    return table


FIG11_CAPTION = (
    "Recovered energy E_rec and efficiency η = E_rec / E_W vs critical pressure, "
    "one line per supply pressure (the paper's Fig. 11); error bars: standard "
    "uncertainty."
)
#: Captions of the energy step's figures (others get their file name).
ENERGY_CAPTIONS = {
    "fig11_all_volumes": FIG11_CAPTION + " One column per tank volume.",
    "fig11_energy_efficiency": FIG11_CAPTION + " The paper's 4 L tank.",
    "tank_pressure_vs_cycle": "Tank pressure at the end of each cycle: the paper's Fig. 6 "
    "(6 bar, 1.5 bar, 4 L) and Fig. 7 settings.",
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def energy_figures(energy_dir: Path, notes: list[str]) -> list[dict]:
    """The energy step's PNG figures, embedded as data URIs, in file-name order."""
    import base64

    figs = []
    for path in sorted(energy_dir.glob("*.png")):
        data = path.read_bytes()
        if not data.startswith(PNG_MAGIC):
            notes.append(f"{path} is not a PNG image; left out.")
            continue
        figs.append(
            {
                "uri": "data:image/png;base64," + base64.b64encode(data).decode("ascii"),
                "caption": ENERGY_CAPTIONS.get(path.stem, path.name) + f" ({path.name})",
                "fig11": path.stem.startswith("fig11"),
            }
        )
    return figs


def _recovery_runs(er: pd.DataFrame, op: pd.DataFrame) -> pd.DataFrame:
    """``energy_runs.csv`` rows of the recovery runs with their operating point."""
    merged = er.drop(columns=[c for c in (*FACTORS, "recovery") if c in er], errors="ignore")
    merged = merged.merge(op[["run_id", *FACTORS, "recovery"]], on="run_id", how="left")
    merged = merged[merged["recovery"].fillna(False).astype(bool)]
    return merged.dropna(subset=["critical_pressure_bar", "supply_pressure_bar"])


def _energy_plot(er: pd.DataFrame, op: pd.DataFrame) -> str | None:
    """The interactive Fig. 11 (all tank volumes) of the HTML, or None."""
    rows = _recovery_runs(er, op)
    if rows.empty or "efficiency" not in rows:
        return None
    rows = rows.assign(anchor=rows["run_id"].map(anchor))
    return ia.spec_json(ia.page_spec(ia.energy_figure(rows)))


def _fig11(er: pd.DataFrame, op: pd.DataFrame) -> str | None:
    merged = _recovery_runs(er, op)
    if merged.empty:
        return None
    volumes = sorted(merged["tank_volume_l"].dropna().unique())
    fig, axes = fg.new_figure(
        len(volumes), 2, width=6.8, height=1.9 * len(volumes) + 0.6, sharex=True, squeeze=False
    )
    for i, vt in enumerate(volumes):
        g = merged[merged["tank_volume_l"] == vt]
        if "E_rec_J" in g:
            fg.plot_energy_vs_critical(g, "E_rec_J", "E_rec [J]", ax=axes[i, 0])
        fg.plot_energy_vs_critical(g, "efficiency", "η [%]", scale=100.0, ax=axes[i, 1])
        for ax in axes[i]:
            ax.set_title(f"V_t = {vt:g} L", fontsize=8)
            if i < len(volumes) - 1:
                ax.set_xlabel("")
            if i:
                ax.get_legend().remove()
    fig.tight_layout()
    return fg.png_data_uri(fig)


def _tank_figure(cycles: pd.DataFrame, op: pd.DataFrame) -> str | None:
    c = cycles.drop(columns=[col for col in FACTORS if col in cycles])
    c = c.merge(op[["run_id", *FACTORS, "recovery"]], on="run_id", how="left")
    c = c[c["recovery"]]
    if c.empty:
        return None
    supplies = sorted(c["supply_pressure_bar"].dropna().unique()) or [None]
    fig, axes = fg.new_figure(1, len(supplies), width=6.8, height=2.7, sharey=True, squeeze=False)
    for ax, ps in zip(axes[0], supplies, strict=True):
        g = c if ps is None else c[c["supply_pressure_bar"] == ps]
        fg.plot_tank_pressure_cycles(g, ax=ax, title=f"p_s = {ps:g} bar" if ps else "")
        if ax is not axes[0, 0]:
            ax.set_ylabel("")
    axes[0, 0].legend(frameon=False, fontsize=7, title="V_t", title_fontsize=7)
    axes[0, -1].text(
        0.98,
        0.02,
        "line style: p_b 0.5 (—), 1.0 (--), 1.5 (···) bar",
        transform=axes[0, -1].transAxes,
        ha="right",
        va="bottom",
        fontsize=6,
    )
    fig.tight_layout()
    return fg.png_data_uri(fig)


# --------------------------------------------------------------------------- validation


def _heatmap_grids(
    metrics: pd.DataFrame, op: pd.DataFrame, split: dict, mode: str, prefix: str
) -> tuple[list, list[str], float] | None:
    """Per signal: NRMSE [%] over the factorial and its holdout mask; the signals; the
    colour scale's top (95th percentile [%]). None when there is nothing to draw."""
    m = metrics[metrics["mode"] == mode].drop_duplicates("run_id").set_index("run_id")
    cols = [s for s in METRIC_SIGNALS if f"{prefix}{s}" in m]
    if m.empty or not cols or op.dropna(subset=list(FACTORS)).empty:
        return None
    grids = [factorial_grid(op, m[f"{prefix}{s}"] * 100.0, split) for s in cols]
    finite = np.concatenate([g.to_numpy(float).ravel() for g, _ in grids])
    finite = finite[np.isfinite(finite)]
    vmax = float(np.percentile(finite, 95)) if finite.size else 1.0
    return grids, cols, vmax


def _heatmap_figure(grids: list, cols: list[str], vmax: float) -> str:
    fig, axes = fg.new_figure(1, len(cols), width=6.8, height=3.6, sharey=True, squeeze=False)
    image = None
    for ax, s, (grid, mask) in zip(axes[0], cols, grids, strict=True):
        ax, image = fg.plot_factorial_heatmap(grid, mask, vmax=vmax, title=s, ax=ax)
        ax.set_xlabel("V_t [L]")
    axes[0, 0].set_ylabel("p_s / p_b [bar]")
    fig.colorbar(image, ax=list(axes[0]), shrink=0.9, label="NRMSE [%]", extend="max")
    return fg.png_data_uri(fig)


def _heatmap_plot(grids: list, cols: list[str], vmax: float, op: pd.DataFrame, split) -> str:
    ids, where = factorial_runs(op, split)
    panels = [(grid, ids, where) for grid, _ in grids]
    fig = ia.heatmap_figure(panels, cols, vmax, "NRMSE [%]")
    return ia.spec_json(ia.page_spec(fig))


def validation_section(inputs: ReportInputs, op: pd.DataFrame) -> dict:
    """NRMSE heat maps over the factorial; predicted vs measured timing and cycle counts."""
    notes = list(inputs.notes["validation"])
    m = inputs.metrics
    if m is None:
        return {"notes": notes}
    split = splits(inputs)
    if "split" not in m:
        m = m.assign(split=m["run_id"].map(split).fillna("fit"))
        notes.append("metrics.csv has no split column; runs not in params.json count as fit.")
    heatmaps = []
    for mode in MODES:
        for prefix, what in (("nrmse_", "pointwise"), ("nrmse_cyc_", "cycle-aligned")):
            found = _heatmap_grids(m, op, split, mode, prefix)
            if found:
                heatmaps.append(
                    {
                        "uri": _heatmap_figure(*found),
                        "plot": _heatmap_plot(*found, op, split),
                        "caption": f"NRMSE per run and signal, {mode} mode, "
                        f"{what}, over supply / critical pressure (rows) and tank volume "
                        f"(columns); held-out runs outlined in red.",
                    }
                )
    if not heatmaps:
        notes.append("No NRMSE columns, or no operating points, to draw the heat maps.")
    return {"heatmaps": heatmaps, "timing": _timing_figure(inputs, m), "notes": notes}


def _timing_figure(inputs: ReportInputs, m: pd.DataFrame) -> str | None:
    panels = []
    er = inputs.energy_runs
    if {"t_3cycles_exp_s", "t_3cycles_sim_s"} <= set(m.columns):
        panels.append(
            (
                m.dropna(subset=["t_3cycles_exp_s", "t_3cycles_sim_s"]),
                "t_3cycles_exp_s",
                "t_3cycles_sim_s",
                "time for 3 cycles [s]",
                False,
            )
        )
    elif "t_3cycles_err_pct" in m and er is not None and "t_3cycles_s" in er:
        t = m.merge(er[["run_id", "t_3cycles_s"]], on="run_id", how="left")
        t["t_sim"] = t["t_3cycles_s"] * (1.0 + t["t_3cycles_err_pct"] / 100.0)
        panels.append(
            (
                t.dropna(subset=["t_3cycles_s", "t_sim"]),
                "t_3cycles_s",
                "t_sim",
                "time for 3 cycles [s]",
                False,
            )
        )
    if {"cycles_to_setting_sim", "cycles_to_setting_exp"} <= set(m.columns):
        panels.append(
            (
                m.dropna(subset=["cycles_to_setting_sim", "cycles_to_setting_exp"]),
                "cycles_to_setting_exp",
                "cycles_to_setting_sim",
                "cycles to setting [-]",
                True,
            )
        )
    panels = [p for p in panels if len(p[0])]
    if not panels:
        return None
    fig, axes = fg.new_figure(1, len(panels), width=3.4 * len(panels), height=3.1, squeeze=False)
    for ax, (frame, meas, pred, label, discrete) in zip(axes[0], panels, strict=True):
        fg.plot_predicted_vs_measured(frame, meas, pred, label, ax=ax, discrete=discrete)
    fig.tight_layout()
    return fg.png_data_uri(fig)


# --------------------------------------------------------------------------- methods


def methods_section(docs_dir: Path | None, out_dir: Path | None) -> dict:
    """Links to the project's docs (relative to the report), with their titles."""
    docs = []
    if docs_dir is not None and docs_dir.is_dir():
        for path in sorted(docs_dir.glob("*.md")):
            title = path.stem
            for line in path.read_text(encoding="utf-8").splitlines():
                if line.startswith("# "):
                    title = line[2:].strip()
                    break
            href = path.name
            if out_dir is not None:
                href = Path(_relpath(path, out_dir)).as_posix()
            docs.append({"name": f"docs/{path.name}", "title": title, "href": href})
    return {"docs": docs}


def _relpath(path: Path, start: Path) -> str:
    return os.path.relpath(path.resolve(), start.resolve())


# --- eer design hook: the content comes from pipeline.design.report_section ---
def design_section(design_dir) -> dict | None:
    """The design section (figure, recommendation, Pareto-front table), or None."""
    from pipeline.design.report_section import design_section as content

    out = content(design_dir)
    if out is not None:
        f = out["front"]
        out["front"] = Table(f["columns"], f["rows"], f["row_classes"])
    return out
