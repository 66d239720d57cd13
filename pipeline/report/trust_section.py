"""The report's section "How far these parameters can be trusted".

Reads only what ``eer fit`` stored: the per-parameter ``ci95``, ``ci_method``,
``identified`` and ``reason`` and the ``fit.trust`` record of params.json, its
``friction_curve``, and the measured friction map (``friction_map.csv`` beside
params.json). Figures are matplotlib (``ax=None`` in, axes out), embedded as PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.schema import FIT_STATUS_NFEV, FRICTION_MAP_FILE


def trust_rows(params: dict) -> list[dict]:
    """One row per free parameter (the rig's, then the supply stage's): value, interval,
    method, verdict and reason."""
    pars = params.get("parameters", {})
    names = list((params.get("fit") or {}).get("free", []))
    names += [n for n, p in pars.items() if isinstance(p, dict) and p.get("stage") == "supply"]
    rows = []
    for name in names:
        p = pars.get(name) or {}
        if "ci95" not in p:
            continue
        lo, hi = p["ci95"]
        rows.append(
            {
                "parameter": name,
                "value": p.get("value"),
                "unit": p.get("unit") or "",
                "ci95_lo": lo,
                "ci95_hi": hi,
                "ci_method": p.get("ci_method", ""),
                "identified": bool(p.get("identified")),
                "reason": p.get("reason", ""),
            }
        )
    return rows


def consistency_table(params: dict) -> pd.DataFrame:
    """Subset consistency per parameter: each split's group values, spread and p-value."""
    trust = (params.get("fit") or {}).get("trust") or {}
    splits = trust.get("subset_consistency") or []
    names = (params.get("fit") or {}).get("free", [])
    rows = []
    for name in names:
        row = {"parameter": name}
        for s in splits:
            f = s["factor"]
            vals = [g["values"].get(name) for g in s["groups"]]
            row[f"{f} groups"] = " / ".join(
                f"{g['level']:g}: {v:.4g}" for g, v in zip(s["groups"], vals, strict=True)
                if v is not None
            )
            row[f"{f} spread"] = s.get("spread", {}).get(name)
            row[f"{f} p"] = s.get("p_value", {}).get(name)
        w = (trust.get("widening") or {}).get(name) or {}
        ww = ((trust.get("signal_weighting") or {}).get("widening") or {}).get(name) or {}
        row["widened by"] = ", ".join(
            x for x in (
                f"subsets ({w['by']})" if w.get("widened") else "",
                f"weighting ({ww['by']})" if ww.get("widened") else "",
            ) if x
        )
        rows.append(row)
    return pd.DataFrame(rows)


def plot_profiles(params: dict, names: list[str] | None = None, ax=None):
    """Profile of each parameter: delta chi^2 / threshold against the value, 1 = edge of
    the 95 % interval (one small panel each). Returns the figure's axes array."""
    import matplotlib.pyplot as plt

    profiles = ((params.get("fit") or {}).get("trust") or {}).get("profiles") or {}
    names = [n for n in (names or list(profiles)) if profiles.get(n, {}).get("points")]
    if not names:
        return None
    ncol = 4
    nrow = int(np.ceil(len(names) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(10, 2.0 * nrow), squeeze=False)
    for ax_, name in zip(axes.flat, names, strict=False):
        pr = profiles[name]
        pts = sorted(pr["points"])
        v = pr["value"]
        xs = [v] + [p[0] for p in pts]
        qs = [0.0] + [p[1] for p in pts]
        order = np.argsort(xs)
        ax_.plot(np.array(xs)[order], np.array(qs)[order], "o-", color="C0", ms=3)
        ax_.axhline(1.0, color="0.5", lw=0.8, ls="--")
        lo, hi = pr["ci95"]
        ax_.axvspan(lo, hi, color="C2" if pr["identified"] else "C3", alpha=0.15, lw=0)
        ax_.axvline(v, color="k", lw=0.8)
        ax_.set_title(name + ("" if pr["identified"] else " (not identified)"), fontsize=8)
        ax_.tick_params(labelsize=6)
        ax_.set_ylim(0, max(2.0, min(max(qs) * 1.1, 10.0)))
    for ax_ in list(axes.flat)[len(names):]:
        ax_.set_visible(False)
    axes[0, 0].set_ylabel(r"$\Delta\chi^2$ / threshold", fontsize=7)
    fig.tight_layout()
    return axes


def read_friction_map(params_path: str | Path | None) -> pd.DataFrame | None:
    """The measured friction map beside ``params_path``, or None."""
    if params_path is None:
        return None
    path = Path(params_path).with_name(FRICTION_MAP_FILE)
    return pd.read_csv(path) if path.exists() else None


def stall_holds_of(identify: dict | None) -> list[dict]:
    """The stall holds of identify.json (every run's, read with the end-stop gains), or
    an empty list."""
    if not identify:
        return []
    return [h for r in (identify.get("per_run") or {}).values() for h in r.get("stall_holds") or []]


#: the parameter groups of the report, by params.json ``source``, in order
GROUPS = (
    ("direct", "Measured directly (eer identify, held in the fit)"),
    ("fit", "Fitted to the dynamic data"),
    ("held", "Held at the start set's value"),
)
#: characters of a reason shown in the group tables (the full reason is in the appendix)
SHORT_REASON = 90


#: clauses of a reason that say how the interval was made, not why it is not identified
_HOW = ("profile rises on both sides", "widened", "measured directly", "Wald interval")


def short_reason(reason: str, identified: bool | None = True) -> str:
    """The reason in one clause, cut to :data:`SHORT_REASON` characters: the first clause,
    or for a parameter that is not identified the clause that says why (a model error it
    compensates before the others)."""
    clauses = [c.strip() for c in str(reason or "").split(";") if c.strip()]
    pick = clauses[0] if clauses else ""
    if identified is False and clauses:
        why = [c for c in clauses if not c.startswith(_HOW)]
        model = [c for c in clauses if "compensates a model error" in c]
        pick = (model or why or clauses)[0]
        if model:
            pick = "it compensates a model error (its optimum moves with a signal's weight)"
    return pick if len(pick) <= SHORT_REASON else pick[: SHORT_REASON - 1].rstrip() + "…"


def parameter_groups(params: dict) -> list[dict]:
    """One table per group of :data:`GROUPS` (rows: parameter, value, 95 % interval, unit,
    source, identified, short reason); groups without a parameter are left out."""
    from pipeline.report.tables import Table, num, text

    pars = params.get("parameters", {})
    free = set((params.get("fit") or {}).get("free", []))
    out = []
    for source, title in GROUPS:
        table = Table(["parameter", "value", "95 % interval", "unit", "source", "identified",
                       "reason"])
        for name, p in pars.items():
            if not isinstance(p, dict):
                continue
            src = p.get("source") or ("fit" if name in free or p.get("stage") == "supply"
                                      else "held")
            if src != source or (source == "held" and name not in HELD_SHOWN
                                 and "not measured directly" not in str(p.get("reason", ""))):
                continue
            lo, hi = (p.get("ci95") or [None, None])[:2]
            ident = p.get("identified")
            table.add(
                [name, num(p.get("value"), ".4g"), f"[{num(lo, '.4g')}, {num(hi, '.4g')}]",
                 str(p.get("unit") or ""), src, text(bool(ident)) if ident is not None else "",
                 short_reason(p.get("reason", ""), ident)],
                "" if ident or source == "held" else "flagged",
            )
        if len(table):
            out.append({"title": title, "table": table, "n": len(table)})
    return out


#: held parameters the group table lists (the rig's own; the start set's other constants,
#: gas properties and geometry, are in the parameters section's table of fixed values),
#: besides any direct parameter the data could not measure
HELD_SHOWN = ("u_s", "delta", "u_e", "u_tanh", "d_v1", "k_St")


def fit_status_line(fit: dict) -> str:
    """Whether the fit converged by its tolerances or stopped at its evaluation limit."""
    status = fit.get("status")
    if status == FIT_STATUS_NFEV:
        return ("The fit stopped at its evaluation limit before its tolerances were met: "
                "the values are the last iterate, not a converged optimum.")
    if status:
        return f"The fit converged by its tolerances (status {status})."
    return ""


def trust_section(params: dict | None, params_path, identify: dict | None = None) -> dict:
    """Content of the report's section "How far these parameters can be trusted".

    Returns a dict for the template: ``summary`` (sentences in words), ``table`` (every
    free parameter: value, 95 % interval, method, identified, reason), ``consistency``
    (the subset refits), ``profiles_uri`` (profile plots, PNG), ``friction_uri`` (the
    measured friction map with the fitted curve and its band, PNG), ``notes``.
    """
    from pipeline.report import figures as fg
    from pipeline.report.tables import Table, num, text

    out: dict = {"notes": []}
    if params is None:
        out["notes"].append("No parameter file: nothing to assess.")
        return out
    rows = trust_rows(params)
    if not rows:
        out["notes"].append(
            "params.json states no ci95 / identified per parameter (written by an older "
            "eer fit): refit to assess the parameters."
        )
        return out
    fit = params.get("fit") or {}
    out["groups"] = parameter_groups(params)
    out["status"] = fit_status_line(fit)
    out["summary"] = list(fit.get("trust_summary") or [])
    out["direct"] = direct_check_lines(fit.get("trust") or {})
    out["basin"] = basin_lines(fit) + fp_lines(fit)
    n_bad = sum(not r["identified"] for r in rows)
    out["headline"] = (
        f"{len(rows) - n_bad} of {len(rows)} free parameters are identified by these data; "
        f"{n_bad} are not (the reasons below)."
    )
    table = Table(["parameter", "value", "95 % interval", "unit", "method", "identified",
                   "reason"])
    for r in rows:
        table.add(
            [
                r["parameter"],
                num(r["value"], ".4g"),
                f"[{num(r['ci95_lo'], '.4g')}, {num(r['ci95_hi'], '.4g')}]",
                r["unit"],
                r["ci_method"],
                text(r["identified"]),
                r["reason"],
            ],
            "" if r["identified"] else "flagged",
        )
    out["table"] = table
    cons = consistency_table(params)
    if len(cons) and len(cons.columns) > 2:
        t = Table([str(c) for c in cons.columns])
        for _, row in cons.iterrows():
            t.add([num(v, ".3g") if isinstance(v, float) else str(v) for v in row])
        out["consistency"] = t
    axes = plot_profiles(params)
    if axes is not None:
        out["profiles_uri"] = fg.png_data_uri(axes.flat[0].figure)
    fmap = read_friction_map(params_path)
    curve = params.get("friction_curve")
    if fmap is not None and len(fmap):
        from pipeline.friction_figure import plot_friction_map

        fs = (params.get("parameters") or {}).get("f_s") or {}
        band = fs.get("ci95")
        f_s = (fs["value"], *band) if fs.get("vary") and band else None
        ax = plot_friction_map(fmap, curve, holds=stall_holds_of(identify), f_s=f_s)
        out["friction_uri"] = fg.png_data_uri(ax.figure)
        out["friction_points"] = friction_agreement(fmap, curve)
    else:
        out["notes"].append("No measured friction map beside params.json (friction_map.csv).")
    return out


def direct_check_lines(trust: dict) -> list[str]:
    """Sentences on the fit's direct checks (params.json ``fit.trust.end_stop_gains`` and
    ``fit.trust.friction_map``, :mod:`pipeline.calibrate.direct_checks`)."""
    lines = []
    gains = (trust.get("end_stop_gains") or {}).get("gains") or {}
    for name, c in gains.items():
        verdict = "contradicted: not identified" if c["contradicted"] else "consistent"
        lines.append(
            f"{name}: fitted {100 * c['fitted']:.3g} +- {100 * c['se_fitted']:.2g} %, measured "
            f"at the settled end stops {100 * c['measured']:.3g} +- {100 * c['se_measured']:.2g} % "
            f"(z = {c['z']:.1f}): {verdict}."
        )
    fm = trust.get("friction_map")
    if fm:
        n_bad = sum(r["contradicted"] for r in fm["rows"])
        text = (
            f"Friction curve against the map (end-stop gains): mean offset "
            f"{fm['mean_offset_n']:+.1f} +- {fm['se_mean_offset_n']:.1f} N (z = "
            f"{fm['z_mean']:.1f}), {n_bad} of {len(fm['rows'])} bins contradicted"
        )
        if fm["contradicted"]:
            text += f"; not identified: {', '.join(fm['flagged']) or 'none free'}"
        lines.append(text + ".")
    return lines


def basin_lines(fit: dict) -> list[str]:
    """Sentences on the chains of the local stage (params.json ``fit.local_subset.chains``
    and ``fit.status``): which chain is the fit, and whether another optimum was ruled out
    (the basin check, ``fit.local.finish_chains``; docs/calibration.md)."""
    chains = (fit.get("local_subset") or {}).get("chains") or []
    if not chains:
        return []
    costs = ", ".join(f"chain {k}: {c['cost_common']:.6g}" for k, c in enumerate(chains, 1))
    first = 1 + min(range(len(chains)), key=lambda k: chains[k]["cost_common"])
    chosen = 1 + next((k for k, c in enumerate(chains) if c.get("chosen")), first - 1)
    done = [(k, c["finished"]) for k, c in enumerate(chains, 1) if c.get("finished")]
    ranked = (f"{len(chains)} chains ended the run-subset phase (cost over every fit run on "
              f"common signal scales, {costs}); chain {first} ranked first")
    if len(done) > 1:
        ends = ", ".join(f"chain {k}: {f['cost_common']:.6g} after {f['nfev']} evaluations"
                         for k, f in done)
        return [
            f"Basin check: {ranked}. Chains {', '.join(str(k) for k, _f in done)} each went "
            f"on over every fit run ({ends}); chain {chosen} ended lowest and is the fit"
            + (", not the subset phase's first." if chosen != first else ".")
        ]
    line = f"No basin check: {ranked}, and only it went on over every fit run."
    if fit.get("status") == FIT_STATUS_NFEV:
        line += (
            " That phase stopped at its evaluation limit (fit.local.max_nfev) before it "
            "converged, and the subset ranking does not foretell where it ends: with another "
            "seed or tolerance, or on another CPU without the floating-point pin, the fit "
            "can end in another optimum, and a value "
            "that moves between optima is a claim about the rig only within an interval "
            "that covers both (benchmarks/fit_robustness.py measures which move). "
            "fit.local: {max_nfev: 48, finish_chains: 2} converges and finishes both "
            "chains, at two to two and a half times the fit's time (docs/calibration.md, \"The basin check\")."
        )
    return [line]


def fp_lines(fit: dict) -> list[str]:
    """A sentence on the floating-point paths the fit ran on (params.json
    ``fit.fp_environment``, written by :mod:`pipeline.fp_env`); none for an older file."""
    fp = fit.get("fp_environment")
    if not fp:
        return []
    versions = ", ".join(f"{k} {v}" for k, v in (fp.get("versions") or {}).items() if v)
    reason = fp.get("reason") or ""
    if not fp.get("pinned"):
        return [
            f"Floating point: not pinned ({reason or 'no reason recorded'}; {versions}). "
            "Another CPU can take this fit to another point of its optimum's valley."
        ]
    line = (
        "Floating point: pinned (numpy's baseline loops, OpenBLAS's "
        f"{(fp.get('env') or {}).get('OPENBLAS_CORETYPE', 'own')} kernels on one thread; "
        f"{versions})."
    )
    if fp.get("versions_match", True):
        line += (
            " The same code and versions give this fit to the bit on every x86-64 machine "
            "with AVX2 and FMA (docs/calibration.md, \"The same optimum on any machine\")."
        )
    else:
        line += (
            " But the numerical packages are not those of the numerics extra, so an "
            "install with the extra's versions can end elsewhere."
        )
    return [line + (f" ({reason})" if reason else "")]


def _float(v) -> float:
    """A number of a stored record, NaN where it is null [its unit]."""
    return float("nan") if v is None else float(v)


def friction_agreement(fmap: pd.DataFrame, curve, speeds=(0.05, 0.1, 0.2, 0.4)) -> list[dict]:
    """The fitted curve against the measured map at the reference speeds [m/s]: per
    speed and direction the measured force [N] and the fitted one with its band."""
    if not curve:
        return []
    cv = {round(float(r["v_m_s"]), 6): r for r in curve}
    if "gains" in fmap.columns:  # the readings corrected by the sensors' end-stop gains,
        # as the figure draws them (independent of the fit: friction_map.py)
        for g in ("end-stop", "fit", "raw"):
            if (fmap["gains"] == g).any():
                fmap = fmap[fmap["gains"] == g]
                break
    out = []
    vcol = "v_m_s" if "v_m_s" in fmap.columns else fmap.columns[0]
    for v in speeds:
        row = cv.get(round(v, 6))
        if row is None:
            continue
        for direction, grp in fmap.groupby("direction") if "direction" in fmap else []:
            if {"v_lo_m_s", "v_hi_m_s"} <= set(grp.columns):
                near = grp[(grp["v_lo_m_s"] <= v) & (v < grp["v_hi_m_s"])]
            else:
                near = grp[np.isclose(grp[vcol], v)]
            if near.empty or not np.isfinite(near["force_n"].iloc[0]):
                continue  # no samples at that speed in that direction
            out.append(
                {
                    "v_m_s": v,
                    "direction": direction,
                    "measured_n": float(near["force_n"].iloc[0]),
                    "fitted_n": _float(row.get("force_n")),
                    "lo_n": _float(row.get("lo_n")),
                    "hi_n": _float(row.get("hi_n")),
                }
            )
    return out
