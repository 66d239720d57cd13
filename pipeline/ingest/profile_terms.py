"""The words of a bench profile: its signals, units, metadata keys and names.

What the schema (:mod:`pipeline.ingest.profile`) and the checks of a profile
document (:mod:`pipeline.ingest.profile_check`) both use, in one place.
"""

from __future__ import annotations

import difflib
import re

from pipeline.ingest import units
from pipeline.ingest.meta import RIG_DEFAULTS, RUN_KEYS
from pipeline.schema import OPTIONAL_SIGNALS, OUTPUT_SIGNALS

#: Signals a profile maps: the run table's columns after ``t``, in its order
#: (``pipeline.schema``); the force and the two flow meters are optional.
SIGNALS = OUTPUT_SIGNALS
REQUIRED_SIGNALS = tuple(s for s in SIGNALS if s not in OPTIONAL_SIGNALS)
#: What each signal measures (decides its units and references).
KIND = {
    **dict.fromkeys(("p_a", "p_b", "p_t", "p_s"), "pressure"),
    "x": "length",
    "force": "force",
    "q_supply": "flow",
    "q_tank": "flow",
    **dict.fromkeys(("val1", "val2", "val3"), "valve"),
}
#: Mass-flow units [kg/s] (need no reference state).
MASS_FLOW_UNITS = {"kg/s": 1.0, "g/s": 1.0e-3}
#: Pressure units of a profile [Pa]: the bench's, and psi (lbf/in^2, NIST SP 811),
#: which bench profiles allow and the bench's own MCAP contract does not.
PRESSURE_UNITS = {**units.PRESSURE_UNITS, "psi": 6894.757293168361}
#: Units a signal of each kind accepts.
UNITS = {
    "pressure": tuple(PRESSURE_UNITS),
    "length": tuple(units.LENGTH_UNITS),
    "force": tuple(units.FORCE_UNITS),
    "flow": tuple(units.FLOW_UNITS) + tuple(MASS_FLOW_UNITS),
    "valve": (),
}
#: Units of what a pneumatic bench's signals are not, by kind (for ``unit_kind``).
OTHER_UNITS = {
    "volt": ("V", "mV", "Volt", "Volts"),
    "current": ("A", "mA"),
    "temperature": ("°C", "degC", "deg C", "C", "K", "°F", "degF", "℃"),
    "speed": ("rpm", "1/min", "U/min", "min-1", "r/min", "rad/s"),
    "frequency": ("Hz", "kHz"),
    "time": ("s", "ms"),
    "ratio": ("%",),
}


def unit_kind(unit: str | None) -> str | None:
    """What a unit measures (``pressure``, ``length``, ``force``, ``flow``, ``volt``,
    ``temperature``, ``speed``, ...), case-insensitively; None when unknown."""
    u = (unit or "").strip().lower()
    for kind, table in (*UNITS.items(), *OTHER_UNITS.items()):
        if u and u in {k.lower() for k in table}:
            return kind
    return None


def unit_named(kind: str, unit: str | None) -> str | None:
    """The profile's spelling of ``unit`` for a signal of ``kind`` (``l/min`` ->
    ``l/min``, ``KPA`` -> ``kPa``), None when it is not a unit of that kind."""
    u = (unit or "").strip()
    if u in UNITS[kind]:
        return u
    return next((k for k in UNITS[kind] if k.lower() == u.lower()), None)


#: Log formats a profile reads, with the file endings of each.
FORMATS = {"tdms": (".tdms",), "lvm": (".lvm",), "csv": (".csv", ".txt")}
#: Default valve threshold (a channel value above it = energised) [channel unit].
VALVE_THRESHOLD = 0.5
#: A voltage beyond the sensor's span by more than this fraction of it is flagged.
VOLTS_TOLERANCE = 0.02
#: Metadata keys a profile's ``meta:`` may set: the ``eer.run`` keys (run_id is the
#: file's stem) and the cylinder geometry of ``eer.rig``.
META_KEYS = tuple(k for k in RUN_KEYS if k != "run_id") + tuple(RIG_DEFAULTS)


def nearest(name: str, valid) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``valid``, or ``''``."""
    match = difflib.get_close_matches(str(name), list(valid), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def unknown_name(what: str, value, valid) -> ValueError:
    return ValueError(
        f"unknown {what} {value!r}{nearest(value, valid)}; valid: {', '.join(map(str, valid))}"
    )


def references(kind: str, unit: str | None) -> tuple[str, ...]:
    """The references a signal of ``kind`` in ``unit`` takes (``()``: none)."""
    if kind == "pressure":
        return units.PRESSURE_REFERENCES
    if kind == "flow" and unit not in MASS_FLOW_UNITS:
        return units.FLOW_REFERENCES
    return ()


def unit_defects(where: str, kind: str, unit: str | None, reference) -> list[str]:
    """What is wrong with a sensor's ``unit`` and ``reference`` (``[]``: nothing)."""
    if unit is None:
        return []
    if unit not in UNITS[kind]:
        return [f"{where}.unit: " + str(unknown_name(f"{kind} unit", unit, UNITS[kind]))]
    refs = references(kind, unit)
    if refs and reference is None:
        return [f"{where}.reference is missing ({' or '.join(refs)})"]
    if reference is not None and reference not in refs:
        if not refs:
            return [f"{where}.reference: a {kind} in {unit} takes no reference"]
        return [f"{where}.reference: " + str(unknown_name("reference", reference, refs))]
    return []


#: Names a delimiter may be given by (``--delimiter tab``, ``delimiter: "\\t"``).
DELIMITER_NAMES = {"\\t": "\t", "tab": "\t", "semicolon": ";", "comma": ",", "space": " "}


def delimiter_named(text: str) -> str:
    """The delimiter character of ``text``: itself, or the one its name stands for."""
    return DELIMITER_NAMES.get(text.lower() if len(text) > 1 else text, text)


def compile_pattern(pattern: str) -> re.Pattern:
    """Regular expression of ``run_id_pattern`` (``{key}`` fields are ``eer.run`` keys).

    Raises
    ------
    ValueError
        A field that is not an ``eer.run`` key (with the nearest one), or a bad brace.
    """
    parts = re.split(r"(\{[^{}]*\})", pattern)
    regex, seen = "", set()
    for part in parts:
        if part.startswith("{") and part.endswith("}"):
            key = part[1:-1]
            if key not in META_KEYS:
                raise ValueError(
                    f"run_id_pattern field {{{key}}}: "
                    + str(unknown_name("metadata key", key, META_KEYS))
                )
            if key in seen:
                raise ValueError(f"run_id_pattern names {{{key}}} twice")
            seen.add(key)
            regex += f"(?P<{key}>.+?)"
        elif "{" in part or "}" in part:
            raise ValueError(f"run_id_pattern {pattern!r} has an unmatched brace")
        else:
            regex += re.escape(part)
    if not seen:
        raise ValueError(f"run_id_pattern {pattern!r} has no {{key}} field")
    return re.compile(regex)
