"""Configuration of ``eer validate`` (and ``eer design``): the ``validate:`` section.

Packaged defaults (``pipeline/validate/defaults.yaml``, the one place of the default
values), then the ``validate:`` section of params.yaml, then command-line overrides,
validated against the strict schema :class:`ValidateSection` (``pipeline.config``):
an unknown key is an error naming the nearest valid one.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator

from pipeline.config import (
    Solver,
    StrictModel,
    SupplyMode,
    merged_section,
    nearest_key,
    validated,
)

Mode = Literal["replay", "predict"]
MODES: tuple[str, ...] = Mode.__args__


def _controller_names() -> list[str]:
    from pipeline.model.control import ControllerSettings

    return [f.name for f in dataclasses.fields(ControllerSettings)]


class ValidateSection(StrictModel):
    """The ``validate:`` section (every key required: defaults.yaml has them).

    ``modes``: replay (logged valve events) and/or predict (the model's controller);
    ``solver``: model tolerances; ``controller``: overrides of the model's
    ``ControllerSettings`` for predict mode [SI]; ``supply``: in REPLAY the supply line
    follows the measured p_s (``measured``) or the regulator model (``model``), PREDICT
    always uses the model; ``workers``: processes.
    """

    modes: list[Mode]
    solver: Solver
    controller: dict[str, float]
    supply: SupplyMode
    workers: Annotated[int, Field(ge=1)]

    @field_validator("controller")
    @classmethod
    def _known(cls, v):
        valid = _controller_names()
        for name in v:
            if name not in valid:
                near = nearest_key(name, valid)
                hint = f"; did you mean {near}?" if near else f" (valid: {', '.join(valid)})"
                raise ValueError(f"{name}: not a controller setting{hint}")
        return v


#: the typed configuration ``eer validate`` and ``eer design`` read
ValidateConfig = ValidateSection


def validate_section(
    path: str | Path | None = None, overrides: dict | None = None
) -> tuple[dict, ValidateSection]:
    """The merged ``validate:`` section and its validated schema."""
    section, layers = merged_section("validate", path, overrides)
    return section, validated(ValidateSection, section, layers)


def load_validate_config(
    path: str | Path | None = None, overrides: dict | None = None
) -> ValidateSection:
    """Packaged defaults, then ``path``'s ``validate:`` section, then ``overrides``.

    Raises
    ------
    pipeline.config.ConfigError
        An unknown key (with the nearest valid one), a wrong type or value.
    """
    return validate_section(path, overrides)[1]
