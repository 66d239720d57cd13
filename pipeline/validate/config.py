"""Configuration of ``eer validate``: the ``validate:`` section of params.yaml over defaults."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from pipeline.calibrate.config import SUPPLY_MODES, deep_merge, read_params_yaml
from pipeline.errors import ParameterError

MODES = ("replay", "predict")


@dataclass
class ValidateConfig:
    """Modes to run, solver tolerances, controller overrides, worker processes.

    ``supply``: in REPLAY the supply line follows the measured p_s (``measured``) or
    the regulator model (``model``); PREDICT always uses the model.
    """

    modes: list[str]
    solver: dict[str, float] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    workers: int = 2
    supply: str = "measured"


def load_validate_config(path: str | Path | None = None, overrides: dict | None = None):
    """Packaged defaults, then ``path``'s ``validate:`` section, then ``overrides``."""
    text = resources.files("pipeline.validate").joinpath("defaults.yaml").read_text("utf-8")
    section = yaml.safe_load(text)["validate"]
    section = deep_merge(section, read_params_yaml(path).get("validate") or {})
    section = deep_merge(section, overrides or {})
    modes = [str(m) for m in section.get("modes", MODES)]
    bad = [m for m in modes if m not in MODES]
    if bad:
        raise ParameterError(f"validate.modes: unknown mode(s) {bad} (valid: {list(MODES)})")
    supply = str(section.get("supply", "measured"))
    if supply not in SUPPLY_MODES:
        raise ParameterError(f"validate.supply: {supply!r} is not one of {list(SUPPLY_MODES)}")
    return ValidateConfig(
        modes=modes,
        solver=dict(section.get("solver") or {}),
        controller=dict(section.get("controller") or {}),
        workers=max(1, int(section.get("workers", 1))),
        supply=supply,
    )
