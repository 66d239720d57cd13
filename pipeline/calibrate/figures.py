"""The friction-map figure moved to :mod:`pipeline.friction_figure` (the report draws it
without the calibration); the name stays importable from here."""

from pipeline.friction_figure import plot_friction_map  # noqa: F401
