"""Plain tables for the template: header strings and rows of formatted cells.

Numbers are formatted here, once, so the HTML and the PDF (rendered from the
same HTML) print the same digits; the number/NaN rule itself is
:mod:`pipeline.formatting`'s (``num`` is its ``fmt_num``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from pipeline.formatting import MISSING, is_missing, is_number
from pipeline.formatting import fmt_num as num

__all__ = ["MISSING", "Table", "frame_table", "is_number", "num", "num_u", "text"]


@dataclass
class Table:
    """A table ready to render.

    Attributes
    ----------
    columns : list of str
        Header cells.
    rows : list of list of str
        Body cells, already formatted.
    row_classes : list of str
        CSS class per row (``""`` for none), e.g. ``holdout`` or ``failed``.
    """

    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    row_classes: list[str] = field(default_factory=list)

    def add(self, cells: list[str], css: str = "") -> None:
        """Append a row."""
        self.rows.append(cells)
        self.row_classes.append(css)

    def __len__(self) -> int:
        return len(self.rows)


def num_u(value, u, fmt: str = ".3g", scale: float = 1.0) -> str:
    """Format ``value ± u`` (the uncertainty with the same format)."""
    text = num(value, fmt, scale)
    if is_number(value) and is_number(u):
        text += f" ± {format(float(u) * scale, fmt)}"
    return text


def text(value) -> str:
    """A cell for any value: bools as yes/no, NaN/None as :data:`MISSING`."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if is_missing(value):
        return MISSING
    if isinstance(value, float):
        return num(value, ".4g")
    return str(value)


def frame_table(frame: pd.DataFrame, formats: dict[str, str] | None = None) -> Table:
    """Render every column of ``frame`` (numbers with ``formats[col]`` or 4 digits)."""
    formats = formats or {}
    table = Table([str(c) for c in frame.columns])
    for _, row in frame.iterrows():
        table.add([num(row[c], formats[c]) if c in formats else text(row[c]) for c in frame])
    return table
