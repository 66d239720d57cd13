"""next.html: the ranking of the candidates and the predicted intervals as a plot.

One self-contained page (the figure an inline SVG from matplotlib, no script): the
choice and ``why``, the assumptions, the targets' 95 % intervals now, after all chosen
points and after each of the best candidates alone (each interval drawn relative to
the current one: its half-widths about the value over the current half-widths), and
the ranking table.
"""

from __future__ import annotations

import html

import numpy as np

#: candidates drawn and listed, best information gain first
TOP = 20


def intervals_figure(frame, doc: dict) -> str:
    """The SVG: per target the interval now (-1 to 1), after the chosen points, and
    after each of the best five candidates alone, relative to the current half-widths."""
    from pipeline.plotting import figure_bytes, new_figure

    targets = list(doc["targets"])
    ok = frame[frame["status"] == "ok"].sort_values("rank")
    best = ok.head(5)
    fig, (ax, bx) = new_figure(1, 2, width=11.0, height=1.6 + 0.7 * max(len(targets), 3),
                               layout="constrained", gridspec_kw={"width_ratios": [1.4, 1.0]})
    rows = []
    for k, t in enumerate(targets):
        now, after = doc["targets"][t]["ci95_now"], doc["targets"][t]["ci95_after"]
        lo, hi = now
        mid = float(doc["values"][t])
        half = (mid - lo, hi - mid)

        def rel(a, b, half=half, mid=mid):
            return ((a - mid) / half[0] if half[0] > 0 else 0.0,
                    (b - mid) / half[1] if half[1] > 0 else 0.0)

        y = k * 1.0
        ax.plot([-1, 1], [y, y], color="0.6", lw=6, solid_capstyle="butt",
                label="now" if k == 0 else None)
        a, b = rel(*after)
        ax.plot([a, b], [y + 0.15, y + 0.15], color="C0", lw=6, solid_capstyle="butt",
                label="after the chosen points" if k == 0 else None)
        for j, (_, r) in enumerate(best.iterrows()):
            a, b = rel(r[f"{t}_ci95_lo"], r[f"{t}_ci95_hi"])
            ax.plot([a, b], [y + 0.3 + 0.08 * j] * 2, color=f"C{j + 1}", lw=1.5,
                    label=f"{r['point_id']} alone" if k == 0 else None)
        rows.append(y + 0.15)
    ax.set_yticks(rows, targets)
    ax.invert_yaxis()
    ax.set_xlabel("95 % interval about the value / current half-width [-]")
    ax.set_title("predicted 95 % intervals (linearised)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12 - 0.1 / max(len(targets), 1)),
              ncol=3, fontsize=7)
    top = ok.head(TOP)
    colors = ["C0" if c else "0.6" for c in top["chosen"]]
    bx.barh(np.arange(len(top)), top["information_gain"], color=colors)
    bx.set_yticks(np.arange(len(top)), top["point_id"], fontsize=7)
    bx.invert_yaxis()
    bx.set_xlabel("information gain on the targets, alone [nats]")
    bx.set_title(f"ranking (best {len(top)}; chosen in blue)")
    return figure_bytes(fig, ("svg",))["svg"].decode("utf-8")


def _table(frame, targets) -> str:
    cols = ["rank", "chosen", "point_id", "information_gain", "t_3cycles_s",
            "air_nl_per_cycle", *[f"{t}_width_ratio" for t in targets], "status"]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for _, r in frame.sort_values("rank").head(TOP).iterrows():
        cells = []
        for c in cols:
            v = r[c]
            cells.append(f"<td>{v:.4g}</td>" if isinstance(v, float) else
                         f"<td>{html.escape(str(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def next_html(frame, doc: dict) -> str:
    """The page's text."""
    targets = list(doc["targets"])
    pts = "".join(
        f"<li>{html.escape(c['point_id'])}: {c['gain_nats']:.3g} nats given the campaign "
        f"and the points before it (alone: rank {c['rank_alone']})</li>"
        for c in doc["chosen"]
    )
    ivs = "".join(
        f"<tr><td>{html.escape(t)}</td><td>[{v['ci95_now'][0]:.4g}, {v['ci95_now'][1]:.4g}]"
        f"</td><td>[{v['ci95_after'][0]:.4g}, {v['ci95_after'][1]:.4g}]</td></tr>"
        for t, v in doc["targets"].items()
    )
    excl = "".join(f"<li>{html.escape(n)}: {html.escape(r)}</li>"
                   for n, r in doc["excluded"].items())
    opt = "".join(f"<li>{html.escape(n)}: {html.escape(w)}</li>"
                  for n, w in doc["optimistic"].items())
    notes = "".join(f"<li>{html.escape(a)}</li>" for a in doc["assumptions"])
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>eer next</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
        "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;"
        "padding:2px 6px}</style></head><body>"
        f"<h1>Runs to make next</h1><p>From {html.escape(doc['params'])}, "
        f"{doc['n_candidates']} candidates ({doc['n_failed']} failed).</p>"
        f"<ol>{pts}</ol><p>{html.escape(doc['why'])}</p>"
        f"<h2>Assumptions</h2><ul>{notes}</ul>"
        + (f"<p>The prediction is optimistic for:</p><ul>{opt}</ul>" if opt else "")
        + (f"<p>Not targeted:</p><ul>{excl}</ul>" if excl else "")
        + "<h2>Targets</h2><table><tr><th>parameter</th><th>95 % now</th>"
        f"<th>95 % after the chosen points</th></tr>{ivs}</table>"
        f"<h2>Predicted intervals and ranking</h2>{intervals_figure(frame, doc)}"
        f"<h2>Ranking (best {TOP})</h2>{_table(frame, targets)}</body></html>\n"
    )
