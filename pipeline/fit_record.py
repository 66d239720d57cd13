"""``params.json`` read once, into a typed record.

``eer fit`` writes params.json (:mod:`pipeline.calibrate.params_file`, the writer and
its keys are a contract: docs/contracts.md); ``eer validate``, ``eer design``, the
report and the run summary read it here, never by hand. The shapes are the writer's:

- ``fit``: the fit's statistics; ``fit.status`` is ``success`` or
  ``stopped-at-nfev-limit`` (:mod:`pipeline.schema`); a file without a ``fit`` record
  but with ``parameters`` (a hand-made set) counts as ``success``;
- ``parameters``: name to entry (``value``, ``unit``, ``vary``, ``stderr``, ``min``,
  ``max``, ``ci95`` ``[lo, hi]``, ``identified``, ``reason``, ``stage``, ``at_bound``);
- ``runs``: ``{"fit": [run ids], "holdout": [run ids], "failed": [failed runs]}``;
- ``failed_runs``: the failed runs again, a list of ``{"run_id": str, "reason": str}``
  (read from ``failed_runs``, else from ``runs.failed``).

A document that breaks these shapes raises :class:`FitRecordError` naming the key.
This module imports nothing from the model or the calibration.
"""

from __future__ import annotations

import json
import logging
import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.errors import FitError
from pipeline.schema import FIT_STATUS_NFEV, FIT_STATUS_OK

_log = logging.getLogger(__name__)


class FitRecordError(FitError):
    """A params.json document does not have the shape the writer gives it."""


@dataclass(frozen=True)
class FailedRun:
    """A run the fit left out because it failed (``run_id``, ``reason`` in words)."""

    run_id: str
    reason: str


@dataclass(frozen=True)
class FitParameter:
    """One entry of ``parameters`` (units: the parameter's own, ``unit``).

    Attributes
    ----------
    name, unit : str
    value : float or None
    vary : bool
        True for a parameter the fit moved.
    stderr : float or None
        Standard error [unit]; None where undefined.
    min, max : float or None
        Bounds [unit].
    ci95 : (float or None, float or None) or None
        95 % interval [unit] (None: the file states none).
    identified : bool or None
        None where the file does not say.
    reason, stage : str
        Why (not) identified; ``supply`` for the supply stage's parameters, else ''.
    at_bound : bool
    """

    name: str
    value: float | None
    unit: str = ""
    vary: bool = False
    stderr: float | None = None
    min: float | None = None
    max: float | None = None
    ci95: tuple[float | None, float | None] | None = None
    identified: bool | None = None
    reason: str = ""
    stage: str = ""
    at_bound: bool = False


@dataclass(frozen=True)
class FitRecord:
    """A params.json document, typed.

    Attributes
    ----------
    source : str
        File it was read from (messages).
    status : str or None
        ``fit.status`` (see the module docstring); None when the document has neither a
        ``fit`` record nor ``parameters``.
    success : bool
        ``fit.success`` (True for a hand-made set without a ``fit`` record).
    message : str
        ``fit.message``.
    stats : dict
        The ``fit`` record as written (chisqr, redchi, nfev, trust, ...).
    parameters : dict of str to FitParameter
    runs_fit, runs_holdout : tuple of str
        Run ids the fit used and held out.
    failed_runs : tuple of FailedRun
    supply_stage : dict or None
        ``fit.supply_stage`` (the regulator fit's record), None without one.
    doc : dict
        The whole document (for the keys this record does not type: correlation,
        flags, friction_curve, config).
    """

    source: str
    status: str | None
    success: bool
    message: str = ""
    stats: dict = field(default_factory=dict)
    parameters: dict[str, FitParameter] = field(default_factory=dict)
    runs_fit: tuple[str, ...] = ()
    runs_holdout: tuple[str, ...] = ()
    failed_runs: tuple[FailedRun, ...] = ()
    supply_stage: dict | None = None
    doc: dict = field(default_factory=dict)

    @property
    def has_fit(self) -> bool:
        """True when the document has a ``fit`` record (written by ``eer fit``)."""
        return bool(self.stats)

    @property
    def stopped_at_nfev(self) -> bool:
        """True for a fit stopped at its evaluation limit (written, usable, not converged)."""
        return self.status == FIT_STATUS_NFEV

    @property
    def usable(self) -> bool:
        """True for a converged fit or one stopped at its evaluation limit."""
        return self.status in (FIT_STATUS_OK, FIT_STATUS_NFEV)

    @property
    def residual_model(self) -> dict:
        """How the rig fit built its residuals: ``fit.residual_model`` (the writer's
        :func:`pipeline.calibrate.params_file.residual_model`), or for a file written
        before that key the same record assembled from ``fit.signal_scale``,
        ``fit.decimate``, ``fit.autocorr_time``, ``fit.redchi`` and ``config`` ({} when
        the file has no fit record).

        Keys: ``signals`` (name to ``sigma``, ``scale`` [signal unit], ``weight`` [-]),
        ``decimate`` [samples], ``tau`` (signal to median autocorrelation time
        [decimated samples]), ``s2`` [-], ``fd`` (``rel_step``, ``abs_floor``),
        ``steps`` (name to step [its unit]), ``solver``, ``supply``.
        """
        stats = self.stats
        given = stats.get("residual_model")
        if isinstance(given, dict):
            return given
        if not stats:
            return {}
        cfg = self.doc.get("config") if isinstance(self.doc.get("config"), dict) else {}
        scales = stats.get("signal_scale") or {}
        sig_cfg = cfg.get("signals") or {}
        by_signal: dict[str, list[float]] = {}
        for key, tau in (stats.get("autocorr_time") or {}).items():
            by_signal.setdefault(str(key).rsplit(":", 1)[-1], []).append(float(tau))
        check = stats.get("jacobian_check") or {}
        steps = check.get("steps_used") or []
        free = stats.get("free") or []
        return {
            "signals": {
                n: {
                    "sigma": None,
                    "scale": float(v),
                    "weight": float((sig_cfg.get(n) or {}).get("weight", 1.0)),
                }
                for n, v in scales.items()
            },
            "decimate": int(stats.get("decimate") or cfg.get("decimate") or 1),
            "tau": {k: float(statistics.median(v)) for k, v in by_signal.items()},
            "s2": float(stats.get("redchi") or 1.0),
            "fd": dict(cfg.get("fd") or {}),
            "steps": dict(zip(free, steps, strict=True)) if len(steps) == len(free) else {},
            "solver": dict(cfg.get("solver") or {}),
            "supply": str(cfg.get("supply") or "measured"),
        }

    @property
    def free(self) -> list[str]:
        """Names of the parameters the fit moved, in the file's order."""
        return [p.name for p in self.parameters.values() if p.vary]


def _number(value: Any, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FitRecordError(f"{where} = {value!r} is not a number")
    v = float(value)
    return v if math.isfinite(v) else None


def _ids(value: Any, where: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(r, str) for r in value):
        raise FitRecordError(f"{where} is not a list of run ids")
    return tuple(value)


def _failed(value: Any, where: str) -> tuple[FailedRun, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise FitRecordError(f"{where} is not a list of {{run_id, reason}} records")
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, dict) or not isinstance(item.get("run_id"), str):
            raise FitRecordError(f"{where}[{i}] = {item!r} is not a {{run_id, reason}} record")
        out.append(FailedRun(item["run_id"], str(item.get("reason") or "")))
    return tuple(out)


def _parameter(name: str, entry: Any, where: str) -> FitParameter:
    if not isinstance(entry, dict):
        raise FitRecordError(f"{where}.{name} is not a parameter record")
    ci = entry.get("ci95")
    if ci is not None:
        if not isinstance(ci, list | tuple) or len(ci) != 2:
            raise FitRecordError(f"{where}.{name}.ci95 = {ci!r} is not [lo, hi]")
        ci = (_number(ci[0], f"{where}.{name}.ci95"), _number(ci[1], f"{where}.{name}.ci95"))
    identified = entry.get("identified")
    return FitParameter(
        name=name,
        value=_number(entry.get("value"), f"{where}.{name}.value"),
        unit=str(entry.get("unit") or ""),
        vary=bool(entry.get("vary", False)),
        stderr=_number(entry.get("stderr"), f"{where}.{name}.stderr"),
        min=_number(entry.get("min"), f"{where}.{name}.min"),
        max=_number(entry.get("max"), f"{where}.{name}.max"),
        ci95=ci,
        identified=None if identified is None else bool(identified),
        reason=str(entry.get("reason") or ""),
        stage=str(entry.get("stage") or ""),
        at_bound=bool(entry.get("at_bound", False)),
    )


def _mapping(doc: dict, key: str, defect: str, source: str) -> dict:
    """``doc[key]`` when it is a mapping, ``{}`` when absent or null; else an error."""
    value = doc.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise FitRecordError(f"{source}: '{key}' {defect}")
    return value


def fit_record(doc: dict, source: str = "params.json") -> FitRecord:
    """Type a parsed params.json document.

    Parameters
    ----------
    doc : dict
        The document (``json.load`` of params.json, or a parameter-set dict).
    source : str
        Its file name, for messages.

    Raises
    ------
    FitRecordError
        A key does not have the writer's shape (the message names it).
    """
    if not isinstance(doc, dict):
        raise FitRecordError(f"{source}: not a JSON object")
    stats = _mapping(doc, "fit", "is not a record", source)
    params = _mapping(doc, "parameters", "is not a map of name to record", source)
    runs = _mapping(doc, "runs", "is not a record of fit/holdout/failed", source)
    if "failed_runs" in doc:
        failed = _failed(doc["failed_runs"], f"{source}: failed_runs")
    else:
        failed = _failed(runs.get("failed"), f"{source}: runs.failed")
    supply = stats.get("supply_stage")
    status = stats.get("status", FIT_STATUS_OK if "parameters" in doc else None)
    return FitRecord(
        source=source,
        status=None if status is None else str(status),
        success=bool(stats.get("success", not stats)),
        message=str(stats.get("message") or ""),
        stats=stats,
        parameters={n: _parameter(n, e, f"{source}: parameters") for n, e in params.items()},
        runs_fit=_ids(runs.get("fit"), f"{source}: runs.fit"),
        runs_holdout=_ids(runs.get("holdout"), f"{source}: runs.holdout"),
        failed_runs=failed,
        supply_stage=supply if isinstance(supply, dict) else None,
        doc=doc,
    )


def load_fit_record(path: str | Path) -> FitRecord:
    """Read and type a params.json, whatever its fit status.

    Raises
    ------
    FitError
        The file cannot be read, is not JSON, or breaks the shapes (FitRecordError).
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text("utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise FitError(f"{path}: cannot read parameter file ({exc})") from exc
    return fit_record(doc, str(path))


def read_fit_record(path: str | Path) -> FitRecord:
    """Read a params.json a later step may use: a successful fit's, or one stopped at
    its evaluation limit (a warning through ``logging``: on stderr in the CLI).

    Raises
    ------
    FitError
        Not readable, not the writer's shapes, or not a usable fit (the status named).
    """
    record = load_fit_record(path)
    if record.stopped_at_nfev:
        _log.warning("%s: warning: the fit stopped at its evaluation limit", path)
    elif record.status != FIT_STATUS_OK:
        raise FitError(f"{path}: not a successful fit (status {record.status!r})")
    return record
