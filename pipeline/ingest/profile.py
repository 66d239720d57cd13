"""Bench profiles: how another bench's log (TDMS, LVM, CSV) maps onto the run table.

A profile is a small YAML file (docs/bench-profile.md, docs/ingest.md):
which channel feeds which signal, in which unit, gauge or absolute, with an
optional linear voltage scaling, where the time comes from and the run
metadata. It is validated strictly with a pydantic schema: an unknown key,
signal, unit or reference is an error naming the profile file, the key and
the nearest valid name (``signals.forse: unknown signal 'forse' (did you mean
'force'?)``).

>>> prof = load_profile("bench.yaml")            # doctest: +SKIP
>>> prof.signals["p_a"].channel
'PT1 chamber a'
"""

from __future__ import annotations

import datetime
import difflib
import re
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from pipeline.errors import InputError
from pipeline.ingest import units
from pipeline.ingest.meta import RIG_DEFAULTS, RUN_KEYS
from pipeline.schema import OUTPUT_SIGNALS

#: Signals a profile maps: the run table's columns after ``t``, in its order
#: (``pipeline.schema``); the force and the two flow meters are optional.
SIGNALS = OUTPUT_SIGNALS
OPTIONAL_SIGNALS = ("force", "q_supply", "q_tank")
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
#: Log formats a profile reads, with the file endings of each.
FORMATS = {"tdms": (".tdms",), "lvm": (".lvm",), "csv": (".csv", ".txt")}
#: Default valve threshold (a channel value above it = energised) [channel unit].
VALVE_THRESHOLD = 0.5
#: A voltage beyond the sensor's span by more than this fraction of it is flagged.
VOLTS_TOLERANCE = 0.02
#: Metadata keys a profile's ``meta:`` may set: the ``eer.run`` keys (run_id is the
#: file's stem) and the cylinder geometry of ``eer.rig``.
META_KEYS = tuple(k for k in RUN_KEYS if k != "run_id") + tuple(RIG_DEFAULTS)


class ProfileError(InputError):
    """The profile breaks the schema; the message names the file, the key and the fix."""


def nearest(name: str, valid) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``valid``, or ``''``."""
    match = difflib.get_close_matches(str(name), list(valid), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _unknown(what: str, value, valid) -> ValueError:
    return ValueError(
        f"unknown {what} {value!r}{nearest(value, valid)}; valid: {', '.join(map(str, valid))}"
    )


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Signal(_Strict):
    """One signal's channel and conversion.

    Attributes
    ----------
    channel : str
        The log's channel (TDMS channel, LVM or CSV column name).
    unit : str, optional
        Unit of the signal's value (after the voltage scaling); required for
        sensors, not used for valves.
    reference : str, optional
        ``gauge`` or ``absolute`` for pressures, ``ANR`` for volume flows.
    volts : (float, float), optional
        Sensor output span [V]; with ``range`` the channel holds a voltage.
    range : (float, float), optional
        Signal values at ``volts[0]`` and ``volts[1]`` [``unit``].
    threshold : float, optional
        Valves: the channel value above which the valve is energised (default 0.5).
    """

    channel: str = Field(min_length=1)
    unit: str | None = None
    reference: str | None = None
    volts: tuple[float, float] | None = None
    range: tuple[float, float] | None = None
    threshold: float | None = None

    @model_validator(mode="after")
    def _scaling(self):
        if (self.volts is None) != (self.range is None):
            raise ValueError("'volts' and 'range' go together (the sensor's linear scaling)")
        if self.volts is not None and self.volts[0] == self.volts[1]:
            raise ValueError(f"volts {list(self.volts)} is an empty span")
        return self


class Signals(_Strict):
    """The eleven signals; ``force``, ``q_supply`` and ``q_tank`` are optional."""

    p_a: Signal
    p_b: Signal
    p_t: Signal
    p_s: Signal
    x: Signal
    force: Signal | None = None
    q_supply: Signal | None = None
    q_tank: Signal | None = None
    val1: Signal
    val2: Signal
    val3: Signal

    @model_validator(mode="after")
    def _units(self):
        owner: dict[str, str] = {}
        for name in SIGNALS:
            sig = getattr(self, name)
            if sig is None:
                continue
            _check_signal(name, sig)
            if sig.channel in owner:
                raise ValueError(
                    f"signals.{name}.channel: {sig.channel!r} is already mapped to "
                    f"{owner[sig.channel]}"
                )
            owner[sig.channel] = name
        return self


def _check_signal(name: str, sig: Signal) -> None:
    kind = KIND[name]
    where = f"signals.{name}"
    if kind == "valve":
        for key in ("unit", "reference", "volts", "range"):
            if getattr(sig, key) is not None:
                raise ValueError(f"{where}.{key}: a valve takes only 'channel' and 'threshold'")
        return
    if sig.threshold is not None:
        raise ValueError(f"{where}.threshold: only valves (val1, val2, val3) take a threshold")
    if sig.unit is None:
        raise ValueError(f"{where}.unit is missing (one of {', '.join(UNITS[kind])})")
    if sig.unit not in UNITS[kind]:
        raise ValueError(f"{where}.unit: " + str(_unknown(f"{kind} unit", sig.unit, UNITS[kind])))
    if kind == "pressure":
        refs = units.PRESSURE_REFERENCES
    elif kind == "flow" and sig.unit not in MASS_FLOW_UNITS:
        refs = units.FLOW_REFERENCES
    else:
        refs = ()
    if refs and sig.reference is None:
        raise ValueError(f"{where}.reference is missing ({' or '.join(refs)})")
    if sig.reference is not None and sig.reference not in refs:
        if not refs:
            raise ValueError(f"{where}.reference: a {kind} in {sig.unit} takes no reference")
        raise ValueError(f"{where}.reference: " + str(_unknown("reference", sig.reference, refs)))


class Time(_Strict):
    """Where the samples' times come from: exactly one of the three."""

    waveform: bool | None = None
    channel: str | None = None
    rate_hz: float | None = Field(default=None, gt=0)

    @model_validator(mode="after")
    def _one(self):
        given = [
            k for k in ("waveform", "channel", "rate_hz") if getattr(self, k) not in (None, False)
        ]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of waveform: true, channel: NAME, rate_hz: RATE"
                + (f" (got {', '.join(given)})" if given else "")
            )
        return self


class CsvOptions(_Strict):
    """How a CSV log is written: delimiter, decimal mark, encoding, preamble lines."""

    delimiter: str = Field(default=",", min_length=1, max_length=1)
    decimal: Literal[".", ","] = "."
    encoding: str = "utf-8-sig"
    skip_rows: int = Field(default=0, ge=0)

    @model_validator(mode="after")
    def _distinct(self):
        if self.delimiter == self.decimal:
            raise ValueError(f"delimiter and decimal are both {self.delimiter!r}")
        return self


class Profile(_Strict):
    """A bench profile (docs/bench-profile.md). See :func:`load_profile`."""

    name: str = Field(min_length=1)
    format: Literal["tdms", "lvm", "csv"] | None = None
    group: str | None = None
    time: Time
    csv: CsvOptions = CsvOptions()
    signals: Signals
    meta: dict[str, str | float | int | bool] = {}
    run_id_pattern: str | None = None
    #: The file it was read from (set by :func:`load_profile`).
    path: str = ""

    @field_validator("meta")
    @classmethod
    def _meta_keys(cls, meta):
        for key in meta:
            if key == "run_id":
                raise ValueError("meta.run_id: the run id is the file's stem, not a profile key")
            if key not in META_KEYS:
                raise ValueError(f"meta.{key}: " + str(_unknown("metadata key", key, META_KEYS)))
        return meta

    @field_validator("run_id_pattern")
    @classmethod
    def _pattern(cls, pattern):
        if pattern is not None:
            compile_pattern(pattern)
        return pattern

    def mapped(self) -> dict[str, Signal]:
        """Signal name to its :class:`Signal`, for the signals the profile maps."""
        return {s: getattr(self.signals, s) for s in SIGNALS if getattr(self.signals, s)}

    def format_of(self, path: str | Path) -> str:
        """The format a log is read in: the profile's ``format``, else its file ending."""
        suffix = Path(path).suffix.lower()
        by_suffix = next((f for f, ends in FORMATS.items() if suffix in ends), None)
        if self.format is not None:
            if by_suffix is not None and by_suffix != self.format:
                raise InputError(
                    path,
                    f"profile {self.path or self.name} reads {self.format} logs, "
                    f"not {suffix} files",
                )
            return self.format
        if by_suffix is None:
            raise InputError(
                path,
                f"cannot tell the log format from the ending {suffix!r} "
                f"(set format: tdms, lvm or csv in profile {self.path or self.name})",
            )
        return by_suffix

    def suffixes(self) -> tuple[str, ...]:
        """File endings a folder is searched for with this profile."""
        return (
            FORMATS[self.format] if self.format else tuple(e for v in FORMATS.values() for e in v)
        )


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
                    + str(_unknown("metadata key", key, META_KEYS))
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


def _message(error: dict, model) -> str:
    """One readable line for a pydantic error, with the nearest valid name."""
    loc = [str(p) for p in error["loc"]]
    where = ".".join(loc) or "profile"
    kind = error["type"]
    if kind == "extra_forbidden":
        parent = _model_at(model, loc[:-1])
        valid = list(parent.model_fields) if parent else []
        valid = [v for v in valid if v != "path"]
        what = "signal" if loc[:-1] == ["signals"] else "key"
        return (
            f"{where}: unknown {what} {loc[-1]!r}{nearest(loc[-1], valid)}; "
            f"valid: {', '.join(valid)}"
        )
    if kind == "literal_error":
        expected = re.findall(r"'([^']*)'", error.get("ctx", {}).get("expected", ""))
        return (
            f"{where}: {error['input']!r} is not one of {', '.join(expected)}"
            f"{nearest(error['input'], expected)}"
        )
    if kind == "missing":
        return f"{where} is missing"
    msg = error["msg"].removeprefix("Value error, ")
    if kind == "value_error" and msg.startswith(("signals.", "meta.", "run_id_pattern")):
        return msg
    return f"{where}: {msg}"


def _model_at(model, loc: list[str]):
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


def load_profile(path: str | Path) -> Profile:
    """Read and validate a bench profile.

    Parameters
    ----------
    path : str or Path
        The profile's YAML file.

    Returns
    -------
    Profile

    Raises
    ------
    ProfileError
        The file is missing, not YAML, or breaks the schema: the message names
        the file, the key and the nearest valid name.
    """
    path = Path(path)
    try:
        text = path.read_text("utf-8")
    except FileNotFoundError:
        raise ProfileError(path, "bench profile not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError(path, f"bench profile cannot be read ({exc})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark else ""
        raise ProfileError(path, f"bench profile is not valid YAML{at}") from None
    if not isinstance(doc, dict):
        raise ProfileError(path, "bench profile is not a YAML mapping of keys")
    if "path" in doc:
        raise ProfileError(path, "unknown key 'path'")
    for key in ("meta", "csv"):  # a section with every line commented out
        if key in doc and doc[key] is None:
            del doc[key]
    if isinstance(doc.get("meta"), dict):  # YAML reads an unquoted date as a datetime
        doc["meta"] = {
            k: v.isoformat() if isinstance(v, (datetime.date, datetime.datetime)) else v
            for k, v in doc["meta"].items()
        }
    try:
        return Profile.model_validate({**doc, "path": str(path)})
    except ValidationError as exc:
        raise ProfileError(path, _message(exc.errors()[0], Profile)) from None


# --- conversion of channel values to the run table's SI columns ----------------------


def linear(sig: Signal, p_amb: float) -> tuple[float, float]:
    """``(scale, offset)`` so that the SI value is ``scale * channel + offset``.

    Folds the voltage scaling (``volts`` to ``range``) and the unit conversion
    into one affine map: pressures to absolute [Pa] (``p_amb`` added to gauge
    readings), lengths to [m], forces to [N], flows to mass flows [kg/s].

    Parameters
    ----------
    sig : Signal
        A sensor signal (not a valve).
    p_amb : float
        Ambient pressure, absolute [Pa].
    """
    if sig.volts is not None:
        (v0, v1), (lo, hi) = sig.volts, sig.range
        a, b = (hi - lo) / (v1 - v0), lo - v0 * (hi - lo) / (v1 - v0)
    else:
        a, b = 1.0, 0.0
    unit = sig.unit
    if unit in PRESSURE_UNITS:
        s, off = PRESSURE_UNITS[unit], (p_amb if sig.reference == "gauge" else 0.0)
    elif unit in units.LENGTH_UNITS:
        s, off = units.length_to_m(unit), 0.0
    elif unit in units.FORCE_UNITS:
        s, off = units.force_to_n(unit), 0.0
    elif unit in MASS_FLOW_UNITS:
        s, off = MASS_FLOW_UNITS[unit], 0.0
    else:
        s, off = units.flow_to_kg_s(unit, sig.reference), 0.0
    return a * s, b * s + off


def volts_outside(sig: Signal, values: np.ndarray) -> np.ndarray:
    """Samples whose voltage is beyond the sensor's span by more than 2 % of it."""
    v0, v1 = sorted(sig.volts)
    tol = VOLTS_TOLERANCE * (v1 - v0)
    with np.errstate(invalid="ignore"):
        return (values < v0 - tol) | (values > v1 + tol)
