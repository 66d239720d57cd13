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

import difflib
import re
from pathlib import Path

import numpy as np

from pipeline.ingest.log_file import LogChannel, LogFile
from pipeline.ingest.profile import (
    FORMATS,
    KIND,
    MASS_FLOW_UNITS,
    META_KEYS,
    REQUIRED_SIGNALS,
    SIGNALS,
    unit_kind,
    unit_named,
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


def _clean(name: str) -> str:
    name = re.sub(r"[\[(].*?[\])]", " ", name.lower())
    name = name.replace("ä", "ae").replace("ö", "oe").replace("ü", "ue").replace("ß", "ss")
    return " ".join(re.sub(r"[_\-/.:]+", " ", name).split())


#: Words of a channel name that say it is none of the bench's signals.
FOREIGN_WORDS = {
    "temperature": ("temp", "temperatur", "temperature", "thermo"),
    "speed": ("rpm", "drehzahl", "speed", "geschwindigkeit"),
    "frequency": ("frequenz", "frequency"),
}


def _foreign(ch: LogChannel) -> str | None:
    """What a channel's name or unit says it measures, when that is none of the signals."""
    kind = unit_kind(ch.unit)
    if kind in FOREIGN_WORDS or kind in ("current", "time", "ratio"):
        return kind
    tokens = set(_clean(ch.name).split())
    return next((k for k, words in FOREIGN_WORDS.items() if tokens & set(words)), None)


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
    of_unit = unit_kind(ch.unit)
    s_unit = 0.0
    if of_unit == kind:
        s_unit = 1.0
    elif (of_unit is not None and of_unit != "volt") or _foreign(ch):
        s_unit = -1.0
    two = _two_valued(ch)
    s_values = (0.7 if two else -0.7) if kind == "valve" else (-0.7 if two else 0.2)
    return s_name + s_unit + s_values


def match(channels: dict[str, LogChannel]) -> dict[str, tuple[str, float]]:
    """Signal to ``(channel, score)``: the best assignment, one channel per signal."""
    from scipy.optimize import linear_sum_assignment

    names = [
        n
        for n, ch in channels.items()
        if _clean(n) not in TIME_NAMES and ch.data.dtype.kind in "biuf"
    ]
    if not names:
        return {}
    cost = np.array([[-score(s, channels[n]) for n in names] for s in SIGNALS])
    rows, cols = linear_sum_assignment(cost)
    return {SIGNALS[r]: (names[c], -float(cost[r, c])) for r, c in zip(rows, cols, strict=True)}


#: How ``eer profile``'s messages name the CSV options: its own flags.
FLAGS = {"encoding": "--encoding", "delimiter": "--delimiter", "decimal": "--decimal"}
FLAGS["skip_rows"] = "--skip-rows"


def open_log(
    path: str | Path, delimiter=None, decimal=None, encoding=None, skip_rows=None
) -> LogFile:
    """Read a log for listing, its format from its file ending.

    A CSV file's encoding, delimiter, decimal mark, preamble and units row are
    found where not given (:mod:`pipeline.ingest.csv_text`).
    """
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

    return read_profile_csv(path, delimiter, decimal, encoding, skip_rows, FLAGS)


def describe(log: LogFile) -> str:
    """The log's groups, channels, units, lengths and value ranges, as a table."""
    lines = [f"{log.path}: {log.format.upper()}"]
    if log.format == "csv":
        o = log.dialect
        how = "detected" if o.get("detected") else "given"
        lines[0] += (
            f" ({o['encoding']} text, {how}; delimiter {o['delimiter']!r}, decimal "
            f"{o['decimal']!r}; header on line {o['skip_rows'] + 1}"
            + (", units row under it)" if o.get("units") else ")")
        )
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
            if np.issubdtype(ch.data.dtype, np.datetime64) and len(ch):
                rng = f"  {ch.data[0]} .. {ch.data[-1]}"
            elif ch.data.dtype == object:
                rng = "  text (not read)"
            unit = f"[{ch.unit}]" if ch.unit else "[?]"
            lines.append(f"    {ch.name!r:34} {unit:10} {len(ch):>9} samples{rng}{timing}")
    return "\n".join(lines)


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


#: A voltage span and range written for a signal logged as a voltage.
VOLT_SPAN = {
    "pressure": "[1.0, 5.0], range: [0.0, 10.0]",
    "length": "[0.0, 10.0], range: [0.0, 300.0]",
}


def _sensor_line(s: str, cname: str, ch: LogChannel) -> tuple[str, list[str]]:
    """A sensor's profile line and what to check about it."""
    kind = KIND[s]
    of_unit = unit_kind(ch.unit)
    unit, ref = DEFAULT_UNIT[kind]
    parts, checks = [f"channel: {_q(cname)}"], []
    foreign = _foreign(ch)
    if foreign:
        said = f"unit {ch.unit!r}" if unit_kind(ch.unit) == foreign else f"name {cname!r}"
        checks.append(f"the {said} says a {foreign}, not a {kind}")
    if of_unit == "volt":
        parts.append(f"volts: {VOLT_SPAN.get(kind, '[0.0, 10.0], range: [0.0, 1.0]')}")
        checks.append("sensor span (V) and range")
    elif of_unit == kind:
        unit = unit_named(kind, ch.unit)
        ref = None if unit in MASS_FLOW_UNITS else ref
    elif of_unit is not None and not foreign:
        checks.append(f"the unit {ch.unit!r} is a {of_unit}, not a {kind}")
    elif not foreign:
        checks.append("unit" + ("" if ch.unit else " (the file states none)"))
    parts.append(f"unit: {unit}")
    if ref:
        parts.append(f"reference: {ref}")
        if kind == "pressure" and not checks:
            checks.append("gauge or absolute")
    return f"  {s}: {{{', '.join(parts)}}}", checks


def _time_line(log: LogFile, chans: dict[str, LogChannel]) -> str:
    """The profile's ``time:`` line: waveform timing, a time channel or a fixed rate.

    Where a time channel and the waveform timing both exist and disagree by more
    than half a sample interval, the time channel is taken and marked CHECK.
    """
    named = [n for n in chans if _clean(n) in TIME_NAMES]
    stamps = [n for n, ch in chans.items() if np.issubdtype(ch.data.dtype, np.datetime64)]
    time_ch = next(iter(named + stamps), None)
    others = [ch for n, ch in chans.items() if n != time_ch]
    waveform = log.format != "csv" and others and all(ch.dt for ch in others)
    if waveform and time_ch is not None and chans[time_ch].data.dtype.kind in "biuf":
        ref = others[0]
        t = np.asarray(chans[time_ch].data, dtype=float)
        wave = (ref.t0 or 0.0) + np.arange(len(t)) * ref.dt
        off = float(np.nanmax(np.abs(t - wave))) if len(t) else 0.0
        if off > 0.5 * ref.dt:
            return (
                f"time: {{channel: {_q(time_ch)}}}   # CHECK: its times differ from the "
                f"waveform timing (dt {ref.dt:g} s) by up to {off:.6g} s; "
                "time: {waveform: true} would use that"
            )
    if waveform:
        return "time: {waveform: true}      # wf_increment / Delta_X of the channels"
    if time_ch:
        what = "timestamps, taken from the first" if time_ch in stamps else "seconds from the start"
        return f"time: {{channel: {_q(time_ch)}}}   # {what}"
    return "time: {rate_hz: 1000}       # CHECK: no time channel or waveform timing found"


def skeleton(log: LogFile, name: str | None = None) -> str:
    """A first bench profile (YAML text, with comments) for logs like ``log``.

    Every guessed line that needs a look is marked ``# CHECK``: a weak match, a
    unit that does not fit the signal (a temperature or a speed for a pressure,
    a force for a flow), a guessed voltage span, gauge or absolute, a time
    channel that disagrees with the waveform timing.
    """
    gname, chans = max(log.groups.items(), key=lambda g: len(g[1]))
    found = match(chans)
    out = [
        f"# Bench profile written by `eer profile {Path(log.path).name}`: CHECK every line",
        "# marked CHECK against the rig's wiring and the sensors' data sheets (docs/ingest.md).",
        f"name: {_q(name or Path(log.path).stem + '-bench')}",
        f"format: {log.format}",
    ]
    if log.format == "tdms":
        out.append(f"group: {_q(gname)}")
    out.append(_time_line(log, chans))
    if log.format == "csv":
        o = log.dialect
        skip = f", skip_rows: {o['skip_rows']}" if o.get("skip_rows") else ""
        out.append(
            f"csv: {{delimiter: {_q(o.get('delimiter', ','))}, decimal: "
            f"{_q(o.get('decimal', '.'))}, encoding: {_q(o.get('encoding', 'utf-8'))}{skip}}}"
        )
    out.append("signals:")
    for s in SIGNALS:
        if s not in found:
            out.append(f"  # {s}: no channel left to match")
            continue
        cname, sc = found[s]
        ch = chans[cname]
        checks = [] if sc >= 1.5 else ["weak match"]
        if KIND[s] == "valve":
            v = np.asarray(ch.data, dtype=float)
            hi = float(np.nanmax(v)) if len(v) else 1.0
            thr = 0.5 * hi if hi > 0 else 0.5
            line = f"  {s}: {{channel: {_q(cname)}, threshold: {thr:g}}}"
        else:
            line, more = _sensor_line(s, cname, ch)
            checks += more
        if s not in REQUIRED_SIGNALS and sc < 0.8:
            why = "; ".join(c for c in checks if c != "weak match")
            out.append(
                f"  # {line.strip()}   (optional; no likely channel{': ' + why if why else ''})"
            )
            continue
        out.append(line + (f"  # CHECK: {'; '.join(checks)}" if checks else ""))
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
