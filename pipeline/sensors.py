"""The bench's sensors: ranges and accuracies (bench-log-format.md, paper Section 4).

Used by the readers (end-of-range flags), the energy uncertainty and the
calibration weights, so every module uses the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.schema import PRESSURE_COLUMNS  # noqa: F401  (the readers and report use it here)


@dataclass(frozen=True)
class Sensor:
    """One sensor of the bench.

    Attributes
    ----------
    name : str
        Column of the run table it feeds.
    unit : str
        SI unit of the column.
    low, high : float
        Measuring range in the column's unit (pressures: gauge [Pa]).
    accuracy : float
        Standard accuracy in the column's unit (the maximum error the maker
        states, taken as a standard uncertainty; see docs/energy.md).
    """

    name: str
    unit: str
    low: float
    high: float
    accuracy: float


#: Pressure sensors: gauge 0 to 1 MPa, 1 % of full scale = 0.01 MPa.
PRESSURE = Sensor("p", "Pa", 0.0, 1.0e6, 1.0e4)
#: Displacement sensor: ±5 µm. Range: the 300 mm transducer (KA-300).
DISPLACEMENT = Sensor("x", "m", 0.0, 0.300, 5e-6)
#: Force sensor: 3 to 3000 N (either sign), ±1.5 N (0.05 % F.S.).
FORCE = Sensor("force", "N", -3000.0, 3000.0, 1.5)
#: Flow sensors: the bench contract states no accuracy; 3 % of reading is the
#: assumption used throughout (typical thermal mass-flow meters), see docs/energy.md.
FLOW_RELATIVE_ACCURACY = 0.03
