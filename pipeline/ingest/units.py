"""Unit conversion of the bench channels to SI, done once at the edge.

Pressures to absolute [Pa], lengths to [m], forces to [N], volume flows in
L/min ANR to mass flows [kg/s].
"""

from __future__ import annotations

from pipeline.constants import RHO_ANR

#: Pressure units to [Pa].
PRESSURE_UNITS = {"Pa": 1.0, "kPa": 1.0e3, "MPa": 1.0e6, "bar": 1.0e5, "mbar": 1.0e2}
#: Length units to [m].
LENGTH_UNITS = {"m": 1.0, "mm": 1.0e-3, "um": 1.0e-6, "µm": 1.0e-6, "cm": 1.0e-2}
#: Force units to [N].
FORCE_UNITS = {"N": 1.0, "kN": 1.0e3}
#: Volume-flow units (at the ANR reference) to [m^3/s].
FLOW_UNITS = {"L/min": 1.0e-3 / 60.0, "l/min": 1.0e-3 / 60.0, "m3/s": 1.0, "m3/h": 1.0 / 3600.0}
#: Flow references understood; ANR = 100 kPa absolute, 20 °C (ISO 8778).
FLOW_REFERENCES = ("ANR",)
PRESSURE_REFERENCES = ("gauge", "absolute")


class UnitError(ValueError):
    """A unit or reference the readers do not know."""


def _lookup(table: dict[str, float], unit: str | None, what: str) -> float:
    if unit is None or unit == "":
        raise UnitError(f"no unit given for {what}")
    try:
        return table[unit]
    except KeyError:
        raise UnitError(f"unknown unit {unit!r} for {what} (known: {', '.join(table)})") from None


def pressure_to_pa_abs(unit: str | None, reference: str | None, p_amb: float):
    """Return ``(scale, offset)`` so that ``p_abs [Pa] = scale * value + offset``.

    Parameters
    ----------
    unit : str
        One of :data:`PRESSURE_UNITS`.
    reference : str
        ``gauge`` or ``absolute``.
    p_amb : float
        Ambient pressure, absolute [Pa]; added to gauge readings.
    """
    scale = _lookup(PRESSURE_UNITS, unit, "pressure")
    if reference not in PRESSURE_REFERENCES:
        raise UnitError(
            f"pressure reference {reference!r} is not 'gauge' or 'absolute'"
            if reference
            else "no pressure reference (gauge or absolute) given"
        )
    return scale, (p_amb if reference == "gauge" else 0.0)


def length_to_m(unit: str | None) -> float:
    """Scale factor from ``unit`` to [m]."""
    return _lookup(LENGTH_UNITS, unit, "displacement")


def force_to_n(unit: str | None) -> float:
    """Scale factor from ``unit`` to [N]."""
    return _lookup(FORCE_UNITS, unit, "force")


def flow_to_kg_s(unit: str | None, reference: str | None) -> float:
    """Scale factor from a volume flow at ANR in ``unit`` to a mass flow [kg/s]."""
    scale = _lookup(FLOW_UNITS, unit, "flow")
    if reference not in FLOW_REFERENCES:
        raise UnitError(
            f"flow reference {reference!r} is not ANR" if reference else "no flow reference given"
        )
    return scale * RHO_ANR
