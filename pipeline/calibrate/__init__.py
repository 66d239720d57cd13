"""Calibration of the EER model on a campaign (``eer fit``).

Public API: ``load_fit_config``, ``fit_campaign``, ``write_params``, ``select_holdout``,
``default_holdout_points``.

Modules: ``config`` (the ``fit:`` section of params.yaml: its schema and the typed
``FitConfig``; the shared machinery is ``pipeline.config``), ``problem`` (runs prepared
for the fit, their simulation in worker processes, scaled residuals), ``objective``
(residual and Jacobian for lmfit, the Jacobian check), ``fitting`` (the stages of the
joint fit), ``stage`` (one fit stage: start and bounds, fit, uncertainty, flags),
``uncertainty`` (standard errors, flags), ``supply`` (the supply-line stage),
``params_file`` (the params.json writer), ``cli``. The default split is
:mod:`pipeline.campaign`'s, the runs are loaded by ``pipeline.ingest.reader.load_runs``.
"""

from pipeline.calibrate.config import FitConfig, load_fit_config
from pipeline.calibrate.fitting import FitResult, fit_campaign
from pipeline.calibrate.params_file import write_params
from pipeline.campaign import default_holdout_points, select_holdout

__all__ = [
    "FitConfig",
    "FitResult",
    "default_holdout_points",
    "fit_campaign",
    "load_fit_config",
    "select_holdout",
    "write_params",
]
