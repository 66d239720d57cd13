"""The interactive report in headless Chromium, on the real outputs of a small campaign.

Two runs of the sample campaign go through ``eer ingest``, ``eer energy`` and ``eer
validate`` (the paper's Table 1 set, saved as a parameter file: the report does not care
how a set was made, and a fit would only add time); ``eer report`` then writes the page
these tests open through the Chrome DevTools protocol (``tests/cdp.py``): it loads
offline with no console error, every run's plot holds its measured and simulated traces
once scrolled into view, and they carry the stored values; a zoom on one panel moves
every panel of that run; the campaign figures name the run under the cursor.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.report.campaign import anchor
from pipeline.report.interactive import RUN_SIGNALS

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
#: Two short runs of the campaign (7.8 s and 8.4 s): two supply pressures, two tanks.
RUNS = ("ps6_pb1.5_vt3", "ps7_pb1.0_vt2")
#: Longest wait for a plot to be drawn [s] (a hang guard, not a speed target).
DRAW_TIMEOUT_S = 30.0
#: The page stores values as 16-bit steps of a trace's range; a decoded extreme is
#: within half a step of the stored one, so 1e-4 of the range is ample and still
#: catches a wrong scale, offset or byte order (each off by far more).
DECODE_TOL = 1e-4


@pytest.fixture(scope="module")
def real_report(tmp_path_factory) -> Path:
    """``eer ingest``, ``energy``, ``validate`` and ``report`` on two real runs."""
    from pipeline.model import ParameterSet

    tmp = tmp_path_factory.mktemp("interactive")
    files = [str(RAW / f"{r}.mcap") for r in RUNS]
    assert main(["ingest", "-q", "--workers", "1", "--out", str(tmp / "runs"), *files]) == 0
    assert main(["energy", "-q", "--runs", str(tmp / "runs"), "--out", str(tmp / "energy")]) == 0
    params = tmp / "table1.json"
    ParameterSet.named("yu2021-table1").save(params)
    metrics = tmp / "validate" / "metrics.csv"
    validate = ["validate", "-q", "--runs", str(tmp / "runs"), "--params", str(params)]
    assert main([*validate, "--out", str(metrics), "--workers", "1"]) == 0
    report = ["report", "-q", "--runs", str(tmp / "runs"), "--energy", str(tmp / "energy")]
    report += ["--params", str(params), "--metrics", str(metrics), "--workers", "1"]
    assert main([*report, "--out", str(tmp / "out")]) == 0
    return tmp


@pytest.fixture(scope="module")
def page(real_report, tmp_path_factory):
    """The report open in one headless Chromium (closed after the module)."""
    from cdp import Browser

    with Browser(tmp_path_factory.mktemp("profile"), width=1300, height=1000) as browser:
        browser.send("Network.enable")
        browser.open((real_report / "out" / "index.html").as_uri())
        yield browser


def _draw(page, plot_id: str) -> None:
    """Scroll a plot into view and wait until the page has drawn it."""
    page.evaluate(f"document.getElementById({json.dumps(plot_id)}).scrollIntoView()")
    wait = (
        "new Promise((ok, fail) => { const el = document.getElementById(ID);"
        " const t0 = Date.now(); (function wait() {"
        " if (el.dataset.rendered === 'yes') ok(true);"
        " else if (Date.now() - t0 > LIMIT) fail('not drawn: ' + el.id);"
        " else setTimeout(wait, 20); })(); })"
    )
    page.evaluate(
        wait.replace("ID", json.dumps(plot_id)).replace("LIMIT", str(DRAW_TIMEOUT_S * 1000))
    )


def test_page_loads_offline_without_console_errors(page):
    _draw(page, f"plot-{anchor(RUNS[0])}")
    assert page.errors() == []
    urls = [
        ev["params"]["request"]["url"]
        for ev in page.events
        if ev.get("method") == "Network.requestWillBeSent"
    ]
    assert urls and all(u.startswith(("file:", "data:")) for u in urls), urls
    # plotly.js is in the page once, offline
    assert page.evaluate("typeof Plotly === 'object' && typeof Plotly.newPlot") == "function"


def test_runs_below_the_fold_wait_until_scrolled_into_view(real_report, tmp_path):
    from cdp import Browser

    with Browser(tmp_path / "profile", width=1300, height=900) as browser:
        browser.open((real_report / "out" / "index.html").as_uri())
        time.sleep(0.5)
        state = browser.evaluate(
            "[...document.querySelectorAll('div.eer-plot')].map(e => e.dataset.rendered || '')"
        )
        assert state and all(s == "" for s in state[-len(RUNS) :]), state
        assert browser.errors() == []


def test_every_run_plot_holds_its_stored_traces(page, real_report):
    for run_id in RUNS:
        plot_id = f"plot-{anchor(run_id)}"
        _draw(page, plot_id)
        traces = page.evaluate(
            f"document.getElementById({json.dumps(plot_id)}).data.map(t => ({{"
            "name: t.name, axis: t.xaxis || 'x', yaxis: t.yaxis || 'y', n: t.x.length,"
            " xmax: Math.max(...Array.from(t.x).filter(Number.isFinite)),"
            " ymax: Math.max(...Array.from(t.y).filter(Number.isFinite)),"
            " ymin: Math.min(...Array.from(t.y).filter(Number.isFinite))}))"
        )
        names = {t["name"] for t in traces}
        assert {"measured", "simulated (replay)", "simulated (predict)"} <= names, names
        assert "simulated (replay), cycle-aligned" in names
        assert all(t["n"] > 1 for t in traces), [(t["name"], t["n"]) for t in traces]
        measured = pd.read_parquet(real_report / "runs" / f"{run_id}.parquet")
        replay = pd.read_parquet(real_report / "validate" / "sim" / f"{run_id}.replay.parquet")
        # the first measured and replay traces are x [mm] (top panel): their extremes and
        # last time are the stored tables' (decimation keeps extremes; see DECODE_TOL)
        for name, table in (("measured", measured), ("simulated (replay)", replay)):
            top = next(t for t in traces if t["name"] == name and t["yaxis"] == "y")
            x_mm = table["x"].to_numpy(float) * 1e3
            span = np.nanmax(x_mm) - np.nanmin(x_mm)
            assert abs(top["ymax"] - np.nanmax(x_mm)) <= DECODE_TOL * span, (run_id, name)
            assert abs(top["ymin"] - np.nanmin(x_mm)) <= DECODE_TOL * span, (run_id, name)
            assert top["xmax"] == pytest.approx(table["t"].iloc[-1], abs=1e-6)
        # every signal panel has its measured trace
        left = [t for t in traces if t["name"] == "measured"]
        assert len(left) >= len(RUN_SIGNALS)


def test_zoom_on_one_panel_moves_every_panel_of_the_run(page, real_report):
    run_id = RUNS[1]
    plot_id = f"plot-{anchor(run_id)}"
    _draw(page, plot_id)
    window = [1.25, 2.5]  # [s]: the second cycle's extension
    axes = (
        f"(() => {{ const L = document.getElementById({json.dumps(plot_id)})._fullLayout;"
        " return Object.keys(L).filter(k => /^[xy]axis\\d*$/.test(k)).map(k => [k, L[k].range]);"
        " })()"
    )
    before = dict(page.evaluate(axes))
    ranges = page.evaluate(
        f"(async () => {{ const el = document.getElementById({json.dumps(plot_id)});"
        f" await Plotly.relayout(el, {{'xaxis3.range': {json.dumps(window)}}});"
        " await new Promise(ok => setTimeout(ok, 300));"  # the page then fits the y axes
        " const L = el._fullLayout;"
        " return Object.keys(L).filter(k => /^[xy]axis\\d*$/.test(k)).map(k => [k, L[k].range]);"
        " })()"
    )
    ranges = dict(ranges)
    xs = {k: v for k, v in ranges.items() if k.startswith("x")}
    assert len(xs) >= 2 * len(RUN_SIGNALS)
    for name, rng in xs.items():
        assert rng == pytest.approx(window), (name, rng)

    # the value axes are fitted to what is in view: together narrower than before, and
    # the top panel's still holds the window's measured x [mm]
    def spans(r):
        return sum(v[1] - v[0] for k, v in r.items() if k.startswith("yaxis"))

    assert spans(ranges) < spans(before)
    measured = pd.read_parquet(real_report / "runs" / f"{run_id}.parquet")
    inside = measured[(measured["t"] >= window[0]) & (measured["t"] <= window[1])]
    x_mm = inside["x"].to_numpy(float) * 1e3
    lo, hi = ranges["yaxis"]
    assert lo <= x_mm.min() and x_mm.max() <= hi, (lo, hi, x_mm.min(), x_mm.max())
    # the other run's plot keeps its own axis
    other = f"plot-{anchor(RUNS[0])}"
    _draw(page, other)
    full = page.evaluate(f"document.getElementById({json.dumps(other)})._fullLayout.xaxis.range")
    assert full != pytest.approx(window)


def test_campaign_figures_name_the_run_under_the_cursor(page):
    for plot_id in ("plot-energy", "plot-nrmse-1"):
        _draw(page, plot_id)
        text = page.evaluate(
            f"(() => {{ const el = document.getElementById({json.dumps(plot_id)});"
            " const i = el.data.findIndex(t => t.customdata && t.customdata.length);"
            " const cd = el.data[i].customdata;"
            " if (el.data[i].type !== 'heatmap')"
            "   Plotly.Fx.hover(el, [{curveNumber: i, pointNumber: 0}]);"
            " else find: for (let r = 0; r < cd.length; r++)"
            "   for (let c = 0; c < cd[r].length; c++)"
            "     if (/^ps/.test(cd[r][c][0])) {"
            "       Plotly.Fx.hover(el, {xval: c, yval: r}, 'xy'); break find; }"
            " const h = el.querySelector('.hoverlayer');"
            " return h ? h.textContent : ''; })()"
        )
        assert any(run_id in text for run_id in RUNS), (plot_id, text)
    assert page.errors() == []


def test_interactive_run_from_python_has_every_sample_and_one_time_axis(real_report):
    import plotly.graph_objects as go

    from pipeline.report.figures import interactive_run

    run_id = RUNS[0]
    fig = interactive_run(
        real_report / "runs" / f"{run_id}.parquet", real_report / "validate" / "sim"
    )
    assert isinstance(fig, go.Figure) and fig.layout.title.text == run_id
    measured = pd.read_parquet(real_report / "runs" / f"{run_id}.parquet")
    top = next(t for t in fig.data if t.name == "measured" and t.yaxis == "y")
    # no n_points: every sample, in display units (mm)
    assert len(top.x) == len(measured)
    np.testing.assert_allclose(top.y, measured["x"].to_numpy(float) * 1e3)
    assert "mm" in top.hovertemplate
    # one time axis: every x axis but one follows that one (plotly's "matches")
    axes = {k: fig.layout[k].matches for k in fig.layout.to_plotly_json() if k.startswith("xaxis")}
    roots = [k for k, m in axes.items() if m is None]
    assert len(axes) >= 2 * len(RUN_SIGNALS) and len(roots) == 1
    assert {m for m in axes.values() if m} == {"x" + roots[0][5:]}
    # decimated on request: fewer points, the same extremes
    small = interactive_run(
        real_report / "runs" / f"{run_id}.parquet", real_report / "validate" / "sim", n_points=500
    )
    top_small = next(t for t in small.data if t.name == "measured" and t.yaxis == "y")
    assert len(top_small.x) < len(measured) / 4
    assert np.nanmax(top_small.y) == np.nanmax(top.y) and np.nanmin(top_small.y) == np.nanmin(top.y)
