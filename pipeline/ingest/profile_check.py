"""Every defect of a bench profile, one line each, in the profile's own words.

:func:`defects` checks what the schema's types cannot (units and references of
each signal, the voltage scaling, a channel mapped twice, the metadata keys,
``run_id_pattern``) on the document as read, so that one defect does not hide
another; :func:`schema_messages` turns pydantic's errors (unknown or missing
keys, wrong types) into lines naming the key and the nearest valid name, never
in pydantic's wording.

>>> defects({"signals": {"p_a": {"channel": "PT1", "unit": "barr", "reference": "gauge"}}})
["signals.p_a.unit: unknown pressure unit 'barr' (did you mean 'bar'?); valid: Pa, kPa, MPa, bar, mbar, psi"]
"""

from __future__ import annotations

import re

from pydantic import BaseModel

from pipeline.ingest import profile_terms as pf


def _signal_defects(name: str, sig: dict) -> list[str]:
    kind = pf.KIND[name]
    where = f"signals.{name}"
    if kind == "valve":
        return [
            f"{where}.{key}: a valve takes only 'channel' and 'threshold'"
            for key in ("unit", "reference", "volts", "range")
            if sig.get(key) is not None
        ]
    out = []
    if sig.get("threshold") is not None:
        out.append(f"{where}.threshold: only valves (val1, val2, val3) take a threshold")
    volts, rng, unit = sig.get("volts"), sig.get("range"), sig.get("unit")
    if volts is not None and rng is None:
        out.append(f"{where}: 'volts' and 'range' go together (the sensor's linear scaling)")
    pair = isinstance(volts, (list, tuple)) and len(volts) == 2
    if pair and all(isinstance(v, (int, float)) for v in volts) and volts[0] == volts[1]:
        out.append(f"{where}.volts {list(volts)} is an empty span")
    if volts is not None and unit is None:
        out.append(
            f"{where}.unit is missing (the unit of range; one of {', '.join(pf.UNITS[kind])})"
        )
    if isinstance(unit, str):
        out += pf.unit_defects(where, kind, unit, sig.get("reference"))
    elif kind == "pressure" and sig.get("reference") is None:
        out.append(f"{where}.reference is missing (gauge or absolute)")
    return out


def defects(doc: dict) -> list[str]:
    """What is wrong with a profile document beyond its types (``[]``: nothing).

    Parameters
    ----------
    doc : dict
        The profile as read from YAML (any part may be malformed; what cannot
        be checked here is left to the schema).

    Returns
    -------
    list of str
        One line per defect, ``key: what is wrong`` with the nearest valid name.
    """
    out: list[str] = []
    signals = doc.get("signals")
    if isinstance(signals, dict):
        owner: dict[str, str] = {}
        for name in pf.SIGNALS:
            sig = signals.get(name)
            if not isinstance(sig, dict):
                continue
            out += _signal_defects(name, sig)
            channel = sig.get("channel")
            if isinstance(channel, str) and channel:
                if channel in owner:
                    out.append(
                        f"signals.{name}.channel: {channel!r} is already mapped to {owner[channel]}"
                    )
                owner.setdefault(channel, name)
    meta = doc.get("meta")
    if isinstance(meta, dict):
        for key in meta:
            if key == "run_id":
                out.append("meta.run_id: the run id is the file's stem, not a profile key")
            elif key not in pf.META_KEYS:
                out.append(
                    f"meta.{key}: " + str(pf.unknown_name("metadata key", key, pf.META_KEYS))
                )
    pattern = doc.get("run_id_pattern")
    if isinstance(pattern, str):
        try:
            pf.compile_pattern(pattern)
        except ValueError as exc:
            out.append(str(exc))
    return out


def _what(value) -> str:
    """A YAML value in words: ``nothing``, ``a list``, ``the text 'abc'``, ``the number 3``."""
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"{str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {value:g}"
    if isinstance(value, str):
        return f"the text {value!r}"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


#: What each pydantic error type expects, in the profile's words.
EXPECTED = {
    "string_type": "text",
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "a whole number",
    "int_parsing": "a whole number",
    "int_from_float": "a whole number",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "tuple_type": "a list of two numbers, [a, b]",
    "list_type": "a list",
    "too_short": "a list of two numbers, [a, b]",
    "too_long": "a list of two numbers, [a, b]",
    "dict_type": "a mapping of keys",
    "model_type": "a mapping of keys",
    "model_attributes_type": "a mapping of keys",
    "finite_number": "a finite number",
}
#: Parts pydantic adds to a location for the members of a union (``meta.rig.str``).
_UNION_PARTS = {"str", "float", "int", "bool", "none"}


def _section(loc: list[str], model) -> str:
    """What a mapping at ``loc`` holds, for the message of a missing or mistyped mapping."""
    if loc == ["signals"]:
        return "a mapping of signal: {channel: ...}"
    if len(loc) == 2 and loc[0] == "signals":
        return "a mapping {channel: ..., unit: ...}"
    if loc == ["time"]:
        return "one of {waveform: true}, {channel: NAME}, {rate_hz: RATE}"
    return "a mapping of keys"


def _line(error: dict, model) -> tuple[str, str]:
    loc = [str(p) for p in error["loc"]]
    while loc and (loc[-1] in _UNION_PARTS or "[" in loc[-1]):
        loc.pop()
    where = ".".join(loc) or "profile"
    kind, value = error["type"], error.get("input")
    if kind == "extra_forbidden":
        parent = _model_at(model, loc[:-1])
        valid = [v for v in (parent.model_fields if parent else []) if v != "path"]
        what = "signal" if loc[:-1] == ["signals"] else "key"
        return where, (
            f"{where}: unknown {what} {loc[-1]!r}{pf.nearest(loc[-1], valid)}; "
            f"valid: {', '.join(valid)}"
        )
    if kind == "literal_error":
        expected = re.findall(r"'([^']*)'", error.get("ctx", {}).get("expected", ""))
        return where, (
            f"{where}: {value!r} is not one of {', '.join(expected)}{pf.nearest(value, expected)}"
        )
    if kind == "missing":
        required = " (a required signal)" if loc[:1] == ["signals"] and len(loc) == 2 else ""
        return where, f"{where} is missing{required}"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return where, f"{where}: expected {_section(loc, model)}, not {_what(value)}"
    if loc[:1] == ["meta"] and kind in EXPECTED:
        return where, f"{where}: expected text, a number or true/false, not {_what(value)}"
    if kind in EXPECTED:
        return where, f"{where}: expected {EXPECTED[kind]}, not {_what(value)}"
    ctx = error.get("ctx", {})
    bounds = {
        "greater_than": f"must be greater than {ctx.get('gt')}",
        "greater_than_equal": f"must be {ctx.get('ge')} or more",
        "string_too_short": "must not be empty",
        "string_too_long": f"must be {ctx.get('max_length')} character(s) at most",
    }
    if kind in bounds:
        return where, f"{where}: {bounds[kind]} (got {_what(value)})"
    if kind == "value_error":
        msg = str(ctx.get("error", "")) or error["msg"].split(", ", 1)[-1]
        return where, f"{where}: {msg}"
    return where, f"{where}: {_what(value)} is not a valid value"


def schema_messages(errors: list[dict], model, found: list[str] = ()) -> list[str]:
    """One line per pydantic error, one per key, in the profile's words.

    A key reported missing is left out when an unknown key next to it is its
    nearest name (the typo's line says it), and so is a line ``found`` holds.
    """
    lines: dict[str, str] = {}
    for error in errors:
        where, line = _line(error, model)
        lines.setdefault(where, line)
    typos = set()
    for where, line in lines.items():
        m = re.search(r"unknown (?:signal|key) .*?\(did you mean '([^']+)'\?\)", line)
        if m:
            parent = where.rsplit(".", 1)[0] if "." in where else ""
            typos.add(f"{parent}.{m.group(1)}" if parent else m.group(1))
    return [
        line
        for where, line in lines.items()
        if not (line.endswith(("is missing", "(a required signal)")) and where in typos)
        and line not in found
    ]


def _model_at(model, loc: list[str]) -> type[BaseModel] | None:
    for part in loc:
        field = model.model_fields.get(part)
        if field is None:
            return None
        ann = field.annotation
        args = getattr(ann, "__args__", ())
        model = next(
            (a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)), None
        )
        if model is None:
            return None
    return model
