"""Validation of a parameter set on a campaign (``eer validate``): metrics per run and mode."""

from pipeline.validate.core import COLUMNS, metrics_frame, summary, validate_run
from pipeline.validate.metrics import nrmse, run_metrics

__all__ = ["COLUMNS", "metrics_frame", "nrmse", "run_metrics", "summary", "validate_run"]
