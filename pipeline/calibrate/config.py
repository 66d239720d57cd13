"""Configuration of `eer fit`: the ``fit:`` section of ``params.yaml`` over packaged defaults.

The defaults live in ``pipeline/calibrate/defaults.yaml`` (installed with the package),
so ``eer fit`` works without a ``params.yaml``; a project file only lists what it changes.
Dictionaries are merged key by key; lists and scalars replace the default.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from pipeline.errors import ParameterError

DEFAULTS_FILE = "defaults.yaml"
#: parameters ``fit.hold_direct`` can hold at the force sensor's direct identification
HOLDABLE = ("g_pa", "g_pb", "m_p")
#: how the supply line is driven in REPLAY: the measured p_s as boundary, or the model
SUPPLY_MODES = ("measured", "model")


def _packaged_defaults() -> dict[str, Any]:
    text = resources.files("pipeline.calibrate").joinpath(DEFAULTS_FILE).read_text("utf-8")
    return yaml.safe_load(text)


def deep_merge(base: dict, override: dict) -> dict:
    """Return ``base`` updated by ``override``, recursing into dictionaries."""
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def read_params_yaml(path: str | Path | None) -> dict[str, Any]:
    """Read a ``params.yaml`` (all stages); an absent path gives ``{}``."""
    if path is None:
        return {}
    path = Path(path)
    if not path.exists():
        raise ParameterError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text("utf-8")) or {}
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: top level must be a mapping of stages")
    return data


@dataclass(frozen=True)
class FreeParameter:
    """One fitted parameter: name, start value (None = start set's), bounds [its unit]."""

    name: str
    min: float
    max: float
    value: float | None = None
    log: bool = False


@dataclass(frozen=True)
class SignalSpec:
    """A residual signal: ``sigma`` its sensor accuracy [signal unit], ``weight`` [-]."""

    name: str
    sigma: float
    weight: float = 1.0


@dataclass
class FitConfig:
    """Everything ``eer fit`` needs besides the data; see ``defaults.yaml`` for meanings."""

    start_set: str
    free: list[FreeParameter]
    signals: list[SignalSpec]
    discrepancy: str = "rms"
    decimate: int = 5
    solver: dict[str, float] = field(default_factory=dict)
    fd: dict[str, Any] = field(default_factory=dict)
    multistart: dict[str, Any] = field(default_factory=dict)
    local: dict[str, Any] = field(default_factory=dict)
    uncertainty: dict[str, Any] = field(default_factory=dict)
    flags: dict[str, float] = field(default_factory=dict)
    holdout: Any = "default"
    workers: int = 2
    supply: str = "measured"
    supply_stage: FitConfig | None = None
    raw: dict[str, Any] = field(default_factory=dict)
    #: names of HOLDABLE to hold at the direct identification (``fit.hold_direct``)
    hold_direct: list[str] = field(default_factory=list)
    #: values held fixed in the start set, with their provenance (set by eer fit)
    held: dict[str, float] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        """Names of the free parameters, in fit order."""
        return [p.name for p in self.free]


def sensor_accuracy(signal: str) -> float:
    """Accuracy of the bench sensor behind a run-table column [SI] (``pipeline.sensors``)."""
    from pipeline import sensors

    if signal in sensors.PRESSURE_COLUMNS:
        return sensors.PRESSURE.accuracy
    table = {"x": sensors.DISPLACEMENT, "force": sensors.FORCE}
    if signal not in table:
        raise ParameterError(f"fit.signals.{signal}: no sensor accuracy known; give sigma")
    return table[signal].accuracy


def _sigma(signal: str, value) -> float:
    return sensor_accuracy(signal) if value == "sensor" else float(value)


def _parse(section: dict[str, Any], where: str) -> FitConfig:
    try:
        free = []
        for name, spec in section["free"].items():
            spec = spec or {}
            lo, hi = float(spec["min"]), float(spec["max"])
            if not lo < hi:
                raise ParameterError(f"{where}: fit.free.{name}: min {lo} is not below max {hi}")
            value = spec.get("value")
            free.append(
                FreeParameter(
                    name,
                    lo,
                    hi,
                    None if value is None else float(value),
                    bool(spec.get("log", False)),
                )
            )
        if not free:
            raise ParameterError(f"{where}: fit.free lists no parameter")
        signals = [
            SignalSpec(name, _sigma(name, spec["sigma"]), float(spec.get("weight", 1.0)))
            for name, spec in section["signals"].items()
        ]
        for s in signals:
            if s.sigma <= 0:
                raise ParameterError(f"{where}: fit.signals.{s.name}.sigma must be > 0")
        cfg = FitConfig(
            start_set=str(section["start_set"]),
            free=free,
            signals=signals,
            discrepancy=str(section.get("discrepancy", "rms")),
            decimate=max(1, int(section.get("decimate", 1))),
            solver=dict(section.get("solver", {})),
            fd=dict(section.get("fd", {})),
            multistart=dict(section.get("multistart", {})),
            local=dict(section.get("local", {})),
            uncertainty=dict(section.get("uncertainty", {})),
            flags=dict(section.get("flags", {})),
            holdout=section.get("holdout", "default"),
            workers=max(1, int(section.get("workers", 1))),
            supply=str(section.get("supply", "measured")),
            raw=copy.deepcopy(section),
            hold_direct=[str(n) for n in section.get("hold_direct") or []],
        )
        bad = [n for n in cfg.hold_direct if n not in HOLDABLE]
        if bad:
            raise ParameterError(
                f"{where}: fit.hold_direct: {', '.join(bad)} cannot be held "
                f"(valid: {', '.join(HOLDABLE)})"
            )
        stage = section.get("supply_stage") or {}
        if cfg.supply == "measured" and stage.get("enabled", True) and stage.get("free"):
            cfg.supply_stage = _parse(
                {
                    **{
                        k: section[k]
                        for k in ("start_set", "solver", "fd", "uncertainty", "flags")
                        if k in section
                    },
                    "free": stage["free"],
                    "signals": stage.get("signals") or {"p_s": {"sigma": "sensor"}},
                    "discrepancy": "none",
                    "decimate": stage.get("decimate", section.get("decimate", 1)),
                    "local": {**(section.get("local") or {}), **(stage.get("local") or {})},
                    "workers": section.get("workers", 1),
                    "set": stage.get("set") or {},
                    "runs": stage.get("runs", 0),
                },
                where + " (fit.supply_stage)",
            )
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"{where}: fit section is malformed ({exc!r})") from exc
    if cfg.discrepancy not in ("rms", "none"):
        raise ParameterError(f"{where}: fit.discrepancy must be 'rms' or 'none'")
    if cfg.supply not in SUPPLY_MODES:
        raise ParameterError(f"{where}: fit.supply must be one of {list(SUPPLY_MODES)}")
    return cfg


def load_fit_config(path: str | Path | None = None, overrides: dict | None = None) -> FitConfig:
    """Return the fit configuration: packaged defaults, then ``path``'s ``fit:``, then overrides.

    Parameters
    ----------
    path : str or Path or None
        A ``params.yaml`` (all stages); only its ``fit:`` section is read.
    overrides : dict or None
        Keys of the ``fit:`` section to replace (e.g. from the command line).
    """
    section = _packaged_defaults()["fit"]
    user = read_params_yaml(path).get("fit") or {}
    if "free" in user:  # the free list replaces, it is not merged (a name left out is fixed)
        section = {**section, "free": {}}
    section = deep_merge(section, user)
    if "free" in (overrides or {}):
        section = {**section, "free": {}}
    section = deep_merge(section, overrides or {})
    return _parse(section, str(path) if path else "fit defaults")


def cli_config_and_overrides(args, default_config: str = "params.yaml") -> tuple[str | None, dict]:
    """``--config`` (else ``./params.yaml`` if present) and the ``--workers`` override."""
    config = getattr(args, "config", None)
    if config is None and Path(default_config).exists():
        config = default_config
    overrides: dict[str, Any] = {}
    if getattr(args, "workers", None) is not None:
        overrides["workers"] = args.workers
    return config, overrides
