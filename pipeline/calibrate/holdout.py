"""The fixed cross-validation split: moved to :mod:`pipeline.campaign` (validate and the
benchmarks use it without the calibration); the names stay importable from here."""

from pipeline.campaign import (  # noqa: F401
    CRITICAL_LEVELS_BAR,
    SUPPLY_LEVELS_BAR,
    TANK_LEVELS_L,
    default_holdout_points,
    select_holdout,
)
