"""Validation reports: one self-contained interactive HTML page and an A4 PDF from one template.

``build_report`` reads the stored results of the other steps
(:mod:`pipeline.report.inputs`; the simulated traces ``eer validate`` stored, never a
simulation of its own), builds every section (:mod:`pipeline.report.sections`, one
function per section; :mod:`pipeline.report.run_page` per run), each figure static
(:mod:`pipeline.report.figures`, for the PDF) and interactive
(:mod:`pipeline.report.interactive`, for the HTML), and writes ``index.html`` and
``report.pdf`` (:mod:`pipeline.report.render`). Missing inputs become notes in the report.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.lazy import exports
from pipeline.paths import DEFAULT

if TYPE_CHECKING:
    from pipeline.report.inputs import ReportInputs

#: the stored results' reader, imported on first use (pipeline.lazy): ``eer report
#: --help`` loads no pandas
_LAZY = {"ReportInputs": "pipeline.report.inputs", "load_inputs": "pipeline.report.inputs"}

__all__ = ["ReportInputs", "build_context", "build_report", "load_inputs"]

__getattr__, __dir__ = exports(__name__, _LAZY)


def _w3c_date(date: str) -> str | None:
    """An ISO 8601 date as WeasyPrint's W3C date for the PDF, or None."""
    import datetime as dt

    try:
        parsed = dt.datetime.fromisoformat(date)
    except (TypeError, ValueError):
        return None
    if parsed.tzinfo is None:
        parsed = parsed.replace(tzinfo=dt.UTC)
    return parsed.isoformat(timespec="seconds")


def default_docs_dir() -> Path | None:
    """The project's ``docs/`` folder when running from a source checkout, else None."""
    docs = Path(__file__).resolve().parents[2] / "docs"
    return docs if docs.is_dir() else None


def build_context(
    inputs: ReportInputs,
    *,
    out_dir: str | Path | None = None,
    sim_dir: str | Path | None = None,
    docs_dir: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = True,
    design_dir: str | Path | None = None,
    next_dir: str | Path | None = None,
) -> dict:
    """Build the template context of a report.

    Parameters
    ----------
    inputs : ReportInputs
        The stored results (see :func:`load_inputs`).
    out_dir : str or Path, optional
        Where the report goes (links to ``docs/`` are made relative to it).
    sim_dir : str or Path, optional
        Simulated traces stored by ``eer validate``; default ``sim/`` beside
        ``metrics.csv``. A run without them shows its measured signals only.
    docs_dir : str or Path, optional
        The project's documentation folder; default :func:`default_docs_dir`.
    workers : int, optional
        Processes for the per-run sections (default: the number of cores).
    scheduler : str, optional
        Dask scheduler address for the per-run sections (``pipeline.parallel``).
    quiet : bool
        No progress bar.
    design_dir : str or Path, optional
        Output folder of ``eer design``: a design section when it holds one.
    next_dir : str or Path, optional
        Output folder of ``eer next``: a section when it holds next.json.
    """
    from pipeline import __version__
    from pipeline.parallel import map_runs
    from pipeline.report import campaign as cmp
    from pipeline.report import interactive as ia
    from pipeline.report import run_page
    from pipeline.report import sections as sec
    from pipeline.report.next_section import next_section
    from pipeline.report.trust_section import trust_section

    metas = cmp.run_metas(inputs)
    op = cmp.operating_points(inputs, metas)
    split = cmp.splits(inputs)
    sim_dir = Path(sim_dir) if sim_dir else inputs.metrics_path.parent / "sim"
    summary = sec.summary_section(inputs, metas, op, __version__)
    op_rows = {r["run_id"]: r for r in op.to_dict("records")}
    n_points = ia.points_per_trace(len(op_rows))
    tasks = [
        (inputs, rid, op_rows[rid], metas.get(rid, {}), split.get(rid), sim_dir, n_points)
        for rid in op_rows
    ]
    runs = map_runs(
        run_page.run_section_task,
        tasks,
        workers=workers,
        scheduler=scheduler,
        description="report: runs",
        quiet=quiet,
    )
    docs = Path(docs_dir) if docs_dir else default_docs_dir()
    return {
        "title": "EER validation report",
        "subtitle": f"Campaign {summary['campaign']} ({len(runs)} runs) on {summary['rigs']}, "
        f"recorded {summary['dates']}; eer-pipeline {__version__}",
        "version": __version__,
        "report_date_w3c": _w3c_date(summary["report_date"]),
        "summary": summary,
        "has_runs": inputs.runs is not None,
        "has_params": inputs.params is not None,
        "has_metrics": inputs.metrics is not None,
        "parameters": sec.parameters_section(inputs),
        "trust": trust_section(inputs.params, inputs.params_path, inputs.identify),
        "energy": sec.energy_section(inputs, op),
        "validation": sec.validation_section(inputs, op),
        "runs": runs,
        "methods": sec.methods_section(docs, Path(out_dir) if out_dir else None),
        "design": sec.design_section(design_dir),  # eer design hook
        "next": next_section(next_dir),
    }


def build_report(
    out_dir: str | Path = DEFAULT.reports,
    *,
    runs_dir: str | Path = DEFAULT.runs,
    energy_dir: str | Path = DEFAULT.energy,
    params_path: str | Path = DEFAULT.params,
    metrics_path: str | Path = DEFAULT.metrics_csv,
    sim_dir: str | Path | None = None,
    docs_dir: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = True,
    design_dir: str | Path | None = None,
    next_dir: str | Path | None = None,
    inputs=None,
) -> tuple[Path, Path]:
    """Read the stored results and write ``out_dir/index.html`` and ``out_dir/report.pdf``.

    Parameters are the folders and files of the other steps' outputs; see
    :func:`load_inputs` and :func:`build_context`. ``inputs``, a ``ReportInputs``
    already read by :func:`load_inputs`, replaces ``runs_dir``, ``energy_dir``,
    ``params_path`` and ``metrics_path`` (the CLI reads them once for the report and
    its exit status).

    Returns
    -------
    (Path, Path)
        The HTML and PDF files written.
    """
    from pipeline.report.inputs import load_inputs
    from pipeline.report.render import write_report

    if inputs is None:
        inputs = load_inputs(runs_dir, energy_dir, params_path, metrics_path)
    context = build_context(
        inputs,
        out_dir=out_dir,
        sim_dir=sim_dir,
        docs_dir=docs_dir,
        workers=workers,
        scheduler=scheduler,
        quiet=quiet,
        design_dir=design_dir,
        next_dir=next_dir,
    )
    return write_report(context, out_dir)
