"""The text of a CSV export: encoding, preamble, header and units rows, cells.

A lab's CSV export is rarely just a header and numbers. This module finds

- its **encoding**: UTF-8 (with or without a byte-order mark, or UTF-16 with
  one), else the single-byte code page ``charset-normalizer`` finds most
  plausible, Windows-1252 when it is among the most plausible (they decode a
  German or French text alike; :func:`decode`);
- its **layout** (:func:`find_layout`): the delimiter, the header row after
  any preamble (the first row of the trailing block of rows with the same
  number of fields, before the first row holding a number), a units row under
  the header (``[bar];V;°C``: no numbers, only units), the decimal mark;
- its **cells** as numbers (:func:`numbers`, with a decimal comma a thousands
  separator where it is unambiguous, ``1.013,2``) or ISO 8601 times (:func:`times`).
"""

from __future__ import annotations

import codecs
import csv
import io
import re
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

#: Code pages a CSV export is taken to be in when it is not UTF-8 (charset-normalizer
#: chooses among them); Windows-1252 wins a tie.
CODE_PAGES = ("cp1252", "latin_1", "iso8859_15", "cp1250", "cp1251", "mac_roman")
DEFAULT_CODE_PAGE = "cp1252"
#: Delimiters tried when none is given, in order of preference on a tie.
DELIMITERS = (",", ";", "\t", "|")
#: Lines looked at to find the layout.
HEAD_LINES = 200
_NUMBER = re.compile(r"[-+]?(\d+([.,]\d*)?|[.,]\d+)([eE][-+]?\d+)?")
#: A thousands separator in a decimal-comma number that cannot be anything else.
THOUSANDS = r"[-+]?\d{1,3}(\.\d{3})+(,\d+)?"
_ISO = re.compile(
    r"\d{4}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}([.,]\d+)?)?)?\s*(Z|[+-]\d{2}(:?\d{2})?)?"
)
_BRACKETED = re.compile(r"[\[(][^\])]{0,12}[\])]")


@dataclass(frozen=True)
class Decoded:
    """A file's text and how it was decoded.

    Attributes
    ----------
    text : str
    encoding : str
        The codec used (``utf-8``, ``cp1252`` ...).
    detected : bool
        True when the encoding was found, not given.
    """

    text: str
    encoding: str
    detected: bool


def _detect(raw: bytes) -> str:
    from charset_normalizer import from_bytes

    lines = [line for line in raw.splitlines() if any(b > 127 for b in line)]
    sample = b"\n".join(lines)[:65536]
    results = list(from_bytes(sample, cp_isolation=list(CODE_PAGES)))
    if not results:
        return DEFAULT_CODE_PAGE
    least = min(r.chaos for r in results)
    plausible = [r for r in results if r.chaos <= least]
    alike = {e for r in plausible for e in (r.encoding, *r.could_be_from_charset)}
    return DEFAULT_CODE_PAGE if DEFAULT_CODE_PAGE in alike else plausible[0].encoding


def decode(raw: bytes, encoding: str | None = None) -> Decoded:
    """Decode a CSV file's bytes, detecting the encoding when none is given.

    Raises
    ------
    UnicodeDecodeError
        The bytes are not text in the given (or detected) encoding.
    LookupError
        An encoding Python does not know.
    """
    if encoding is not None:
        name = codecs.lookup(encoding).name
        codec = "utf-8-sig" if name == "utf-8" else encoding
        return Decoded(raw.decode(codec), name, False)
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return Decoded(raw.decode("utf-16"), "utf-16", True)
    try:
        return Decoded(raw.decode("utf-8-sig"), "utf-8", True)
    except UnicodeDecodeError:
        pass
    name = _detect(raw)
    try:
        return Decoded(raw.decode(name), name, True)
    except UnicodeDecodeError:  # a byte the code page leaves undefined
        return Decoded(raw.decode("latin_1"), "latin_1", True)


@dataclass(frozen=True)
class Layout:
    """Where a CSV export's header, units and data are, and how its fields are written.

    Attributes
    ----------
    delimiter, decimal : str
    header : int
        Index of the header line (the number of preamble lines before it).
    units : bool
        A units row follows the header.
    """

    delimiter: str
    decimal: str
    header: int
    units: bool


def _fields(line: str, delimiter: str) -> list[str]:
    return next(csv.reader([line], delimiter=delimiter), [])


def is_number(cell: str) -> bool:
    """A cell that reads as a number with either decimal mark (or a thousands separator)."""
    cell = cell.strip()
    return bool(_NUMBER.fullmatch(cell) or re.fullmatch(THOUSANDS, cell))


def _unit_like(cell: str) -> bool:
    from pipeline.ingest.profile_terms import OTHER_UNITS, UNITS

    known = {u for table in (*UNITS.values(), *OTHER_UNITS.values()) for u in table}
    return bool(_BRACKETED.fullmatch(cell)) or cell in known or cell == "-"


def is_units_row(cells: list[str]) -> bool:
    """A row of units under a header: some non-empty cells, none a number, each a
    known unit, in brackets (``[bar]``, ``(V)``) or ``-``."""
    full = [c.strip() for c in cells if c.strip()]
    return bool(full) and not any(map(is_number, full)) and all(map(_unit_like, full))


def _block_start(counts: list[int]) -> tuple[int, int]:
    """``(start, fields)`` of the trailing block of lines with as many fields as the last."""
    m = counts[-1]
    i = len(counts) - 1
    while i > 0 and counts[i - 1] == m:
        i -= 1
    return i, m


def _data_like(row: list[str]) -> bool:
    return any(is_number(c) for c in row) or not any(c.strip() for c in row)


def _header_in(rows: list[list[str]], start: int) -> tuple[int, bool]:
    """The header row in a block of rows, and whether a units row follows it."""
    first_data = len(rows)  # the first row from which every row holds a number
    while first_data > start and _data_like(rows[first_data - 1]):
        first_data -= 1
    if first_data == start and start > 0 and len(rows[start - 1]) >= 2:
        return start - 1, False  # data lines with one field more (a trailing delimiter)
    header = max(start, first_data - 1)
    units = header > start and is_units_row(rows[header])
    if units:
        header -= 1
    return header, units


def find_layout(
    text: str, delimiter: str | None = None, decimal: str | None = None, header: int | None = None
) -> Layout:
    """The layout of a CSV export's text; what is given is taken as it is.

    Parameters
    ----------
    text : str
    delimiter, decimal : str, optional
        Given: used; None: found.
    header : int, optional
        Lines before the header (``skip_rows``); None: found. A units row under
        the header is recognised either way.
    """
    lines = text.splitlines()[:HEAD_LINES]
    if len(lines) == HEAD_LINES or (lines and not text.endswith(("\n", "\r"))):
        lines = lines[:-1] or lines  # the last line may be cut
    full = [i for i, line in enumerate(lines) if line.strip()]
    best = None
    for d in (delimiter,) if delimiter else [d for d in DELIMITERS if d != decimal]:
        rows = [_fields(lines[i], d) for i in full]
        if not rows:
            break
        start, m = _block_start([len(r) for r in rows])
        if m < 2 and delimiter is None:
            continue
        if header is None:
            h, units = _header_in(rows, start)
            h_line = full[h]
        else:
            h_line = header
            after = next((i for i in full if i > header), None)
            units = after is not None and is_units_row(_fields(lines[after], d))
        key = (len(rows) - start, m)
        if best is None or key > best[0]:
            best = (key, d, h_line, units)
    if best is None:
        d = delimiter or ","
        return Layout(d, decimal or ".", header or 0, False)
    _, d, h_line, units = best
    if decimal is None:
        body = [c for line in lines[h_line + 1 :] for c in _fields(line, d)]
        comma = any(re.fullmatch(r"[-+]?\d*,\d+|" + THOUSANDS, c.strip()) for c in body)
        decimal = "," if d != "," and comma else "."
    return Layout(d, decimal, h_line, units)


def read_cells(text: str, layout: Layout) -> tuple[pd.DataFrame, list[str], int]:
    """The export's cells as text: ``(frame, units, first data line)``.

    ``units`` are the units row's cells (``''`` without one); the first data
    line is 1-based, for messages naming a row.

    Raises
    ------
    pandas.errors.ParserError, pandas.errors.EmptyDataError
    """
    skip = layout.header
    with warnings.catch_warnings():  # a trailing delimiter's empty field is dropped
        warnings.simplefilter("ignore", pd.errors.ParserWarning)
        frame = pd.read_csv(
            io.StringIO(text),
            sep=layout.delimiter,
            dtype=str,
            keep_default_na=False,
            skiprows=skip,
            skipinitialspace=layout.delimiter != "\t",
            index_col=False,  # a trailing delimiter on the data lines is no index column
            engine="c",
        )
    units = [""] * len(frame.columns)
    first = skip + 2
    if layout.units and len(frame):
        units = [str(u).strip() for u in frame.iloc[0]]
        frame = frame.iloc[1:].reset_index(drop=True)
        first += 1
    return frame, units, first


def numbers(text: pd.Series, decimal: str) -> tuple[np.ndarray, np.ndarray]:
    """``(values, bad)``: a column's cells as numbers and where a cell is not one.

    An empty cell is NaN (a dropped sample), so is ``nan``. With a decimal comma a
    cell holding a point is a number only as an unambiguous thousands separator
    (:data:`THOUSANDS`: ``1.013,2`` is 1013.2; ``1.5`` and ``12.34,5`` are not numbers).
    """
    text = text.str.strip()
    if decimal == ",":
        thousands = text.str.fullmatch(THOUSANDS)
        text = text.where(thousands, text.where(~text.str.contains(".", regex=False), "\0"))
        text = text.str.replace(".", "", regex=False).where(thousands, text)
        text = text.str.replace(",", ".", regex=False)
    values = pd.to_numeric(text.where(text != ""), errors="coerce")
    bad = values.isna() & (text != "") & (text.str.lower() != "nan")
    return values.to_numpy(dtype=float), bad.to_numpy()


def times(text: pd.Series) -> np.ndarray | None:
    """A column of ISO 8601 times as ``datetime64[ns]`` (UTC when they carry an offset),
    or None when any non-empty cell is not one."""
    text = text.str.strip()
    full = text[text != ""]
    if not len(full) or not _ISO.fullmatch(full.iloc[0]):
        return None
    if not full.str.fullmatch(_ISO.pattern).all():
        return None
    text = text.str.replace(r"(:\d{2}),(\d)", r"\1.\2", regex=True)
    try:
        stamps = pd.to_datetime(text.where(text != ""), format="ISO8601", utc=True)
    except (ValueError, TypeError):
        return None
    return stamps.dt.tz_localize(None).to_numpy(dtype="datetime64[ns]")
