"""Calibration of the EER model on a campaign (``eer fit``).

Public API: ``load_fit_config``, ``fit_campaign``, ``write_params``, ``select_holdout``,
``default_holdout_points``.
"""

from pipeline.calibrate.config import FitConfig, load_fit_config
from pipeline.calibrate.fitting import FitResult, fit_campaign
from pipeline.calibrate.holdout import default_holdout_points, select_holdout
from pipeline.calibrate.params_file import write_params

__all__ = [
    "FitConfig",
    "FitResult",
    "default_holdout_points",
    "fit_campaign",
    "load_fit_config",
    "select_holdout",
    "write_params",
]
