"""Configuration files of the pipeline: ``params.yaml``, packaged defaults, strict schemas.

Every stage that reads ``params.yaml`` has one section of it (:data:`SECTIONS`: ``fit``
for ``eer fit``; ``validate`` for ``eer validate`` and ``eer design``) and

- packaged defaults, ``pipeline/<package>/defaults.yaml``: the one place of every
  default value, so a project's ``params.yaml`` only lists what it changes;
- a schema, a pydantic model built on :class:`StrictModel`: an unknown or misspelt
  key is an error naming its full path and the nearest valid key, a wrong type or
  range an error naming the key and the value. The schema requires every setting, so
  it repeats no default of ``defaults.yaml`` (only the optional keys of one entry of a
  user-named mapping, such as ``fit.free.<name>.log``, have their default in the
  schema).

The effective section is the packaged defaults, then the ``params.yaml`` section, then
the command-line overrides, merged key by key (:func:`deep_merge`: dictionaries are
merged, lists and scalars replace), and then validated. Top-level sections this
package does not read are left alone (a shared ``params.yaml`` may hold other tools'
settings), unless their name is close to one of :data:`SECTIONS` (a misspelt stage).
"""

from __future__ import annotations

import copy
import difflib
import types
import typing
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pipeline.errors import ParameterError

#: section of params.yaml -> package whose ``defaults.yaml`` holds its defaults
SECTIONS: dict[str, str] = {"fit": "pipeline.calibrate", "validate": "pipeline.validate"}
DEFAULTS_FILE = "defaults.yaml"
#: how the supply line is driven in REPLAY: the measured p_s as boundary, or the model
SupplyMode = typing.Literal["measured", "model"]
SUPPLY_MODES: tuple[str, ...] = typing.get_args(SupplyMode)


class ConfigError(ParameterError):
    """A configuration file or override breaks its schema (one line: where, key, defect)."""


class StrictModel(BaseModel):
    """Base of every configuration schema: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Solver(StrictModel):
    """Model solver settings: tolerances ``rtol`` [-] and ``atol`` [scaled state units];
    ``supply_spacing`` [ticks], the knot spacing of a replayed measured supply pressure
    (1: every sample, linear within each tick; more: :func:`pipeline.model.boundary.
    knotted_supply`, a least-squares line with knots that far apart where p_s moves no
    faster than its noise, and the solver's steps spanning the ticks between knots)."""

    rtol: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    atol: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    supply_spacing: Annotated[int, Field(ge=1, le=1000)] = 1

    def kwargs(self) -> dict[str, float]:
        """The settings as keyword arguments of the simulator (``supply_spacing`` only
        when it is not 1, the samples themselves)."""
        out: dict[str, float] = {"rtol": self.rtol, "atol": self.atol}
        if self.supply_spacing != 1:
            out["supply_spacing"] = self.supply_spacing
        return out


def nearest_key(key: object, valid: Sequence[str]) -> str | None:
    """The valid key closest to a misspelt ``key`` (``difflib``), or None."""
    hits = difflib.get_close_matches(str(key), list(valid), n=1, cutoff=0.6)
    return hits[0] if hits else None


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
    """Read a ``params.yaml`` (all stages); an absent path gives ``{}``.

    Raises
    ------
    ConfigError
        The file is missing, not YAML, not a mapping, or a top-level key is a misspelt
        section name (e.g. ``fti:``).
    """
    if path is None:
        return {}
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text("utf-8")) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping of stages")
    for key in data:
        if key not in SECTIONS and (near := nearest_key(key, list(SECTIONS))):
            raise ConfigError(f"{path}: {key}: unknown section; did you mean {near}?")
    for key in SECTIONS:
        if data.get(key) is not None and not isinstance(data[key], dict):
            raise ConfigError(f"{path}: {key}: must be a mapping of settings")
    return data


def packaged_defaults(section: str) -> dict[str, Any]:
    """The packaged defaults of ``section`` (``pipeline/<package>/defaults.yaml``)."""
    text = resources.files(SECTIONS[section]).joinpath(DEFAULTS_FILE).read_text("utf-8")
    return yaml.safe_load(text)[section]


def defaults_path(section: str) -> str:
    """Where the packaged defaults of ``section`` live, for messages."""
    return f"{SECTIONS[section].replace('.', '/')}/{DEFAULTS_FILE}"


class Layers:
    """The layers of one effective section, for naming where a bad key came from.

    Parameters
    ----------
    section : str
        Section name (``fit``, ``validate``).
    path : str or Path or None
        The ``params.yaml`` read.
    user, overrides : dict
        Its section, and the command-line overrides.
    """

    def __init__(self, section: str, path, user: dict, overrides: dict):
        self.section, self.path = section, path
        self.user, self.overrides = user or {}, overrides or {}

    def origin(self, keys: Sequence[str]) -> str:
        """Which layer set the key at ``keys`` (the most recent that holds it)."""
        if _holds(self.overrides, keys):
            return "command line"
        if _holds(self.user, keys):
            return str(self.path)
        return defaults_path(self.section)


def _holds(data, keys: Sequence[str]) -> bool:
    node = data
    for k in keys:
        if isinstance(node, dict) and k in node:
            node = node[k]
        elif isinstance(node, list) and str(k).isdigit() and int(k) < len(node):
            node = node[int(k)]  # an item of a list (e.g. validate.modes.1)
        else:
            return False
    return True


def merged_section(
    section: str,
    path: str | Path | None,
    overrides: dict | None = None,
    replace: Sequence[str] = (),
) -> tuple[dict[str, Any], Layers]:
    """Packaged defaults, then ``path``'s section, then ``overrides``, merged.

    Parameters
    ----------
    section : str
        A key of :data:`SECTIONS`.
    path : str or Path or None
        A ``params.yaml`` (None: the packaged defaults alone).
    overrides : dict or None
        Keys of the section to replace (e.g. from the command line).
    replace : sequence of str
        Top-level keys whose value a later layer replaces instead of merging into
        (``fit.free``: a parameter left out of the user's list is fixed).

    Returns
    -------
    (dict, Layers)
        The merged section and its layers (for :func:`validated`).
    """
    out = packaged_defaults(section)
    user = read_params_yaml(path).get(section) or {}
    overrides = overrides or {}
    for layer in (user, overrides):
        for key in replace:
            if key in layer:
                out = {**out, key: {}}
        out = deep_merge(out, layer)
    return out, Layers(section, path, user, overrides)


M = typing.TypeVar("M", bound=BaseModel)


def validated(model: type[M], data: dict, layers: Layers) -> M:
    """``data`` as an instance of ``model``; a :class:`ConfigError` of one line if not."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, model, data, layers)) from None


def format_validation_error(exc: ValidationError, model: type[BaseModel], data, layers) -> str:
    """One line for a pydantic error: ``FILE: section.key.path: defect`` (first error)."""
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    first = errors[0]
    keys = _data_path(data, first["loc"])
    where = ".".join([layers.section, *keys])
    origin = layers.origin(keys)
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    if first["type"] == "extra_forbidden":
        valid = _fields_at(model, keys[:-1])
        near = nearest_key(keys[-1], valid) if valid else None
        hint = f"did you mean {near}?" if near else f"valid: {', '.join(valid)}"
        return f"{origin}: {where}: unknown key; {hint}{more}"
    msg = str(first["msg"])
    msg = msg.removeprefix("Value error, ")
    if first["type"] == "missing":
        return f"{origin}: {where}: required key missing{more}"
    value = repr(first.get("input"))
    if len(value) > 60:
        value = value[:57] + "..."
    return f"{origin}: {where} = {value}: {msg}{more}"


def _data_path(data, loc) -> list[str]:
    """The part of a pydantic ``loc`` that names keys of ``data`` (drops union tags)."""
    keys: list[str] = []
    node = data
    for elem in loc:
        if isinstance(node, dict) and elem in node:
            keys.append(str(elem))
            node = node[elem]
        elif isinstance(node, list) and isinstance(elem, int) and 0 <= elem < len(node):
            keys.append(str(elem))
            node = node[elem]
        elif isinstance(node, dict) and not isinstance(elem, int) and elem not in node:
            # a key the data lacks (a missing required key), unless it is a union tag
            if "[" not in str(elem) and "-" not in str(elem):
                keys.append(str(elem))
            break
    return keys


def _fields_at(model: type[BaseModel], keys: Sequence[str]) -> list[str]:
    """Field names of the sub-model of ``model`` at the data path ``keys`` ([] if none)."""
    tp: Any = model
    for k in keys:
        tp = _model_or_mapping(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if k not in tp.model_fields:
                return []
            tp = tp.model_fields[k].annotation
        elif typing.get_origin(tp) in (dict, Mapping):
            tp = typing.get_args(tp)[1]
        else:
            return []
    tp = _model_or_mapping(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return list(tp.model_fields)
    return []


def _model_or_mapping(tp):
    """``tp`` itself, or the model / mapping member of an Optional or Union."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if (isinstance(arg, type) and issubclass(arg, BaseModel)) or typing.get_origin(
                arg
            ) in (dict, Mapping):
                return arg
    return tp


def config_yaml(section: str, data: dict) -> str:
    """``{section: data}`` as YAML, the form of ``--print-config`` (parses back to ``data``)."""
    return yaml.safe_dump({section: data}, sort_keys=False, default_flow_style=False)


def cli_config_and_overrides(args, default_config: str = "params.yaml") -> tuple[str | None, dict]:
    """``--config`` (else ``./params.yaml`` if present) and the ``--workers`` override."""
    config = getattr(args, "config", None)
    if config is None and Path(default_config).exists():
        config = default_config
    overrides: dict[str, Any] = {}
    if getattr(args, "workers", None) is not None:
        overrides["workers"] = args.workers
    return config, overrides
