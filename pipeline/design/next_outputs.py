"""``eer next``'s files: next.csv (every candidate), next.json (the choice), next.html.

Built in memory from the candidates' information (:mod:`pipeline.design.next_info`)
and the campaign's (:class:`pipeline.design.next_plan.NextProblem`); the CLI writes
them atomically.
"""

from __future__ import annotations

import html
import json

import numpy as np
import pandas as pd

from pipeline.design.campaign import FACTORS
from pipeline.design.next_choice import gain, greedy, interval_after, scaled, shrink

#: the prediction's assumptions, in every output (issue's "honest about its assumptions")
ASSUMPTIONS = (
    "The predicted intervals are linearised around the current fit: each run's "
    "information is the fit's Jacobian at the fitted values, scaled, decimated and "
    "autocorrelation-corrected like the fit's residuals, and inflated like the fit's "
    "reported errors (stderr / stderr_ess).",
    "Model error is not in the prediction: it assumes the model with the fitted values "
    "describes the new runs; a parameter that compensates a model error does not become "
    "identified by more runs.",
)
#: the predicted columns of each candidate (eer design's definitions)
OUTCOME_COLUMNS = ("t_3cycles_s", "air_nl_per_cycle", "air_kg_per_cycle", "n_cycles")


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def candidate_table(points, results, infos, problem, chosen, extrapolated) -> pd.DataFrame:
    """next.csv: one row per candidate, its interval per target if added alone."""
    from pipeline.design.evaluate import point_id

    info0 = problem.info
    idx = problem.target_index
    order = {c["index"]: k + 1 for k, c in enumerate(chosen)}
    rows = []
    for k, (p, res, f) in enumerate(zip(points.to_dict("records"), results, infos,
                                        strict=True)):
        row = {"point_id": point_id(p), **{c: float(p[c]) for c in FACTORS},
               "extrapolated": bool(extrapolated[k]), "chosen": order.get(k, 0)}
        row["information_gain"] = gain(info0, f, idx) if f is not None else np.nan
        s = shrink(info0, f, idx) if f is not None else np.full(len(idx), np.nan)
        for c in OUTCOME_COLUMNS:
            row[c] = float(res["outcomes"].get(c, np.nan))
        for j, t in zip(idx, problem.targets, strict=True):
            lo, hi = interval_after(problem.values[j], problem.ci95[t], s[idx.index(j)],
                                    (problem.lower[j], problem.upper[j]))
            row[f"{t}_ci95_lo"], row[f"{t}_ci95_hi"] = lo, hi
            row[f"{t}_width_ratio"] = (hi - lo) / (problem.ci95[t][1] - problem.ci95[t][0])
        row["status"], row["error"] = res["status"], res["error"]
        rows.append(row)
    frame = pd.DataFrame(rows)
    rank = frame["information_gain"].rank(ascending=False, method="first")
    frame.insert(frame.columns.get_loc("information_gain"), "rank", rank.fillna(0).astype(int))
    return frame


def _why(doc: dict, problem) -> str:
    """``why`` in words."""
    picks = ", ".join(f"{k + 1}. {c['point_id']} ({c['gain_nats']:.3g} nats)"
                      for k, c in enumerate(doc["chosen"]))
    ivs = "; ".join(
        f"{t} [{_fmt(v['ci95_now'][0])}, {_fmt(v['ci95_now'][1])}] -> "
        f"[{_fmt(v['ci95_after'][0])}, {_fmt(v['ci95_after'][1])}]"
        for t, v in doc["targets"].items()
    )
    text = (
        f"Chosen one after the other from {doc['n_candidates']} candidates by D-optimality "
        f"on the targets ({', '.join(problem.targets)}): each point most shrinks their "
        f"joint 95 % region given the campaign and the points chosen before it: {picks}. "
        f"Predicted 95 % intervals: {ivs}. " + " ".join(ASSUMPTIONS)
    )
    if problem.optimistic:
        text += " The prediction is optimistic for " + "; ".join(
            f"{n} ({w})" for n, w in problem.optimistic.items()) + "."
    if problem.excluded:
        text += " Not targeted: " + "; ".join(
            f"{n}: {r.split(' (', 1)[0]}" for n, r in problem.excluded.items()) + "."
    return text


def next_document(frame, problem, chosen, infos, plan, elapsed: float) -> dict:
    """next.json (the issue's keys first, then the record of how it was made)."""
    from pipeline import __version__

    idx = problem.target_index
    added = sum((infos[c["index"]] for c in chosen), np.zeros_like(problem.cov))
    s = shrink(problem.info, added, idx)
    targets = {}
    for j, t in zip(idx, problem.targets, strict=True):
        after = interval_after(problem.values[j], problem.ci95[t], s[idx.index(j)],
                               (problem.lower[j], problem.upper[j]))
        targets[t] = {"ci95_now": [float(x) for x in problem.ci95[t]],
                      "ci95_after": [float(x) for x in after]}
    rows = frame.to_dict("records")
    doc = {
        "points": [{f: float(rows[c["index"]][f]) for f in FACTORS} for c in chosen],
        "targets": targets,
        "excluded": dict(problem.excluded),
        "why": "",
        "chosen": [{"point_id": rows[c["index"]]["point_id"], "gain_nats": c["gain"],
                    "rank_alone": int(rows[c["index"]]["rank"])} for c in chosen],
        "criterion": "D-optimality on the targets' block of the linearised covariance, greedy",
        "assumptions": list(ASSUMPTIONS),
        "optimistic": dict(problem.optimistic),
        "values": {t: float(problem.values[j]) for j, t in zip(idx, problem.targets,
                                                                strict=True)},
        "params": plan["params"],
        "runs": plan["campaign"].source,
        "n_candidates": len(frame),
        "n_failed": int((frame["status"] != "ok").sum()),
        "elapsed_s": round(float(elapsed), 2),
        "software_version": __version__,
    }
    doc["why"] = _why(doc, problem)
    return doc


def build_outputs(points, results, plan: dict, count: int, elapsed: float) -> tuple[dict, dict]:
    """``({file name: text}, next.json document)``."""
    from pipeline.design.next_html import next_html

    problem = plan["problem"]
    infos = [scaled(r["info"], problem.inflation) if r["status"] == "ok" else None
             for r in results]
    chosen = greedy(problem.info, infos, problem.target_index, count)
    frame = candidate_table(points, results, infos, problem, chosen,
                            plan["space"].extrapolated(points))
    doc = next_document(frame, problem, chosen, infos, plan, elapsed)
    files = {
        "next.csv": frame.to_csv(index=False, float_format="%.6g"),
        "next.json": json.dumps(doc, indent=2, allow_nan=False) + "\n",
        "next.html": next_html(frame, doc),
    }
    return files, doc


def escape(text: str) -> str:
    """HTML-escaped ``text``."""
    return html.escape(str(text))
