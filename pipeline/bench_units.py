"""The bench's metadata units and their SI views, defined once.

The ``eer.run`` / ``eer.rig`` records (and runs.csv, design.csv) state the operating
point in bench units: pressures in bar (supply gauge, critical a gauge difference),
the tank in litres, the geometry in millimetres. Those field names are a file contract
and stay; every consumer that computes takes the SI values from the properties of
:class:`SIViews`, which :class:`~pipeline.ingest.meta.RunMeta` and
:class:`~pipeline.model.operating.OperatingPoint` share, instead of converting itself.
"""

from __future__ import annotations

#: [Pa] per [bar].
PA_PER_BAR = 1e5
#: [m^3] per [L].
M3_PER_L = 1e-3
#: [m] per [mm].
M_PER_MM = 1e-3


class SIViews:
    """SI properties of a record with the ``eer.run`` fields in bench units.

    The record has ``supply_pressure_bar`` [bar gauge], ``critical_pressure_bar``
    [bar], ``tank_volume_l`` [L], ``ambient_pressure_pa`` [Pa abs] and ``bore_mm``,
    ``rod_mm``, ``stroke_mm`` [mm].
    """

    __slots__ = ()

    @property
    def supply_gauge_pa(self) -> float:
        """Regulator setting, gauge [Pa]."""
        return self.supply_pressure_bar * PA_PER_BAR

    @property
    def supply_abs_pa(self) -> float:
        """Regulator setting, absolute: gauge plus ambient [Pa]."""
        return self.supply_pressure_bar * PA_PER_BAR + self.ambient_pressure_pa

    @property
    def critical_pa(self) -> float:
        """Critical pressure p_b, a gauge difference [Pa]."""
        return self.critical_pressure_bar * PA_PER_BAR

    @property
    def setting_pa(self) -> float:
        """Tank setting, absolute: supply minus critical pressure plus ambient [Pa]."""
        return (
            self.supply_pressure_bar - self.critical_pressure_bar
        ) * PA_PER_BAR + self.ambient_pressure_pa

    @property
    def tank_volume_m3(self) -> float:
        """Recovery tank volume [m^3]."""
        return self.tank_volume_l * M3_PER_L

    @property
    def bore_m(self) -> float:
        """Cylinder bore [m]."""
        return self.bore_mm * M_PER_MM

    @property
    def rod_m(self) -> float:
        """Rod diameter [m]."""
        return self.rod_mm * M_PER_MM

    @property
    def stroke_m(self) -> float:
        """Stroke [m]."""
        return self.stroke_mm * M_PER_MM
