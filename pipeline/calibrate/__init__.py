"""Calibration of the EER model on a campaign (``eer fit``).

Public API: ``load_fit_config``, ``fit_campaign``, ``write_params``, ``select_holdout``,
``default_holdout_points``.

Modules: ``config`` (the ``fit:`` section of params.yaml: its schema and the typed
``FitConfig``; the shared machinery is ``pipeline.config``), ``problem`` (runs prepared
for the fit, their simulation in worker processes, scaled residuals), ``objective``
(residual and Jacobian for lmfit, the Jacobian check), ``fitting`` (the stages of the
joint fit), ``stage`` (one fit stage: start and bounds, fit, uncertainty, flags),
``trust`` (the trust stage: standard errors, profile likelihoods, subset
refits, the verdicts on each parameter), ``supply`` (the supply-line stage),
``params_file`` (the params.json writer), ``cli``. The default split is
:mod:`pipeline.campaign`'s, the runs are loaded by ``pipeline.ingest.reader.load_runs``.
"""

from pipeline.lazy import exports

#: public names -> their modules, imported on first use (pipeline.lazy): the light
#: modules of this package (an eer command's options) load without numpy
_LAZY = {
    "FitConfig": "pipeline.calibrate.config",
    "load_fit_config": "pipeline.calibrate.config",
    "FitResult": "pipeline.calibrate.fitting",
    "fit_campaign": "pipeline.calibrate.fitting",
    "write_params": "pipeline.calibrate.params_file",
    "default_holdout_points": "pipeline.campaign",
    "select_holdout": "pipeline.campaign",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = exports(__name__, _LAZY)
