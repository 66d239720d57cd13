"""Operating point of a run: the bench settings and the rig geometry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.bench_units import SIViews
from pipeline.errors import ParameterError
from pipeline.model.layout import N_G


def _flag(value) -> bool:
    if isinstance(value, str):
        v = value.strip().lower()
        if v in ("true", "1", "yes"):
            return True
        if v in ("false", "0", "no"):
            return False
        raise ParameterError(f"recovery flag {value!r} is neither true nor false")
    return bool(value)


@dataclass(frozen=True)
class OperatingPoint(SIViews):
    """Settings of one run (bench units, as in the ``eer.run`` metadata).

    The SI values are properties (:class:`~pipeline.bench_units.SIViews`) and the areas.

    Attributes
    ----------
    supply_pressure_bar : float
        Regulator setting, gauge [bar].
    critical_pressure_bar : float
        Critical pressure p_b, a gauge difference [bar].
    tank_volume_l : float
        Recovery tank volume [L].
    load_mass_kg : float
        Moving mass M [kg].
    ambient_pressure_pa : float
        Ambient pressure, absolute [Pa].
    ambient_temperature_k : float
        Ambient temperature [K].
    recovery : bool
        True: exhaust recovery run; False: conventional exhaust.
    bore_mm, rod_mm, stroke_mm : float
        Cylinder geometry [mm].
    """

    supply_pressure_bar: float = 6.0
    critical_pressure_bar: float = 1.0
    tank_volume_l: float = 4.0
    load_mass_kg: float = 30.0
    ambient_pressure_pa: float = 101_000.0
    ambient_temperature_k: float = 293.0
    recovery: bool = True
    bore_mm: float = 63.0
    rod_mm: float = 20.0
    stroke_mm: float = 200.0

    def __post_init__(self):
        for name in (
            "supply_pressure_bar",
            "critical_pressure_bar",
            "tank_volume_l",
            "load_mass_kg",
            "ambient_pressure_pa",
            "ambient_temperature_k",
            "bore_mm",
            "rod_mm",
            "stroke_mm",
        ):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(f"operating point: {name} = {v!r} is not a finite number")
        for name in ("supply_pressure_bar", "tank_volume_l", "load_mass_kg"):
            if getattr(self, name) <= 0:
                raise ParameterError(
                    f"operating point: {name} = {getattr(self, name):g} must be positive"
                )
        if self.critical_pressure_bar < 0:
            raise ParameterError(
                f"operating point: critical_pressure_bar = {self.critical_pressure_bar:g} "
                "must not be negative"
            )
        if self.recovery and self.critical_pressure_bar >= self.supply_pressure_bar:
            # the tank is charged while p_s - p_t > p_b: with p_b >= p_s (gauge) its
            # setting p_s - p_b is at or below ambient, and no air is ever recovered
            raise ParameterError(
                f"operating point: critical_pressure_bar = {self.critical_pressure_bar:g} "
                f"must be below supply_pressure_bar = {self.supply_pressure_bar:g} "
                "(the tank setting p_s - p_b would be at or below ambient)"
            )
        if not 0 < self.rod_mm < self.bore_mm or self.stroke_mm <= 0:
            raise ParameterError("operating point: need 0 < rod < bore and stroke > 0")

    @classmethod
    def from_meta(cls, meta) -> OperatingPoint:
        """Build from a ``RunMeta`` (attributes) or a mapping of ``eer.run`` strings."""

        def get(key, default=None):
            if isinstance(meta, dict):
                v = meta.get(key, default)
            else:
                v = getattr(meta, key, default)
            return default if v is None or v == "" else v

        try:
            return cls(
                supply_pressure_bar=float(get("supply_pressure_bar")),
                critical_pressure_bar=float(get("critical_pressure_bar")),
                tank_volume_l=float(get("tank_volume_l")),
                load_mass_kg=float(get("load_mass_kg", 30.0)),
                ambient_pressure_pa=float(get("ambient_pressure_pa", 101_000.0)),
                ambient_temperature_k=float(get("ambient_temperature_k", 293.0)),
                recovery=_flag(get("recovery", True)),
                bore_mm=float(get("bore_mm", 63.0)),
                rod_mm=float(get("rod_mm", 20.0)),
                stroke_mm=float(get("stroke_mm", 200.0)),
            )
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"run metadata does not give an operating point: {exc}") from exc

    # SI views
    @property
    def area_a(self) -> float:
        """Piston area on the cap side A_a [m^2]."""
        return math.pi / 4 * self.bore_m**2

    @property
    def area_r(self) -> float:
        """Rod area A_r [m^2]."""
        return math.pi / 4 * self.rod_m**2

    @property
    def area_b(self) -> float:
        """Annulus area on the rod side A_b [m^2]."""
        return self.area_a - self.area_r

    def vector(self) -> np.ndarray:
        """The kernel's operating-point vector (layout.G_NAMES) [SI]."""
        g = np.array(
            [
                self.supply_abs_pa,
                self.critical_pa,
                self.tank_volume_m3,
                self.load_mass_kg,
                self.ambient_pressure_pa,
                self.ambient_temperature_k,
                self.area_a,
                self.area_b,
                self.area_r,
                self.stroke_m,
                self.bore_m,
                1.0 if self.recovery else 0.0,
                0.0,  # supply_input: set by the kernel when a measured p_s is replayed
                0.0,  # ps_slope
                0.0,  # nz_b, nz_choked, nz_subsonic, nz_laminar, S_t: set by the kernel
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,  # pe_guess, pe_slope: warm start of the exhaust junction (physics.rhs)
                0.0,
                0.0,  # line_settled: set by the kernel (physics.settle_exhaust_line)
            ],
            dtype=np.float64,
        )
        assert g.shape[0] == N_G
        return g
