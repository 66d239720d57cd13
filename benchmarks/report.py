"""Size and opening time of the interactive report (``index.html``) in headless Chromium.

Builds the report from a finished ``eer run`` (default ``data/``: ``runs/``, ``energy/``,
``fit/params.json``, ``validate/metrics.csv`` and ``validate/sim/``), then prints:

* the size of ``index.html`` (target <= 15 MB for the 36-run campaign) and of its parts
  (plotly.js, the runs' figure JSON, the rest), the points kept per trace, and the PDF's size;
* in headless Chromium, the time from navigation to the load event and to the first
  screen's plots drawn (target < 5 s), against a baseline page holding only the same
  plotly.js and one empty plot, opened in the same browser (the ratio is what carries over
  between machines);
* the time to draw one run's plot when it is scrolled into view.

Run: ``.venv/bin/python benchmarks/report.py [--data data] [--out /tmp/report-bench]
[--repeat 3]`` (``--html FILE`` measures an existing page without building).
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

#: Targets of the interactive report (2026-12-25).
MAX_HTML_BYTES = 15e6
MAX_OPEN_S = 5.0

DRAWN_JS = (
    "new Promise(ok => { (function wait() {"
    " const shown = [...document.querySelectorAll('div.eer-plot')]"
    "   .filter(e => e.getBoundingClientRect().top < innerHeight"
    "     && e.getBoundingClientRect().bottom > 0 && e.offsetParent !== null);"
    " if (shown.every(e => e.dataset.rendered === 'yes')) ok(shown.length);"
    " else setTimeout(wait, 10); })(); })"
)


def build(data: Path, out: Path) -> float:
    """Write the report of ``data`` into ``out``; return the wall time [s]."""
    from pipeline.report import build_report

    start = time.perf_counter()
    build_report(
        out,
        runs_dir=data / "runs",
        energy_dir=data / "energy",
        params_path=data / "fit" / "params.json",
        metrics_path=data / "validate" / "metrics.csv",
        workers=1,
    )
    return time.perf_counter() - start


def parts(html: str) -> dict[str, int]:
    """Bytes of plotly.js, of the runs' figure JSON and of everything else."""
    from pipeline.report.interactive import plotly_js

    total = len(html.encode("utf-8"))
    js = len(plotly_js().encode("utf-8"))
    runs = sum(
        len(m.group(1).encode("utf-8"))
        for m in re.finditer(
            r'<script type="application/json" id="spec-run-[^"]+">(.*?)</script>', html, re.S
        )
    )
    return {"total": total, "plotly.js": js, "run figures": runs, "rest": total - js - runs}


def baseline_page(folder: Path) -> Path:
    """A page with only the same plotly.js and one empty plot."""
    from pipeline.report.interactive import plotly_js

    page = folder / "baseline.html"
    page.write_text(
        "<!DOCTYPE html><html><head><meta charset='utf-8'><script>"
        + plotly_js()
        + "</script></head><body><div class='eer-plot' id='p'></div><script>"
        "Plotly.newPlot('p', [{y: [1, 2, 3]}]).then(() => "
        "{document.getElementById('p').dataset.rendered = 'yes';});</script></body></html>",
        encoding="utf-8",
    )
    return page


def open_times(browser, page: Path) -> tuple[float, float]:
    """(load event [s], first screen drawn [s]) of one fresh navigation."""
    browser.open("about:blank")
    start = time.perf_counter()
    browser.send("Page.navigate", url=page.as_uri())
    browser.wait_event("Page.loadEventFired")
    loaded = time.perf_counter() - start
    browser.evaluate(DRAWN_JS)
    return loaded, time.perf_counter() - start


def run_draw_time(browser, page: Path) -> float:
    """Seconds to draw the middle run's plot once scrolled into view."""
    browser.open(page.as_uri())
    browser.evaluate(DRAWN_JS)
    ids = browser.evaluate(
        "[...document.querySelectorAll('div.eer-plot[id^=plot-run-]')].map(e => e.id)"
    )
    target = ids[len(ids) // 2]
    start = time.perf_counter()
    browser.evaluate(
        f"document.getElementById('{target}').scrollIntoView();"
        f"new Promise(ok => {{ const el = document.getElementById('{target}');"
        " (function wait() { if (el.dataset.rendered === 'yes') ok(1); else setTimeout(wait, 10); })(); })"
    )
    return time.perf_counter() - start


def main(argv=None) -> int:
    """Build (unless ``--html``), measure and print; exit 1 when a target is missed."""
    from cdp import Browser

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--html", type=Path, default=None, help="measure this page, build nothing")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="report-bench-"))
    if args.html is None:
        out = args.out or tmp / "report"
        print(f"build: {build(args.data, out):.1f} s (workers=1)")
        html_path = out / "index.html"
        print(f"report.pdf: {(out / 'report.pdf').stat().st_size / 1e6:.2f} MB")
    else:
        html_path = args.html
    html = html_path.read_text(encoding="utf-8")
    sizes = parts(html)
    n_runs = html.count('id="spec-run-')
    from pipeline.report.interactive import points_per_trace

    print(
        f"index.html: {sizes['total'] / 1e6:.2f} MB for {n_runs} runs "
        f"(target <= {MAX_HTML_BYTES / 1e6:.0f} MB): plotly.js {sizes['plotly.js'] / 1e6:.2f} MB, "
        f"run figures {sizes['run figures'] / 1e6:.2f} MB "
        f"({sizes['run figures'] / max(1, n_runs) / 1e3:.0f} kB each), "
        f"rest {sizes['rest'] / 1e6:.2f} MB; {points_per_trace(n_runs)} points per trace"
    )
    base = baseline_page(tmp)
    with Browser(tmp / "profile", width=1300, height=1000) as browser:
        open_times(browser, base)  # warm the browser's caches for both pages alike
        rep = [open_times(browser, html_path) for _ in range(args.repeat)]
        bas = [open_times(browser, base) for _ in range(args.repeat)]
        draw = [run_draw_time(browser, html_path) for _ in range(args.repeat)]
        errors = browser.errors()
    load = statistics.median(r[0] for r in rep)
    shown = statistics.median(r[1] for r in rep)
    b_shown = statistics.median(b[1] for b in bas)
    print(
        f"Chromium: load event {load:.2f} s, first screen drawn {shown:.2f} s "
        f"(target < {MAX_OPEN_S:.0f} s); baseline (plotly.js alone) {b_shown:.2f} s, "
        f"ratio {shown / b_shown:.2f}; one run's plot drawn on scrolling "
        f"{statistics.median(draw):.2f} s (medians of {args.repeat})"
    )
    if errors:
        print("console errors:", *errors, sep="\n  ")
    ok = sizes["total"] <= MAX_HTML_BYTES and shown < MAX_OPEN_S and not errors
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
