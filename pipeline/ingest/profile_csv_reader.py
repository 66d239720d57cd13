"""CSV logs of other benches: any delimiter, decimal comma, named columns.

Unlike the bench's own export (``csv_reader``), the columns are whatever the
lab's logger wrote (``Zeit [s];Druck Kammer A [bar];...``); the profile's
``csv:`` section says how the file is written and its ``signals:`` which
column feeds which signal, in which unit. An empty field is a dropped sample
(kept as NaN, reported as a gap); text that is not a number is an error
naming the row and the column.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import InputError
from pipeline.ingest.log_file import LogChannel, LogFile

_UNIT = re.compile(r"[\[(]\s*([^\])]+?)\s*[\])]\s*$|\s/\s*(\S+)\s*$")


def header_unit(name: str) -> str:
    """The unit a column name states (``Druck A [bar]``, ``p (kPa)``, ``x / mm``), or ''."""
    m = _UNIT.search(name)
    return (m.group(1) or m.group(2)) if m else ""


def read_profile_csv(
    path: str | Path,
    delimiter: str = ",",
    decimal: str = ".",
    encoding: str = "utf-8-sig",
    skip_rows: int = 0,
) -> LogFile:
    """Read a CSV log into one group of channels (named ``''``), one per column.

    Parameters
    ----------
    path : str or Path
    delimiter, decimal : str
        Field delimiter and decimal mark (``;`` and ``,`` in a German locale).
    encoding : str
        Text encoding (default UTF-8 with or without a byte-order mark).
    skip_rows : int
        Lines before the header row.

    Returns
    -------
    LogFile

    Raises
    ------
    InputError
        Empty or unreadable file, duplicate columns, a field that is not a number.
    """
    path = Path(path)
    try:
        if path.stat().st_size == 0:
            raise InputError(path, "empty file (0 bytes)")
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror})") from None
    try:
        frame = pd.read_csv(
            path,
            sep=delimiter,
            dtype=str,
            keep_default_na=False,
            encoding=encoding,
            skiprows=skip_rows,
            skipinitialspace=True,
        )
    except UnicodeDecodeError as exc:
        raise InputError(
            path, f"not {encoding} text ({exc.reason} at byte {exc.start}); set csv.encoding"
        ) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, LookupError) as exc:
        raise InputError(path, f"not a readable CSV ({str(exc).splitlines()[0]})") from None
    names = [str(c).strip() for c in frame.columns]
    # pandas renames a repeated column "p" to "p.1"
    dup = sorted({n.rsplit(".", 1)[0] for n in names if re.fullmatch(r".+\.\d+", n)} & set(names))
    if dup:
        raise InputError(path, f"column name(s) {', '.join(map(repr, dup))} appear twice")
    if len(names) < 2:
        raise InputError(
            path, f"one column only: is the delimiter {delimiter!r} right? (set csv.delimiter)"
        )
    group: dict[str, LogChannel] = {}
    for raw_name, name in zip(frame.columns, names, strict=True):
        values = _numbers(path, frame[raw_name], name, decimal, skip_rows)
        group[name] = LogChannel(name, values, unit=header_unit(name))
    dialect = {"delimiter": delimiter, "decimal": decimal, "encoding": encoding}
    return LogFile(path=str(path), format="csv", groups={"": group}, dialect=dialect)


def _numbers(path: Path, column: pd.Series, name: str, decimal: str, skip_rows: int) -> np.ndarray:
    text = column.str.strip()
    if decimal == ",":
        # "1,5" -> "1.5"; a point is then no number ("1.234,5" and "0.5" are refused,
        # never read as thousands separators)
        text = text.where(~text.str.contains(".", regex=False), "\0").str.replace(",", ".")
    values = pd.to_numeric(text.where(text != ""), errors="coerce")
    bad = values.isna() & (text != "") & (text.str.lower() != "nan")
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputError(
            path,
            f"row {i + 2 + skip_rows}, column {name!r}: {column.iloc[i]!r} is not a number"
            + (" (is csv.decimal right?)" if decimal == "." and "," in column.iloc[i] else ""),
        )
    return values.to_numpy(dtype=float)
