"""Validation of a parameter set on a campaign (``eer validate``): metrics per run and mode."""

from pipeline.lazy import exports

#: public names -> their modules, imported on first use (pipeline.lazy): the light
#: modules of this package (an eer command's options) load without numpy
_LAZY = {
    "COLUMNS": "pipeline.validate.core",
    "metrics_frame": "pipeline.validate.core",
    "summary": "pipeline.validate.core",
    "validate_run": "pipeline.validate.core",
    "nrmse": "pipeline.validate.metrics",
    "run_metrics": "pipeline.validate.metrics",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = exports(__name__, _LAZY)
