"""Render the report: one Jinja2 template to HTML, the same HTML to PDF (WeasyPrint).

Same inputs, same bytes: the HTML carries no wall-clock time (the report's
date is the last run's date), figures are PNG without a software stamp, and
the PDF gets fixed metadata (creation date = that date, no producer version)
and a fixed file identifier derived from the HTML's hash.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import jinja2

from pipeline.atomic import atomic_path, write_text

TEMPLATE = "report.html.j2"


def environment() -> jinja2.Environment:
    """The Jinja2 environment over the package's templates (autoescaping HTML)."""
    return jinja2.Environment(
        loader=jinja2.PackageLoader("pipeline.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.ChainableUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render_html(context: dict) -> str:
    """Return the report's HTML for a context built by :mod:`pipeline.report.sections`."""
    return environment().get_template(TEMPLATE).render(**context)


def write_pdf(html: str, path: str | Path, base_url: str | Path | None = None) -> None:
    """Write ``html`` as an A4 PDF to ``path``, atomically and byte-reproducibly.

    Parameters
    ----------
    html : str
        The report's HTML (its ``<meta name="dcterms.created">`` sets the PDF date).
    path : str or Path
        Output file.
    base_url : str or Path, optional
        Base for relative links (the report's folder).
    """
    import weasyprint

    identifier = hashlib.sha256(html.encode("utf-8")).hexdigest()[:32].encode("ascii")
    document = weasyprint.HTML(string=html, base_url=str(base_url) if base_url else None)
    rendered = document.render()
    with atomic_path(path) as tmp:
        rendered.write_pdf(
            tmp, pdf_identifier=identifier, uncompressed_pdf=False, finisher=_strip_producer
        )


def _strip_producer(document, pdf) -> None:
    """Drop the producer's version string so a WeasyPrint update alone changes nothing."""
    pdf.info.pop("Producer", None)


def write_report(context: dict, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``index.html`` and ``report.pdf`` into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    html = render_html(context)
    html_path, pdf_path = out_dir / "index.html", out_dir / "report.pdf"
    write_text(html_path, html)
    write_pdf(html, pdf_path, base_url=out_dir)
    return html_path, pdf_path
