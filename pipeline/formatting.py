"""Numbers for people and for JSON: the one NaN/number formatting helper.

The report's tables, the design section, the paper comparison table, the run summary
and the JSON writers format a value that may be missing (None, NaN) here, so a
missing value prints the same everywhere it is meant to and the digits of a number
depend only on the format asked for.
"""

from __future__ import annotations

import math

#: Shown in the report for a value that is missing or not a number.
MISSING = "–"


def is_missing(value) -> bool:
    """True for None and for a scalar NaN/NaT (pandas' notion); anything else is not."""
    if value is None:
        return True
    try:
        import pandas as pd

        return bool(pd.isna(value))
    except (TypeError, ValueError):
        return False


def is_number(value) -> bool:
    """True for a finite int or float (bools excluded)."""
    if isinstance(value, bool) or value is None:
        return False
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def finite_or_none(value) -> float | None:
    """``value`` as a finite float, or None (JSON has no NaN; a text that is no number
    gives None too)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def fmt_num(
    value, fmt: str = ".3g", scale: float = 1.0, missing: str = MISSING, suffix: str = ""
) -> str:
    """Format a number times ``scale`` with ``fmt`` (then ``suffix``).

    Parameters
    ----------
    value : number, str, None or NaN
        A finite number is formatted; None or NaN gives ``missing``; anything else
        (a text, an infinite float) is shown as ``str(value)``.
    fmt : str
        Format spec of :func:`format` (``".2f"``, ``".3g"``, ...).
    scale : float
        Factor applied first (100 for a fraction shown in per cent).
    missing : str
        Text for a missing value (:data:`MISSING` in the report).
    suffix : str
        Appended to a formatted number only (a unit such as ``" %"``).
    """
    if not is_number(value):
        return missing if is_missing(value) else str(value)
    return format(float(value) * scale, fmt) + suffix


def json_safe(x):
    """A JSON-safe copy of ``x``: mappings with string keys, sequences and numpy arrays as
    lists, numpy scalars as Python values, NaN and infinities as None."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if hasattr(x, "tolist") and not isinstance(x, str | bytes):  # numpy arrays and scalars
        return json_safe(x.tolist())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x
