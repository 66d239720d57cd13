"""CSV logs of other benches: any delimiter, decimal comma, named columns.

Unlike the bench's own export (``csv_reader``), the columns are whatever the
lab's logger wrote (``Zeit [s];Druck Kammer A [bar];...``); the profile's
``csv:`` section says how the file is written (what it leaves out is found:
:mod:`pipeline.ingest.csv_text`) and its ``signals:`` which column feeds which
signal. Every column is read: numbers, ISO 8601 times, or text (a comment
column). An empty field is a dropped sample (NaN, reported as a gap); a cell
that is not a number is kept as the channel's ``bad`` cell, and refused by row
and column only if a profile maps that column.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import InputError
from pipeline.ingest import csv_text
from pipeline.ingest.log_file import LogChannel, LogFile

_UNIT = re.compile(r"[\[(]\s*([^\])]+?)\s*[\])]\s*$|\s/\s*(\S+)\s*$")
#: How a message names each CSV option: the profile's keys (``eer ingest``).
PROFILE_KEYS = {k: f"csv.{k}" for k in ("encoding", "delimiter", "decimal", "skip_rows")}


def header_unit(name: str) -> str:
    """The unit a column name states (``Druck A [bar]``, ``p (kPa)``, ``x / mm``), or ''."""
    m = _UNIT.search(name)
    return (m.group(1) or m.group(2)) if m else ""


def _unbracket(unit: str) -> str:
    return unit[1:-1].strip() if unit[:1] in "[(" and unit[-1:] in "])" else unit


def _pandas_reason(exc: Exception) -> str:
    """pandas's reason, without its tokenizer's prefix (``Expected 3 fields in line 3, saw 14``)."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return re.sub(r"^Error tokenizing data\. C error: ", "", text)


def read_profile_csv(
    path: str | Path,
    delimiter: str | None = ",",
    decimal: str | None = ".",
    encoding: str | None = None,
    skip_rows: int | None = 0,
    hints: dict[str, str] | None = None,
) -> LogFile:
    """Read a CSV log into one group of channels (named ``''``), one per column.

    Parameters
    ----------
    path : str or Path
    delimiter, decimal : str or None
        Field delimiter and decimal mark (``;`` and ``,`` in a German locale);
        None: found from the text.
    encoding : str or None
        Text encoding; None: detected (:func:`csv_text.decode`).
    skip_rows : int or None
        Lines before the header row; None: found. A units row under the
        header is skipped either way, its cells the channels' units.
    hints : dict, optional
        How messages name the options (default the profile's ``csv.`` keys;
        ``eer profile`` gives its flags).

    Returns
    -------
    LogFile
        ``dialect`` says how the file was read (``encoding``, ``detected``, ...).

    Raises
    ------
    InputError
        Empty or unreadable file, duplicate columns, a single column.
    """
    path = Path(path)
    hints = hints or PROFILE_KEYS
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror})") from None
    if not raw:
        raise InputError(path, "empty file (0 bytes)")
    try:
        text = csv_text.decode(raw, encoding)
    except UnicodeDecodeError as exc:
        raise InputError(
            path,
            f"not {encoding} text ({exc.reason} at byte {exc.start}); give the encoding "
            f"with {hints['encoding']} (e.g. cp1252), or leave it out to have it detected",
        ) from None
    except LookupError:
        raise InputError(
            path, f"unknown text encoding {encoding!r} ({hints['encoding']}; e.g. utf-8, cp1252)"
        ) from None
    layout = csv_text.find_layout(text.text, delimiter, decimal, skip_rows)
    try:
        frame, units, first = csv_text.read_cells(text.text, layout)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(
            path,
            f"not a readable CSV with delimiter {layout.delimiter!r} after {layout.header} "
            f"preamble line(s) ({_pandas_reason(exc)}); check {hints['delimiter']} "
            f"and {hints['skip_rows']}",
        ) from None
    names = [str(c).strip() for c in frame.columns]
    # pandas renames a repeated column "p" to "p.1"
    dup = sorted({n.rsplit(".", 1)[0] for n in names if re.fullmatch(r".+\.\d+", n)} & set(names))
    if dup:
        raise InputError(path, f"column name(s) {', '.join(map(repr, dup))} appear twice")
    if len(names) < 2:
        raise InputError(
            path,
            f"one column only: is the delimiter {layout.delimiter!r} right? "
            f"(give it with {hints['delimiter']}; a preamble is skipped with {hints['skip_rows']})",
        )
    group: dict[str, LogChannel] = {}
    for raw_name, name, unit in zip(frame.columns, names, units, strict=True):
        group[name] = _column(frame[raw_name], name, unit, layout.decimal, first)
    dialect = {
        "delimiter": layout.delimiter,
        "decimal": layout.decimal,
        "encoding": text.encoding,
        "detected": text.detected,
        "skip_rows": layout.header,
        "units": layout.units,
    }
    notes = []
    if text.detected and text.encoding != "utf-8":
        notes.append(f"read as {text.encoding} text (detected; {hints['encoding']} fixes it)")
    return LogFile(
        path=str(path), format="csv", groups={"": group}, dialect=dialect, warnings=notes
    )


def _column(cells: pd.Series, name: str, unit: str, decimal: str, first: int) -> LogChannel:
    """A column as numbers, as ISO times, or as text with its first non-number."""
    unit = header_unit(name) or _unbracket(unit)
    values, bad = csv_text.numbers(cells, decimal)
    if not bad.any():
        return LogChannel(name, values, unit=unit)
    stamps = csv_text.times(cells)
    if stamps is not None:
        return LogChannel(name, stamps, unit=unit)
    i = int(np.flatnonzero(bad)[0])
    first_bad = (first + i, str(cells.iloc[i]))
    if np.isnan(values).all():  # no number at all: a text column
        return LogChannel(name, cells.to_numpy(dtype=object), unit=unit, bad=first_bad)
    return LogChannel(name, values, unit=unit, bad=first_bad)
