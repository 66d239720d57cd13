"""Simulated traces for the per-run figures when ``eer validate`` stored none.

The report reads stored results; the one exception is this fallback: when no
simulated trace of a run is stored (``sim/`` beside ``metrics.csv``), it
simulates the run from ``params.json`` with the very function ``eer validate``
scores (:func:`pipeline.validate.core.simulate_run`), with the validate
configuration of ``params.yaml`` (or its defaults), so the traces shown are
the ones the metrics were computed from. See docs/report.md.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

#: params.yaml looked up in the working folder, as ``eer validate`` does.
DEFAULT_CONFIG = "params.yaml"


def simulate_traces(
    run_path: str | Path, params_path: str | Path, modes: tuple[str, ...] | None = None
) -> tuple[dict[str, pd.DataFrame], list[str]]:
    """Simulate one stored run in each validation mode.

    Parameters
    ----------
    run_path : str or Path
        The run's Parquet file (``eer ingest`` output).
    params_path : str or Path
        Fitted parameter set (``params.json``).
    modes : tuple of str, optional
        Default: the modes of the validate configuration.

    Returns
    -------
    (dict of str to DataFrame, list of str)
        Simulated run tables by mode, and one message per mode that failed.
    """
    from pipeline.calibrate import adapter
    from pipeline.errors import EERError
    from pipeline.ingest import load_table
    from pipeline.validate.config import load_validate_config
    from pipeline.validate.core import simulate_run

    config = DEFAULT_CONFIG if Path(DEFAULT_CONFIG).exists() else None
    cfg = load_validate_config(config)
    run = load_table(run_path)
    params = adapter.load_parameter_set(str(params_path))
    traces: dict[str, pd.DataFrame] = {}
    errors: list[str] = []
    for mode in modes or tuple(cfg.modes):
        try:
            traces[mode] = simulate_run(run, params, mode, cfg.solver, cfg.controller, cfg.supply)
        except (EERError, ValueError, FloatingPointError) as exc:
            errors.append(f"{mode} simulation failed: {exc}")
    return traces, errors
