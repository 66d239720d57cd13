"""Run metadata (the ``eer.run`` and ``eer.rig`` records), parsed and validated."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from datetime import datetime

from pipeline.bench_units import SIViews

#: Keys of the ``eer.run`` record, in the order of bench-log-format.md.
RUN_KEYS = (
    "run_id",
    "supply_pressure_bar",
    "critical_pressure_bar",
    "tank_volume_l",
    "load_mass_kg",
    "ambient_pressure_pa",
    "ambient_temperature_k",
    "recovery",
    "date",
    "rig",
    "notes",
)
#: ``eer.rig`` defaults [mm] (bench-log-format.md).
RIG_DEFAULTS = {"bore_mm": 63.0, "rod_mm": 20.0, "stroke_mm": 200.0}

# (key, low, high): plausible ranges; outside them the file is refused.
_NUMERIC = (
    ("supply_pressure_bar", 0.0, 10.0),
    ("critical_pressure_bar", 0.0, 10.0),
    ("tank_volume_l", 0.0, 1000.0),
    ("load_mass_kg", 0.0, 10000.0),
    ("ambient_pressure_pa", 50_000.0, 120_000.0),
    ("ambient_temperature_k", 200.0, 350.0),
)
#: the valid range of each numeric ``eer.run`` key, ``key -> (low, high)`` [bench units]
VALID_RANGES = {key: (low, high) for key, low, high in _NUMERIC}


class MetaError(ValueError):
    """The metadata break the contract; the message says which key and how."""


@dataclass(frozen=True)
class RunMeta(SIViews):
    """Metadata of one run, typed.

    The fields are the ``eer.run`` / ``eer.rig`` keys in bench units (a file contract);
    the SI values are properties (:class:`~pipeline.bench_units.SIViews`):
    ``supply_gauge_pa``, ``supply_abs_pa``, ``critical_pa``, ``setting_pa`` [Pa],
    ``tank_volume_m3`` [m^3], ``bore_m``, ``rod_m``, ``stroke_m`` [m].

    Attributes
    ----------
    run_id : str
    supply_pressure_bar : float
        Regulator setting, gauge [bar].
    critical_pressure_bar : float
        Critical pressure p_b, a gauge difference [bar].
    tank_volume_l : float
        Recovery tank volume [L].
    load_mass_kg : float
        Moving mass [kg].
    ambient_pressure_pa : float
        Absolute ambient pressure [Pa].
    ambient_temperature_k : float
        Ambient temperature [K].
    recovery : bool
        False for a conventional exhaust run.
    date, rig, notes : str
    bore_mm, rod_mm, stroke_mm : float
        Cylinder geometry [mm] (``eer.rig`` or its defaults).
    """

    run_id: str
    supply_pressure_bar: float
    critical_pressure_bar: float
    tank_volume_l: float
    load_mass_kg: float
    ambient_pressure_pa: float
    ambient_temperature_k: float
    recovery: bool
    date: str
    rig: str
    notes: str
    bore_mm: float = RIG_DEFAULTS["bore_mm"]
    rod_mm: float = RIG_DEFAULTS["rod_mm"]
    stroke_mm: float = RIG_DEFAULTS["stroke_mm"]

    def to_strings(self) -> dict[str, str]:
        """The ``eer.run`` keys as strings (as MCAP metadata requires)."""
        out = {}
        for key in RUN_KEYS:
            value = getattr(self, key)
            out[key] = ("true" if value else "false") if isinstance(value, bool) else str(value)
        return out

    def rig_strings(self) -> dict[str, str]:
        """The ``eer.rig`` keys as strings."""
        return {k: repr(float(getattr(self, k))) for k in RIG_DEFAULTS}

    def to_dict(self) -> dict:
        """All fields, typed."""
        return asdict(self)


def _as_str(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def parse_meta(run: dict | None, rig: dict | None = None) -> tuple[RunMeta, list[str]]:
    """Parse and validate ``eer.run`` (and the optional ``eer.rig``).

    Parameters
    ----------
    run : dict
        Key to value (strings per the contract; numbers from a JSON sidecar are
        accepted too).
    rig : dict, optional
        ``eer.rig`` keys; defaults apply to the missing ones.

    Returns
    -------
    meta : RunMeta
    warnings : list of str

    Raises
    ------
    MetaError
        A key missing, a value that does not parse or is out of range.
    """
    if run is None:
        raise MetaError("no eer.run metadata record")
    if not isinstance(run, dict):
        raise MetaError("eer.run metadata is not a key/value object")
    warnings: list[str] = []
    run = {k: _as_str(v) for k, v in run.items() if v is not None}
    missing = [k for k in RUN_KEYS if k not in run and k != "notes"]
    if missing:
        raise MetaError(f"eer.run metadata lacks key(s) {', '.join(missing)}")
    if "notes" not in run:
        warnings.append("eer.run has no 'notes' key (taken as empty)")
    values: dict = {"run_id": run["run_id"].strip()}
    if not values["run_id"] or any(c in values["run_id"] for c in '/\\:*?"<>|'):
        raise MetaError(f"eer.run run_id {run['run_id']!r} is empty or not a valid file name")
    for key, low, high in _NUMERIC:
        try:
            number = float(run[key])
        except ValueError:
            raise MetaError(f"eer.run {key} = {run[key]!r} is not a number") from None
        if not math.isfinite(number) or not low <= number <= high:
            raise MetaError(f"eer.run {key} = {run[key]!r} is outside [{low:g}, {high:g}]")
        values[key] = number
    if values["tank_volume_l"] <= 0:
        raise MetaError(f"eer.run tank_volume_l = {run['tank_volume_l']!r} must be positive")
    recovery = run["recovery"].strip().lower()
    if recovery not in ("true", "false"):
        raise MetaError(f"eer.run recovery = {run['recovery']!r} is not 'true' or 'false'")
    values["recovery"] = recovery == "true"
    try:
        datetime.fromisoformat(run["date"].replace("Z", "+00:00"))
    except ValueError:
        raise MetaError(f"eer.run date = {run['date']!r} is not an ISO 8601 time") from None
    values["date"] = run["date"]
    values["rig"] = run["rig"]
    values["notes"] = run.get("notes", "")
    rig = dict(rig or {})
    for key, default in RIG_DEFAULTS.items():
        raw = rig.pop(key, None)
        if raw is None:
            values[key] = default
            continue
        try:
            number = float(raw)
        except (TypeError, ValueError):
            raise MetaError(f"eer.rig {key} = {raw!r} is not a number") from None
        if not math.isfinite(number) or number <= 0:
            raise MetaError(f"eer.rig {key} = {raw!r} must be a positive length")
        values[key] = number
    if rig:
        warnings.append(f"eer.rig has unknown key(s) {', '.join(sorted(rig))} (ignored)")
    if values["rod_mm"] >= values["bore_mm"]:
        raise MetaError("eer.rig rod_mm must be smaller than bore_mm")
    return RunMeta(**values), warnings


def meta_field_names() -> list[str]:
    """Names of the RunMeta fields."""
    return [f.name for f in fields(RunMeta)]
