"""LVM files (LabVIEW Measurement, text), parsed with ``lvm-read``.

LabVIEW writes a file header (``LabVIEW Measurement``, ``Separator``,
``Decimal_Separator``, ``X_Columns``, ``Date``, ``Time`` ...) ending in
``***End_of_Header***``, then per segment a channel header (``Channels``,
``Samples``, ``Y_Unit_Label``, ``X0``, ``Delta_X`` ...) ending in
``***End_of_Header***`` and a column row (``X_Value``, the channel names,
``Comment``) followed by the data rows (NI's LVM file format, tutorial 4139).

``lvm_read.read_lines`` (ladisk/lvm_read, maintained) does the parsing. It is
given the lines decoded here (UTF-8, else Windows-1252 as LabVIEW on a German
or English Windows writes them) rather than its ``read``, which would store a
pickle beside the log and drop undecodable bytes of channel names.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.ingest.log_file import LogChannel, LogFile

#: Column LabVIEW writes for the x values (time) of each row.
X_COLUMN = "X_Value"
_SEPARATORS = {"Tab": "\t", "Comma": ",", "Semicolon": ";", "Space": " "}


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace")


def _separator(lines: list[str]) -> str:
    """The column separator from the ``Separator`` header key (LabVIEW's default: tab)."""
    for line in lines[:40]:
        if line.startswith("Separator") and len(line) > 9:
            sep = line[9]
            word = line[10:].strip()
            return _SEPARATORS.get(word, sep)
        if line.startswith("***End_of_Header***"):
            break
    return "\t"


def _start(header: dict) -> str | None:
    date, time = header.get("Date", "").strip(), header.get("Time", "").strip()
    if not date:
        return None
    date = date.replace("/", "-")
    text = f"{date}T{time.replace(',', '.')}" if time else date
    try:
        stamp = datetime.fromisoformat(text[:26] if "." in text else text)
    except ValueError:
        return None
    return stamp.isoformat(timespec="milliseconds")


def _per_channel(seg: dict, key: str, n: int) -> list:
    values = list(seg.get(key, []))
    return (values + [None] * n)[:n]


def read_lvm(path: str | Path) -> LogFile:
    """Read an LVM file's segments into one group of channels (named ``''``).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    LogFile
        The ``X_Value`` column (when ``X_Columns`` is ``One``) is a channel of
        its own; channels carry ``Y_Unit_Label`` as unit and ``X0``/``Delta_X``
        as waveform timing [s]. Segments with the same columns are joined.

    Raises
    ------
    InputError
        Not an LVM file, no data segment, ``X_Columns Multi``, segments with
        different columns.
    """
    import lvm_read

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror})") from None
    if not raw:
        raise InputError(path, "empty file (0 bytes)")
    text = _decode(raw)
    lines = text.splitlines(keepends=True)
    if not lines or not lines[0].startswith("LabVIEW Measurement"):
        raise InputError(path, "not an LVM file (the first line is not 'LabVIEW Measurement')")
    sep = _separator(lines)
    try:
        lvm = lvm_read.read_lines(lines, separator=sep)
    except (ValueError, SyntaxError, IndexError) as exc:
        raise InputError(path, f"not a readable LVM file ({str(exc).splitlines()[0]})") from None
    header = {k: v for k, v in lvm.items() if isinstance(k, str) and isinstance(v, str)}
    x_columns = header.get("X_Columns", "One").strip()
    if x_columns == "Multi":
        raise InputError(
            path, "X_Columns is Multi (one x column per channel); save with X_Columns One or No"
        )
    segments = [lvm[s] for s in range(lvm["Segments"])]
    names = segments[0].get("Channel names", [])
    if not names or "data" not in segments[0]:
        raise InputError(path, "no data segment (no X_Value column row after the headers)")
    for k, seg in enumerate(segments[1:], 2):
        if seg.get("Channel names") != names:
            raise InputError(path, f"segment {k} has other columns than segment 1")
    columns = [n for n in names if n != "Comment"]
    data = np.concatenate([np.atleast_2d(seg["data"])[:, : len(names)] for seg in segments])
    if data.shape[1] < len(columns):
        raise InputError(path, f"data rows have {data.shape[1]} values for {len(columns)} columns")
    y_names = [n for n in columns if n != X_COLUMN]
    n_y = len(y_names)
    first = segments[0]
    units = _per_channel(first, "Y_Unit_Label", n_y)
    x0 = _per_channel(first, "X0", n_y)
    dx = _per_channel(first, "Delta_X", n_y)
    start = _start(header)
    group: dict[str, LogChannel] = {}
    yi = 0
    for i, name in enumerate(columns):
        if name in group:
            raise InputError(path, f"column {name!r} appears twice")
        if name == X_COLUMN:
            group[name] = LogChannel(name, data[:, i], unit="s", start=start)
            continue
        t0 = _float(x0[yi])
        dt = _float(dx[yi])
        if len(segments) > 1 and dt:
            _check_contiguous(path, segments, yi, dt)
        group[name] = LogChannel(
            name, data[:, i], unit=(units[yi] or "").strip(), t0=t0, dt=dt, start=start
        )
        yi += 1
    return LogFile(path=str(path), format="lvm", groups={"": group}, properties=header, start=start)


def _float(value) -> float | None:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if np.isfinite(out) else None


def _check_contiguous(path: Path, segments: list[dict], yi: int, dt: float) -> None:
    """Waveform timing across joined segments: each must start where the last ended."""
    end = None
    for k, seg in enumerate(segments, 1):
        x0 = _float(_per_channel(seg, "X0", yi + 1)[yi])
        n = len(np.atleast_2d(seg["data"]))
        if end is not None and x0 is not None and abs(x0 - end) > 0.5 * dt:
            raise InputError(
                path,
                f"segment {k} starts at X0 = {x0:g} s, not where segment {k - 1} ends "
                f"({end:g} s); time the run by its X_Value column (time: {{channel: X_Value}})",
            )
        if x0 is not None:
            end = x0 + n * dt
