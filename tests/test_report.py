"""Tests of ``eer report``: PDF sections, offline HTML, decodable images, Chromium render,
byte-reproducibility, graceful degradation, data-quality notes.

The report is built once (module fixture) from four real runs of the sample campaign,
ingested and run through ``eer energy`` here, plus a params.json and a metrics.csv the
test writes itself (values chosen here, so the expected cells are known) and stored
simulated traces for two runs (the measured table with a known offset, so the residual
panel has a known content without running the model).
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cdp import HEADLESS_FLAGS, chromium_path
from PIL import Image

from pipeline.cli import main
from pipeline.report.campaign import anchor

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
#: Four runs spanning the factorial's corners and middle.
RUNS = ("ps5_pb0.5_vt2", "ps6_pb1.0_vt4", "ps6_pb1.5_vt3", "ps7_pb1.5_vt5")
HOLDOUT = ("ps6_pb1.0_vt4",)
#: A run listed in runs.csv that failed to read (no Parquet file), with its reason.
FAILED_RUN, FAILED_REASON = "ps9_broken", "file ends inside a chunk (truncated MCAP)"
#: Offset of the stored "simulated" p_a against the measurement [Pa] (0.1 bar).
SIM_OFFSET_PA = 1.0e4
#: A4 in PDF points (210 x 297 mm); WeasyPrint rounds to 1e-3 pt.
A4_PT = (595.276, 841.89)
A4_TOL_PT = 0.5
#: A screenshot counts as non-blank when more than this fraction of its pixels is not
#: background (the report's headings, tables and TOC cover far more than 2 % of the top).
MIN_INK_FRACTION = 0.02
SECTION_TITLES = (
    "1. Summary",
    "2. Fitted parameters",
    "3. Energy and efficiency",
    "4. Model validation across the campaign",
    "5. Runs",
    "6. Methods",
)
PARAM_NAMES = ("h_a", "h_b", "f_s")


def _params_doc() -> dict:
    return {
        "schema": "eer-params/1",
        "name": "eer-fit",
        "parameters": {
            "h_a": {
                "value": 42.0,
                "stderr": 4.2,
                "unit": "W/(m^2 K)",
                "vary": True,
                "stderr_method": "acf-ess",
                "at_bound": False,
            },
            "h_b": {
                "value": 300.0,
                "stderr": 250.0,
                "unit": "W/(m^2 K)",
                "vary": True,
                "stderr_method": "run-bootstrap",
                "at_bound": True,
            },
            "f_s": {
                "value": 120.0,
                "stderr": 6.0,
                "unit": "N",
                "vary": True,
                "stderr_method": "acf-ess",
                "at_bound": False,
            },
            "M": {"value": 30.0, "unit": "kg", "vary": False, "stderr": None},
        },
        "fit": {
            "status": "success",
            "success": True,
            "message": "converged",
            "chisqr": 123.4,
            "redchi": 1.234,
            "aic": -50.0,
            "bic": -40.0,
            "nfev": 77,
        },
        "correlation": {
            "names": list(PARAM_NAMES),
            "matrix": [[1.0, 0.97, -0.2], [0.97, 1.0, 0.1], [-0.2, 0.1, 1.0]],
        },
        "flags": [
            {"parameter": "h_b", "reason": "rel_stderr", "rel_stderr": 0.83},
            {"parameter": "h_a", "reason": "correlation", "with": "h_b", "corr": 0.97},
        ],
        "runs": {"fit": [r for r in RUNS if r not in HOLDOUT], "holdout": list(HOLDOUT)},
        "software_version": "0.1.0",
    }


def _metrics_frame() -> pd.DataFrame:
    rows = []
    for i, run_id in enumerate(RUNS):
        for mode, scale in (("replay", 1.0), ("predict", 3.0)):
            rows.append(
                {
                    "run_id": run_id,
                    "mode": mode,
                    "split": "holdout" if run_id in HOLDOUT else "fit",
                    "nrmse_x": 0.005 * scale + 0.001 * i,
                    "nrmse_p_a": 0.015 * scale,
                    "nrmse_p_b": 0.006 * scale,
                    "nrmse_p_t": 0.004 * scale,
                    "nrmse_cyc_x": 0.004 * scale,
                    "nrmse_cyc_p_a": 0.01 * scale,
                    "nrmse_cyc_p_b": 0.005 * scale,
                    "nrmse_cyc_p_t": 0.003 * scale,
                    "t_3cycles_err_pct": 0.5 * scale - i * 0.3,
                    "cycles_to_setting_sim": 4 + i % 2,
                    "cycles_to_setting_exp": 4,
                    "p_t_end_err_bar": 0.02 * scale,
                    "efficiency_exp": 0.40,
                    "efficiency_sim": 0.41,
                    "status": "ok",
                    "error": "",
                }
            )
    return pd.DataFrame(rows)


def _build(tmp: Path, out: Path, workers: int = 2) -> None:
    argv = [
        "report",
        "-q",
        "--runs",
        str(tmp / "runs"),
        "--energy",
        str(tmp / "energy"),
        "--params",
        str(tmp / "fit" / "params.json"),
        "--metrics",
        str(tmp / "validate" / "metrics.csv"),
        "--no-simulate",
        "--workers",
        str(workers),
        "--out",
        str(out),
    ]
    assert main(argv) == 1  # the report is written, and lists FAILED_RUN: exit status 1


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    """Ingest + energy of four real runs, a written params.json, metrics.csv and sim traces."""
    tmp = tmp_path_factory.mktemp("report_campaign")
    files = [str(RAW / f"{r}.mcap") for r in RUNS]
    assert main(["ingest", "-q", "--workers", "1", "--out", str(tmp / "runs"), *files]) == 0
    runs_csv = tmp / "runs" / "runs.csv"
    runs = pd.read_csv(runs_csv)
    failed = {c: np.nan for c in runs.columns}
    failed.update(
        run_id=FAILED_RUN, status="failed", error=FAILED_REASON, source="raw_data/ps9_broken.mcap"
    )
    pd.concat([runs, pd.DataFrame([failed])]).to_csv(runs_csv, index=False)
    assert main(["energy", "-q", "--runs", str(tmp / "runs"), "--out", str(tmp / "energy")]) == 0
    (tmp / "fit").mkdir()
    (tmp / "fit" / "params.json").write_text(json.dumps(_params_doc()), encoding="utf-8")
    (tmp / "validate" / "sim").mkdir(parents=True)
    _metrics_frame().to_csv(tmp / "validate" / "metrics.csv", index=False)
    for run_id in RUNS[:2]:
        sim = pd.read_parquet(tmp / "runs" / f"{run_id}.parquet")
        sim["p_a"] = sim["p_a"] + SIM_OFFSET_PA
        sim.to_parquet(tmp / "validate" / "sim" / f"{run_id}.replay.parquet")
    return tmp


@pytest.fixture(scope="module")
def report(campaign) -> Path:
    out = campaign / "report"
    _build(campaign, out)
    return out


def _pdf(report: Path):
    from pypdf import PdfReader

    return PdfReader(report / "report.pdf")


def _outline(reader) -> dict[str, list[str]]:
    """Every bookmark title -> the titles of its children (the PDF's heading tree)."""
    tree: dict[str, list[str]] = {}

    def walk(items):
        last = None
        for item in items:
            if isinstance(item, list):
                tree[last] = [i.title for i in item if not isinstance(i, list)]
                walk(item)
            else:
                last = item.title
                tree.setdefault(last, [])

    walk(reader.outline)
    return tree


def test_pdf_opens_is_a4_numbered_with_sections_and_one_per_run(report):
    reader = _pdf(report)
    n = len(reader.pages)
    assert n >= len(SECTION_TITLES) + len(RUNS)
    for page in reader.pages:
        w, h = float(page.mediabox.width), float(page.mediabox.height)
        assert abs(w - A4_PT[0]) < A4_TOL_PT and abs(h - A4_PT[1]) < A4_TOL_PT
    texts = [page.extract_text() for page in reader.pages]
    for i, t in enumerate(texts, start=1):
        assert f"page {i} of {n}" in t
    outline = _outline(reader)
    for title in SECTION_TITLES:
        assert title in outline, (title, list(outline))
    # the runs' headings are the children of "5. Runs", one per run, failed one included
    assert sorted(outline["5. Runs"]) == sorted([*RUNS, FAILED_RUN])
    # the table of contents gives each run's page, and that page starts with the run
    toc = reader.pages[0].extract_text(extraction_mode="layout")
    assert re.search(r"1\. Summary\s*\.{5,}\s*\d+", toc)
    for run_id in RUNS:
        m = re.search(rf"{re.escape(run_id)}\s+(\d+)", toc)
        assert m, run_id
        page = int(m.group(1)) - 1
        assert re.search(rf"^\s*{re.escape(run_id)}\s*$", texts[page], re.M), run_id
        # its figure sits on the same page as its heading (not pushed or split)
        content = reader.pages[page].get_contents().get_data()
        assert len(re.findall(rb"/\S+ Do\b", content)) == 1, run_id


def test_pdf_runs_heading_shares_its_page_with_the_first_run(report):
    reader = _pdf(report)
    texts = [page.extract_text() for page in reader.pages]
    heading = [i for i, t in enumerate(texts) if re.search(r"^\s*5\. Runs\s*$", t, re.M)]
    assert len(heading) == 1, heading
    page = texts[heading[0]]
    # the HTML-only sentences are not in the PDF; the first run starts on this page
    assert "Click a run" not in "\n".join(texts) and "scrolls into view" not in page
    first = RUNS[0]  # runs follow the operating points: 5 bar, 0.5 bar, 2 L comes first
    assert re.search(rf"^\s*{re.escape(first)}\s*$", page, re.M), page[:300]
    content = reader.pages[heading[0]].get_contents().get_data()
    assert len(re.findall(rb"/\S+ Do\b", content)) == 1  # and its figure


def test_pdf_content_summary_params_failed_runs(report):
    text = "\n".join(p.extract_text() for p in _pdf(report).pages)
    assert FAILED_RUN in text and FAILED_REASON in text
    assert "imust-eer-1" in text
    assert "h_b: relative standard error 83%" in text
    assert "h_a: correlated +0.970 with h_b" in text
    # the summary's NRMSE table, row by row, worked out by hand from _metrics_frame:
    # fit runs i = 0, 2, 3 and held-out i = 1; replay x = 0.5 + 0.1 i %, p_a 1.5 %, p_b
    # 0.6 %, p_t 0.4 %, cyc x/p_a/p_b/p_t 0.4/1.0/0.5/0.3 %, |t3 err| = |0.5 - 0.3 i| %;
    # predict three times those (t3 err 1.5 - 0.3 i); cycles to setting right where
    # 4 + i % 2 == 4: fit runs 2 of 3, the held-out one 0 of 1
    rows = [
        "replay fit 3 median 0.70 1.50 0.60 0.40 0.40 1.00 0.50 0.30 0.40 2 of 3",
        "replay fit 3 mean 0.67 1.50 0.60 0.40 0.40 1.00 0.50 0.30 0.33",
        "replay holdout 1 median 0.60 1.50 0.60 0.40 0.40 1.00 0.50 0.30 0.20 0 of 1",
        "replay holdout 1 mean 0.60 1.50 0.60 0.40 0.40 1.00 0.50 0.30 0.20",
        "predict fit 3 median 1.70 4.50 1.80 1.20 1.20 3.00 1.50 0.90 0.90 2 of 3",
        "predict fit 3 mean 1.67 4.50 1.80 1.20 1.20 3.00 1.50 0.90 1.00",
        "predict holdout 1 median 1.60 4.50 1.80 1.20 1.20 3.00 1.50 0.90 1.20 0 of 1",
        "predict holdout 1 mean 1.60 4.50 1.80 1.20 1.20 3.00 1.50 0.90 1.20",
    ]
    lines = [" ".join(line.split()) for line in text.splitlines()]
    first = lines.index(rows[0])
    assert lines[first : first + len(rows)] == rows


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []
        self.ids: list[str] = []
        self.details: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        for key in ("src", "href", "srcset", "data", "poster", "action"):
            if key in a:
                self.refs.append((tag, key, a[key] or ""))
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "details":
            self.details.append(a.get("id", ""))


def _parse(report: Path) -> tuple[str, _Refs]:
    html = (report / "index.html").read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(html)
    return html, parser


def test_html_has_no_external_references_and_every_image_decodes(report):
    html, p = _parse(report)
    assert "link" not in p.tags and "iframe" not in p.tags
    # scripts are inline: plotly.js once, the page's loader, and one JSON per figure
    assert not [v for tag, key, v in p.refs if tag == "script"]
    assert html.count("<script>") == 2
    from pipeline.report.interactive import plotly_js

    bundle = plotly_js()
    assert html.count(bundle) == 1  # plotly.js inlined once
    # no stylesheet or resource reference outside plotly.js (whose SVG code has url(#id))
    assert not re.search(r"@import|url\(", html.replace(bundle, ""))
    images = [v for tag, key, v in p.refs if tag == "img"]
    # static figures left in the HTML: the timing scatter, the campaign tank-pressure
    # figure and the energy step's tank figure (Fig. 11, heat maps, runs are interactive)
    assert len(images) >= 3
    for tag, key, value in p.refs:
        assert not re.match(r"(?i)\s*(https?:|//|ftp:|file:)", value), (tag, key, value[:80])
        if tag == "img":
            assert value.startswith("data:image/png;base64,"), value[:40]
            try:
                raw = base64.b64decode(value.split(",", 1)[1], validate=True)
            except binascii.Error as exc:  # pragma: no cover - failure path
                pytest.fail(f"image not base64: {exc}")
            img = Image.open(io.BytesIO(raw))
            img.load()
            assert img.width > 100 and img.height > 100
        elif tag == "a":
            assert value.startswith("#") or not re.match(r"[a-z]+:", value), value


def test_html_toc_anchors_and_collapsible_runs(report):
    _, p = _parse(report)
    links = {v[1:] for tag, key, v in p.refs if tag == "a" and v.startswith("#")}
    assert {"summary", "parameters", "energy", "validation", "runs", "methods"} <= links
    assert len(p.details) == len(RUNS) + 1
    for run_anchor in p.details:
        assert run_anchor in links and p.ids.count(run_anchor) == 1
    assert anchor("ps6_pb1.0_vt4") in p.details
    # every run that has a table gets its plot: a div and its JSON, on ids of its anchor
    for run_id in RUNS:
        assert p.ids.count(f"plot-{anchor(run_id)}") == 1
        assert p.ids.count(f"spec-{anchor(run_id)}") == 1
    assert f"plot-{anchor(FAILED_RUN)}" not in p.ids
    # the campaign figures: correlation matrix, Fig. 11, four NRMSE heat maps
    assert {"plot-correlation", "plot-energy", *(f"plot-nrmse-{i}" for i in range(1, 5))} <= set(
        p.ids
    )


def test_same_inputs_same_bytes(campaign, report):
    # built serially this time (the fixture used two worker processes): same bytes too
    again = campaign / "report_again"
    _build(campaign, again, workers=1)
    for name in ("index.html", "report.pdf"):
        assert (again / name).read_bytes() == (report / name).read_bytes(), name


def test_html_renders_in_headless_chromium(report, tmp_path):
    chromium = chromium_path()
    assert chromium, "chromium is not installed (apt-get install -y chromium)"
    shot = tmp_path / "shot.png"
    cmd = [
        chromium,
        *HEADLESS_FLAGS,
        f"--user-data-dir={tmp_path / 'profile'}",
        "--hide-scrollbars",
        f"--screenshot={shot}",
        "--window-size=1200,1600",
        (report / "index.html").as_uri(),
    ]
    subprocess.run(cmd, check=True, timeout=60, capture_output=True)
    img = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert img.shape == (1600, 1200)
    ink = (img < 200).mean()
    assert ink > MIN_INK_FRACTION, ink


def test_missing_inputs_give_notes_not_a_crash(campaign, tmp_path):
    # one run table and nothing else: no runs.csv, energy, params or metrics
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copy(campaign / "runs" / f"{RUNS[0]}.parquet", runs)
    out = tmp_path / "bare"
    assert (
        main(
            [
                "report",
                "-q",
                "--runs",
                str(runs),
                "--energy",
                str(tmp_path / "none"),
                "--params",
                str(tmp_path / "none.json"),
                "--metrics",
                str(tmp_path / "none.csv"),
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "Run list not available" in html and "runs.csv does not exist" in html
    assert "No fitted parameters" in html and "none.json" in html
    assert "Validation metrics not available" in html
    assert "Per-run energy not available" in html
    assert html.count("<details") == 1 and f'id="{anchor(RUNS[0])}"' in html
    assert "imust-eer-1" in html  # rig and date still come from the run file's metadata
    assert (out / "report.pdf").read_bytes().startswith(b"%PDF-")


def test_quality_notes_report_gaps_dropped_and_saturated_samples():
    from pipeline.report.run_page import quality_notes

    p_amb = 101_000.0
    data = pd.DataFrame(
        {
            "t": np.arange(10) * 1e-3,
            "p_a": np.full(10, p_amb + 5e5),
            "p_t": np.full(10, p_amb + 2e5),
            "x": np.zeros(10),
        }
    )
    data.loc[3:5, "p_a"] = p_amb + 1.0e6  # full scale of the 0-1 MPa gauge sensor
    data.loc[7, "x"] = np.nan
    meta = {
        "ambient_pressure_pa": str(p_amb),
        "_ingest": {
            "gaps": [{"channel": "x", "t_start": 0.007, "t_end": 0.008, "n_missing": 1}],
            "warnings": ["p_t: value above range"],
        },
    }
    notes = quality_notes(data, meta, {})
    assert "gap in x: 0.007 s to 0.008 s (1 samples)" in notes
    assert "warning: p_t: value above range" in notes
    assert any(n.startswith("p_a: 3 samples at the sensor's full scale") for n in notes)
    assert not any(n.startswith("p_t:") and "saturated" in n for n in notes)
    assert quality_notes(data.assign(p_a=p_amb), {"ambient_pressure_pa": str(p_amb)}, {}) == [
        "x: 1 missing samples"
    ]


def test_factorial_grid_places_values_and_marks_holdout():
    from pipeline.report.campaign import factorial_grid

    op = pd.DataFrame(
        {
            "run_id": ["a", "b", "c"],
            "supply_pressure_bar": [5.0, 5.0, 6.0],
            "critical_pressure_bar": [0.5, 0.5, 1.0],
            "tank_volume_l": [2.0, 3.0, 2.0],
        }
    )
    grid, mask = factorial_grid(op, pd.Series({"a": 1.0, "c": 3.0}), {"c": "holdout"})
    assert list(grid.index) == ["5 / 0.5", "6 / 1"] and list(grid.columns) == ["2", "3"]
    assert grid.loc["5 / 0.5", "2"] == 1.0 and np.isnan(grid.loc["5 / 0.5", "3"])
    assert grid.loc["6 / 1", "2"] == 3.0 and np.isnan(grid.loc["6 / 1", "3"])
    assert mask.to_numpy().tolist() == [[False, False], [True, False]]


def test_residual_of_stored_trace_is_its_offset():
    from pipeline.report.figures import residual

    t = np.arange(0.0, 1.0, 1e-3)
    meas = np.sin(t)
    meas[10] = np.nan
    r = residual(t, meas, t, np.sin(t) + 0.1)
    assert np.isnan(r[10])
    np.testing.assert_allclose(np.delete(r, 10), 0.1, atol=1e-12)


def test_run_without_stored_traces_is_drawn_measured_only_with_no_model_code(campaign, tmp_path):
    # the report reads what eer validate stored and never simulates: a run without
    # stored traces says so, and building the report loads no model or validate code
    out = tmp_path / "out"
    code = (
        "import sys\n"
        "from pipeline.report import build_report\n"
        f"build_report({str(out)!r}, runs_dir={str(campaign / 'runs')!r},"
        f" energy_dir={str(campaign / 'energy')!r},"
        f" params_path={str(campaign / 'fit' / 'params.json')!r},"
        f" metrics_path={str(campaign / 'validate' / 'metrics.csv')!r}, workers=1)\n"
        "loaded = sorted(m for m in sys.modules if m.startswith(('pipeline.model',"
        " 'pipeline.validate')) or m == 'numba')\n"
        "print('LOADED', loaded)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "LOADED []" in done.stdout, done.stdout
    html = (out / "index.html").read_text(encoding="utf-8")
    # RUNS[2:] have no stored traces in the fixture; RUNS[:2] have replay only
    sim_dir = campaign / "validate" / "sim"
    assert html.count(f"no simulated traces stored for this run in {sim_dir}") == 2
    assert html.count(f"no stored predict trace in {sim_dir}") == 2


def test_unusable_inputs_are_named_in_notes(tmp_path):
    from pipeline.report.inputs import load_inputs

    (tmp_path / "energy").mkdir()
    (tmp_path / "energy" / "energy_runs.csv").write_text("run_id,E_rec_J\na,1\n")
    (tmp_path / "params.json").write_text("{not json")
    (tmp_path / "metrics.csv").write_text("run_id,nrmse_x\na,0.1\n")
    inputs = load_inputs(
        tmp_path / "runs", tmp_path / "energy", tmp_path / "params.json", tmp_path / "metrics.csv"
    )
    assert inputs.energy_runs is None and inputs.params is None and inputs.metrics is None
    assert any("energy_runs.csv lacks column(s) efficiency" in n for n in inputs.notes["energy"])
    assert any("params.json" in n and "not usable" in n for n in inputs.notes["parameters"])
    assert any("metrics.csv lacks column(s) mode" in n for n in inputs.notes["validation"])
    assert inputs.run_ids() == []


def test_failed_runs_lists_each_step_once_with_its_reason(tmp_path):
    from pipeline.report.inputs import ReportInputs
    from pipeline.report.sections import failed_runs

    inputs = ReportInputs(tmp_path, tmp_path, tmp_path / "p.json", tmp_path / "m.csv")
    inputs.runs = pd.DataFrame(
        {
            "run_id": ["a", "b", "c"],
            "status": ["ok", "failed", "ok"],
            "error": [np.nan, "bad chunk", np.nan],
        }
    )
    inputs.energy_runs = pd.DataFrame(
        {
            "run_id": ["a", "b", "c"],
            "efficiency": [0.4, np.nan, 0.3],
            "status": ["failed", "failed", "ok"],
            "message": ["no flow sensor", "not read", ""],
        }
    )
    inputs.metrics = pd.DataFrame(
        {"run_id": ["c"], "mode": ["predict"], "status": ["failed"], "error": ["c: solver stalled"]}
    )
    inputs.params = {"parameters": {}, "fit": {"success": False, "message": "no convergence"}}
    rows = failed_runs(inputs).rows
    assert rows == [
        ["b", "ingest", "bad chunk"],
        ["a", "energy", "no flow sensor"],
        ["(all)", "fit", "no convergence"],
        ["c", "validate (predict)", "c: solver stalled"],
    ]


def test_fit_stopped_at_its_budget_is_not_a_failed_step_but_said_in_the_summary(tmp_path):
    """A fit stopped by ``max_nfev`` wrote its best point and the later steps used it:
    the summary says it did not converge; the failure table does not list it. A fit
    that failed (any other status) still is listed."""
    from pipeline.report.inputs import ReportInputs
    from pipeline.report.sections import failed_runs, summary_section

    inputs = ReportInputs(tmp_path, tmp_path, tmp_path / "p.json", tmp_path / "m.csv")
    fit = {
        "success": False,
        "status": "stopped-at-nfev-limit",
        "message": "Fit aborted: number of function evaluations > 12",
        "redchi": 0.1226,
        "nfev": 12,
    }
    inputs.params = {"parameters": {}, "fit": fit}
    op = pd.DataFrame(
        {
            "run_id": ["a"],
            "supply_pressure_bar": [6.0],
            "critical_pressure_bar": [1.0],
            "tank_volume_l": [4.0],
            "load_mass_kg": [30.0],
            "recovery": [True],
        }
    )
    assert failed_runs(inputs).rows == []
    head = dict(summary_section(inputs, {}, op, "0.0")["headline"])
    assert "NOT converged: stopped at the evaluation limit" in head["Fit quality"]
    assert "usable" in head["Fit quality"]
    inputs.params = {"parameters": {}, "fit": {**fit, "status": "failed"}}
    assert failed_runs(inputs).rows == [["(all)", "fit", fit["message"]]]
    head = dict(summary_section(inputs, {}, op, "0.0")["headline"])
    assert "NOT successful" in head["Fit quality"]


def test_the_parameter_groups_say_why_a_parameter_is_not_identified():
    from pipeline.report.trust_section import parameter_groups, short_reason

    why = ("profile rises on both sides; widened to its Wald interval; its optimum moves by "
           "3 (z = 4) when the weight of signal x x4: widened by that; it compensates a model "
           "error")
    assert short_reason(why, True) == "profile rises on both sides"
    assert short_reason(why, False).startswith("it compensates a model error")
    assert short_reason("the 95 % interval reaches the lower bound (1); widened", False) == (
        "the 95 % interval reaches the lower bound (1)")
    params = {"fit": {"free": ["h_a"]}, "parameters": {
        "h_a": {"value": 2.0, "ci95": [1.0, 3.0], "source": "fit", "identified": False,
                "reason": why, "unit": "W/(m^2 K)"},
        "g_pa": {"value": 0.006, "ci95": [0.004, 0.008], "source": "direct", "identified": True,
                 "reason": "measured directly on 27 fit runs", "unit": "-"},
        "R": {"value": 287.0, "ci95": [287.0, 287.0], "source": "held", "identified": False,
              "reason": "held at the start set's value (not fitted, not measured)"},
        "u_s": {"value": 0.01, "ci95": [0.01, 0.01], "source": "held", "identified": False,
                "reason": "held at the start set's value (not fitted, not measured)"},
    }}
    groups = {g["title"].split(" ")[0]: g for g in parameter_groups(params)}
    assert {k: g["n"] for k, g in groups.items()} == {"Measured": 1, "Fitted": 1, "Held": 1}
