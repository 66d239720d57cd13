"""Render the report: one Jinja2 template to HTML twice, and the static one to PDF (WeasyPrint).

``index.html`` is the interactive rendering (plotly.js inlined once, each figure a
``<div>`` and its JSON, drawn when it scrolls into view); the PDF is WeasyPrint's
rendering of the same template and context with the static PNG figures.

Same inputs, same bytes: the HTML carries no wall-clock time (the report's
date is the last run's date) and no random id (every plot's id is its section's),
figures are PNG without a software stamp, and the PDF gets fixed metadata
(creation date = that date, no producer version) and a fixed file identifier
derived from its HTML's hash.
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


def render_html(context: dict, interactive: bool = False) -> str:
    """Return the report's HTML for a context built by :mod:`pipeline.report.sections`.

    Parameters
    ----------
    context : dict
        From :func:`pipeline.report.build_context`.
    interactive : bool
        The page with plotly figures (``index.html``), else the static one (the PDF's).
    """
    extra = {"interactive": interactive}
    if interactive:
        from pipeline.report import interactive as ia

        extra.update(
            plotly_js=ia.plotly_js(),
            plotly_template=ia.template_json(),
            plotly_config=ia.config_json(),
        )
    from pipeline.report.sections import FIG11_CAPTION

    return (
        environment().get_template(TEMPLATE).render(**context, **extra, fig11_caption=FIG11_CAPTION)
    )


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
    html_path, pdf_path = out_dir / "index.html", out_dir / "report.pdf"
    write_text(html_path, render_html(context, interactive=True))
    write_pdf(render_html(context), pdf_path, base_url=out_dir)
    return html_path, pdf_path
