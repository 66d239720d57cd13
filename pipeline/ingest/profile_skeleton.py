"""What a log holds, and a first bench profile for it (``eer profile LOG``).

Every signal is matched to its most likely channel: the channel's name
against the signal's usual names (English and German, NI-style tags such as
``PT1``, ``DO0``), its unit (``bar`` is a pressure, ``mm`` a length, ``V`` a
sensor voltage) and its values (a valve line takes two values). The matching
is one assignment over all signals (scipy's ``linear_sum_assignment``), so two
signals never get the same channel. The result is a starting point: the
skeleton says which lines to check.
"""

from __future__ import annotations

import csv
import difflib
import re
from pathlib import Path

import numpy as np

from pipeline.ingest import units
from pipeline.ingest.log_file import LogChannel, LogFile
from pipeline.ingest.profile import (
    FORMATS,
    KIND,
    META_KEYS,
    PRESSURE_UNITS,
    REQUIRED_SIGNALS,
    SIGNALS,
)

#: Usual names of each signal (lower case, without units).
ALIASES = {
    "p_a": (
        "p_a",
        "pa",
        "pressure a",
        "chamber a",
        "cap side",
        "druck a",
        "kammer a",
        "druck kammer a",
        "zylinder a",
        "pt1",
    ),
    "p_b": (
        "p_b",
        "pb",
        "pressure b",
        "chamber b",
        "rod side",
        "druck b",
        "kammer b",
        "druck kammer b",
        "zylinder b",
        "pt2",
    ),
    "p_t": (
        "p_t",
        "pt",
        "tank",
        "pressure tank",
        "recovery tank",
        "speicher",
        "druck speicher",
        "behaelter",
        "pt3",
    ),
    "p_s": (
        "p_s",
        "ps",
        "supply",
        "supply pressure",
        "versorgung",
        "versorgungsdruck",
        "zuluft",
        "pt4",
    ),
    "x": ("x", "displacement", "position", "stroke", "lvdt", "weg", "hub", "wegsensor"),
    "force": ("force", "load", "load cell", "kraft", "kraftmessdose", "f"),
    "q_supply": (
        "q_supply",
        "flow supply",
        "supply flow",
        "durchfluss versorgung",
        "fs1",
        "flow 1",
    ),
    "q_tank": ("q_tank", "flow tank", "tank flow", "durchfluss speicher", "fs2", "flow 2"),
    "val1": ("val1", "valve 1", "ventil 1", "do0", "v1", "y1"),
    "val2": ("val2", "valve 2", "ventil 2", "do1", "v2", "y2"),
    "val3": ("val3", "valve 3", "ventil 3", "do2", "v3", "y3"),
}
TIME_NAMES = ("time", "zeit", "x value", "t", "timestamp", "zeitstempel")
#: Default unit and reference written for a signal when the file states none.
DEFAULT_UNIT = {
    "pressure": ("bar", "gauge"),
    "length": ("mm", None),
    "force": ("N", None),
    "flow": ("L/min", "ANR"),
}
_VOLT_UNITS = ("v", "volt", "volts", "mv")


def _clean(name: str) -> str:
    name = re.sub(r"[\[(].*?[\])]", " ", name.lower())
    name = name.replace("ä", "ae").replace("ö", "oe").replace("ü", "ue").replace("ß", "ss")
    return " ".join(re.sub(r"[_\-/.:]+", " ", name).split())


def _kind_of_unit(unit: str) -> str | None:
    u = unit.strip()
    if u.lower() in _VOLT_UNITS:
        return "volt"
    for kind, table in (
        ("pressure", PRESSURE_UNITS),
        ("length", units.LENGTH_UNITS),
        ("force", units.FORCE_UNITS),
        ("flow", units.FLOW_UNITS),
    ):
        if u in table or u.lower() in {k.lower() for k in table}:
            return kind
    return None


def _two_valued(ch: LogChannel) -> bool:
    v = np.asarray(ch.data, dtype=float) if ch.data.dtype != object else np.array([])
    v = v[np.isfinite(v)]
    return len(v) > 0 and len(np.unique(v[:200_000])) <= 2


def score(signal: str, ch: LogChannel) -> float:
    """How likely ``ch`` carries ``signal`` (higher is likelier; about 0 to 3)."""
    if ch.data.dtype == object or np.issubdtype(ch.data.dtype, np.datetime64):
        return -5.0
    name = _clean(ch.name)
    s_name = max(difflib.SequenceMatcher(None, name, a).ratio() for a in ALIASES[signal])
    tokens = set(name.split())
    if any(a in name for a in ALIASES[signal] if len(a) > 2) or signal in tokens:
        s_name += 0.5
    kind = KIND[signal]
    unit_kind = _kind_of_unit(ch.unit)
    s_unit = 0.0
    if unit_kind == kind:
        s_unit = 1.0
    elif unit_kind is not None and unit_kind != "volt":
        s_unit = -1.0
    two = _two_valued(ch)
    s_values = (0.7 if two else -0.7) if kind == "valve" else (-0.7 if two else 0.2)
    return s_name + s_unit + s_values


def match(channels: dict[str, LogChannel]) -> dict[str, tuple[str, float]]:
    """Signal to ``(channel, score)``: the best assignment, one channel per signal."""
    from scipy.optimize import linear_sum_assignment

    names = [n for n in channels if _clean(n) not in TIME_NAMES]
    if not names:
        return {}
    cost = np.array([[-score(s, channels[n]) for n in names] for s in SIGNALS])
    rows, cols = linear_sum_assignment(cost)
    return {SIGNALS[r]: (names[c], -float(cost[r, c])) for r, c in zip(rows, cols, strict=True)}


def sniff_csv(path: Path, encoding: str = "utf-8-sig") -> tuple[str, str]:
    """Guess a CSV log's delimiter and decimal mark from its first lines."""
    with open(path, encoding=encoding, errors="replace") as fh:
        head = "".join(fh.readline() for _ in range(20))
    try:
        delimiter = csv.Sniffer().sniff(head, delimiters=",;\t|").delimiter
    except csv.Error:
        delimiter = ";" if head.count(";") > head.count(",") else ","
    body = head.splitlines()[1:]
    comma_numbers = sum(len(re.findall(r"\d,\d", line)) for line in body)
    decimal = "," if delimiter != "," and comma_numbers else "."
    return delimiter, decimal


def open_log(path: str | Path, delimiter=None, decimal=None, encoding="utf-8-sig") -> LogFile:
    """Read a log for listing, its format from its file ending (CSV dialect sniffed)."""
    path = Path(path)
    fmt = next((f for f, ends in FORMATS.items() if path.suffix.lower() in ends), None)
    if fmt == "tdms":
        from pipeline.ingest.tdms_reader import read_tdms

        return read_tdms(path)
    if fmt == "lvm":
        from pipeline.ingest.lvm_reader import read_lvm

        return read_lvm(path)
    from pipeline.errors import InputError

    if fmt is None:
        raise InputError(path, f"unknown log type {path.suffix!r} (expected .tdms, .lvm or .csv)")
    from pipeline.ingest.profile_csv_reader import read_profile_csv

    guess_d, guess_dec = sniff_csv(path, encoding)
    return read_profile_csv(path, delimiter or guess_d, decimal or guess_dec, encoding)


def describe(log: LogFile) -> str:
    """The log's groups, channels, units, lengths and value ranges, as a table."""
    lines = [f"{log.path}: {log.format.upper()}"]
    for k, v in log.properties.items():
        if log.format == "tdms":
            lines.append(f"  property {k} = {v}")
    if log.truncation:
        lines.append(f"  TRUNCATED: {log.truncation}")
    for gname, chans in log.groups.items():
        lines.append(
            f"  group {gname!r}: {len(chans)} channel(s)"
            if log.format == "tdms"
            else f"  {len(chans)} column(s)"
        )
        for ch in chans.values():
            rng = ""
            if ch.data.dtype.kind in "biuf" and len(ch):
                finite = ch.data[np.isfinite(ch.data)] if ch.data.dtype.kind == "f" else ch.data
                if len(finite):
                    rng = f"  {float(np.min(finite)):.6g} .. {float(np.max(finite)):.6g}"
            timing = f"  dt {ch.dt:g} s" if ch.dt else ""
            unit = f"[{ch.unit}]" if ch.unit else "[?]"
            lines.append(f"    {ch.name!r:34} {unit:10} {len(ch):>9} samples{rng}{timing}")
    return "\n".join(lines)


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def skeleton(log: LogFile, name: str | None = None) -> str:
    """A first bench profile (YAML text, with comments) for logs like ``log``."""
    gname, chans = max(log.groups.items(), key=lambda g: len(g[1]))
    found = match(chans)
    time_ch = next((n for n in chans if _clean(n) in TIME_NAMES), None)
    waveform = all(ch.dt for n, ch in chans.items() if n != time_ch) and log.format != "csv"
    out = [
        f"# Bench profile written by `eer profile {Path(log.path).name}`: CHECK every line",
        "# marked CHECK against the rig's wiring and the sensors' data sheets (docs/ingest.md).",
        f"name: {_q(name or Path(log.path).stem + '-bench')}",
        f"format: {log.format}",
    ]
    if log.format == "tdms":
        out.append(f"group: {_q(gname)}")
    if waveform:
        out.append("time: {waveform: true}      # wf_increment / Delta_X of the channels")
    elif time_ch:
        out.append(f"time: {{channel: {_q(time_ch)}}}   # seconds from the start of the run")
    else:
        out.append("time: {rate_hz: 1000}       # CHECK: no time channel or waveform timing found")
    if log.format == "csv":
        o = log.dialect
        out.append(
            f"csv: {{delimiter: {_q(o.get('delimiter', ','))}, decimal: "
            f"{_q(o.get('decimal', '.'))}, encoding: {_q(o.get('encoding', 'utf-8-sig'))}}}"
        )
    out.append("signals:")
    for s in SIGNALS:
        if s not in found:
            out.append(f"  # {s}: no channel left to match")
            continue
        cname, sc = found[s]
        ch = chans[cname]
        kind = KIND[s]
        sure = "" if sc >= 1.5 else "  # CHECK: weak match"
        if kind == "valve":
            v = np.asarray(ch.data, dtype=float)
            hi = float(np.nanmax(v)) if len(v) else 1.0
            thr = 0.5 * hi if hi > 0 else 0.5
            line = f"  {s}: {{channel: {_q(cname)}, threshold: {thr:g}}}"
        else:
            unit_kind = _kind_of_unit(ch.unit)
            unit, ref = DEFAULT_UNIT[kind]
            parts = [f"channel: {_q(cname)}"]
            note = ""
            if unit_kind == "volt":
                span = {
                    "pressure": "[1.0, 5.0], range: [0.0, 10.0]",
                    "length": "[0.0, 10.0], range: [0.0, 300.0]",
                }.get(kind, "[0.0, 10.0], range: [0.0, 1.0]")
                parts.append(f"volts: {span}")
                note = "  # CHECK: sensor span (V) and range"
            elif unit_kind == kind:
                unit = next(u for u in _units(kind) if u.lower() == ch.unit.strip().lower())
            else:
                note = "  # CHECK: unit"
            parts.append(f"unit: {unit}")
            if ref:
                parts.append(f"reference: {ref}")
                if kind == "pressure":
                    note = note or "  # CHECK: gauge or absolute"
            line = f"  {s}: {{{', '.join(parts)}}}"
            sure = sure or note
            if sc < 1.5 and note:
                sure = "  # CHECK: weak match;" + note.split("CHECK:")[1]
        if s not in REQUIRED_SIGNALS and sc < 0.8:
            line = "  # " + line.strip() + "   (optional; no likely channel)"
            sure = ""
        out.append(line + sure)
    given = set(log.properties) if log.format == "tdms" else set()
    out.append("meta:                          # run metadata (bench-log-format.md); FILL IN")
    for key in META_KEYS:
        if key in given:
            out.append(f"  # {key}: taken from the file's property")
        else:
            out.append(f"  # {key}: ")
    out.append(
        '# run_id_pattern: "ps{supply_pressure_bar}_pb{critical_pressure_bar}_vt{tank_volume_l}"'
    )
    return "\n".join(out) + "\n"


def _units(kind: str):
    return {
        "pressure": units.PRESSURE_UNITS,
        "length": units.LENGTH_UNITS,
        "force": units.FORCE_UNITS,
        "flow": units.FLOW_UNITS,
    }[kind]
