"""Bench profiles: how another bench's log (TDMS, LVM, CSV) maps onto the run table.

A profile is a small YAML file (docs/bench-profile.md, docs/ingest.md):
which channel feeds which signal, in which unit, gauge or absolute, with an
optional linear voltage scaling, where the time comes from and the run
metadata. It is validated strictly (its types with a pydantic schema, the rest
in :mod:`pipeline.ingest.profile_check`): every unknown key, signal, unit or
reference is a line of one error naming the profile file, the key and the
nearest valid name (``signals.forse: unknown signal 'forse' (did you mean
'force'?)``).

>>> prof = load_profile("bench.yaml")            # doctest: +SKIP
>>> prof.signals["p_a"].channel
'PT1 chamber a'
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from pipeline.errors import InputError
from pipeline.ingest import units
from pipeline.ingest.profile_terms import (  # noqa: F401  (the profile's words, re-exported)
    FORMATS,
    KIND,
    MASS_FLOW_UNITS,
    META_KEYS,
    OPTIONAL_SIGNALS,
    OTHER_UNITS,
    PRESSURE_UNITS,
    REQUIRED_SIGNALS,
    SIGNALS,
    UNITS,
    VALVE_THRESHOLD,
    VOLTS_TOLERANCE,
    compile_pattern,
    delimiter_named,
    nearest,
    references,
    unit_defects,
    unit_kind,
    unit_named,
    unknown_name,
)


class ProfileError(InputError):
    """The profile breaks the schema: one line ``PROFILE: defect`` per defect.

    Attributes
    ----------
    defects : list of str
        Each defect, naming the key and the nearest valid name.
    """

    def __init__(self, path, defects):
        self.defects = [defects] if isinstance(defects, str) else list(defects)
        super().__init__(path, "; ".join(self.defects))
        self.args = ("\n".join(self.lines),)

    @property
    def lines(self) -> list[str]:
        """``PROFILE: defect``, one per defect."""
        return [f"{self.path}: {d}" for d in self.defects]

    def __str__(self) -> str:
        return self.args[0]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Signal(_Strict):
    """One signal's channel and conversion.

    Attributes
    ----------
    channel : str
        The log's channel (TDMS channel, LVM or CSV column name).
    unit : str, optional
        Unit of the signal's value (after the voltage scaling). For a sensor
        without ``volts``, when left out, the unit the file states for the
        channel (TDMS ``unit_string``, LVM ``Y_Unit_Label``, a CSV header's
        ``[unit]`` or units row). Not used for valves.
    reference : str, optional
        ``gauge`` or ``absolute`` for pressures, ``ANR`` for volume flows.
    volts : (float, float), optional
        Sensor output span [V]; with ``range`` the channel holds a voltage.
    range : (float, float), optional
        Signal values at ``volts[0]`` and ``volts[1]`` [``unit``]; without
        ``volts``, the sensor's measuring range [``unit``]. A channel at the
        top of it is flagged in ``warnings``.
    threshold : float, optional
        Valves: the channel value above which the valve is energised (default 0.5).
    """

    channel: str = Field(min_length=1)
    unit: str | None = None
    reference: str | None = None
    volts: tuple[float, float] | None = None
    range: tuple[float, float] | None = None
    threshold: float | None = None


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
    """How a CSV log is written: delimiter, decimal mark, encoding, preamble lines.

    ``encoding`` None: detected (UTF-8, else the code page charset-normalizer
    finds, Windows-1252 on a tie); ``skip_rows``: the lines before the header.
    """

    delimiter: str = Field(default=",", min_length=1, max_length=1)
    decimal: Literal[".", ","] = "."
    encoding: str | None = None
    skip_rows: int = Field(default=0, ge=0)

    @field_validator("delimiter", mode="before")
    @classmethod
    def _named(cls, value):
        return delimiter_named(value) if isinstance(value, str) else value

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

    @model_validator(mode="after")
    def _consistent(self):
        from pipeline.ingest.profile_check import defects

        found = defects(self.model_dump(exclude={"path"}))
        if found:
            raise ValueError("\n".join(found))
        return self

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
    if "signals" in doc and doc["signals"] is None:  # each missing signal is named
        doc["signals"] = {}
    if isinstance(doc.get("meta"), dict):  # YAML reads an unquoted date as a datetime
        doc["meta"] = {
            k: v.isoformat() if isinstance(v, (datetime.date, datetime.datetime)) else v
            for k, v in doc["meta"].items()
        }
    from pipeline.ingest.profile_check import defects, schema_messages

    found = defects(doc)
    try:
        prof = Profile.model_validate({**doc, "path": str(path)})
    except ValidationError as exc:
        # the whole-profile check (loc ()) repeats ``found``
        errors = [e for e in exc.errors() if e["loc"]]
        found = schema_messages(errors, Profile, found) + found
    if found:
        raise ProfileError(path, found)
    return prof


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


#: A reading within this fraction of the span from its top is at the end of the range.
TOP_FRACTION = 0.005


def _share(mask: np.ndarray, t: np.ndarray) -> str:
    i = int(np.flatnonzero(mask)[0])
    k = int(mask.sum())
    return f"for {k} sample(s) ({100.0 * k / len(mask):.2g} %), first at {t[i] - t[0]:.3f} s"


def span_flags(name: str, sig: Signal, unit: str, values: np.ndarray, t: np.ndarray) -> list[str]:
    """Flags of a channel at the top of its profile span or beyond it.

    With ``volts`` the channel's voltage is compared with the sensor's span,
    without it the value with ``range`` [``unit``]. Beyond either end by more
    than :data:`VOLTS_TOLERANCE` of the span is ``out of range``; within
    :data:`TOP_FRACTION` of the end that maps to the top of ``range`` (or past
    it, up to the tolerance) is ``at the end of its span`` (a clipped sensor).

    Parameters
    ----------
    name : str
        The signal (``p_a`` ...).
    sig : Signal
    unit : str
        The signal's unit (of ``range``).
    values : ndarray
        The channel's readings [V with ``volts``, else ``unit``].
    t : ndarray
        Their times [s].

    Returns
    -------
    list of str
        ``warnings`` lines naming the signal, the count and share of samples.
    """
    if sig.range is None:
        return []
    lo, hi = sig.range
    ends = sig.volts if sig.volts is not None else sig.range
    top = ends[1] if hi >= lo else ends[0]
    bottom = ends[0] if hi >= lo else ends[1]
    what = "voltage " if sig.volts is not None else ""
    u = "V" if sig.volts is not None else unit
    width = abs(ends[1] - ends[0])
    sign = 1.0 if top > bottom else -1.0
    with np.errstate(invalid="ignore"):
        beyond = sign * (values - top) > VOLTS_TOLERANCE * width
        below = sign * (bottom - values) > VOLTS_TOLERANCE * width
        at_top = (sign * (values - top) >= -TOP_FRACTION * width) & ~beyond
    flags = []
    if at_top.any():
        end = f"span ({top:g} V, {max(lo, hi):g} {unit})" if what else f"range ({top:g} {unit})"
        flags.append(f"{name}: sensor {what}at the end of its {end} {_share(at_top, t)}")
    out = beyond | below
    if out.any():
        flags.append(
            f"{name}: sensor {what}out of range (outside {ends[0]:g} to {ends[1]:g} {u} by "
            f"more than {VOLTS_TOLERANCE:.0%} of the span) {_share(out, t)}"
        )
    return flags
