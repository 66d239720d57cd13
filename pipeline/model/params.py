"""Parameter sets of the rig model: values with unit, provenance, bounds.

A :class:`ParameterSet` holds one :class:`Parameter` per name of
:data:`pipeline.model.layout.PARAM_NAMES`. The named sets are data files in
``pipeline/model/sets/`` (one ``<name>.yaml`` each, read by :func:`read_set_file`):

- ``yu2021-table1``: Yu et al. 2021, Table 1, plus documented engineering
  defaults for everything Table 1 does not give (each provenance says which).
- ``yu2021-table1-iso6358``: an overlay on it, the ISO 6358 flow model (C, b).
- ``yu2021-table1-isothermal``: an overlay on it, isothermal gas volumes.

Files: JSON or YAML in the ``eer-params/1`` format of docs/contracts.md;
unknown keys are ignored (so ``eer fit``'s params.json loads), parameters a
file lacks are taken from ``yu2021-table1`` with a provenance that says so.
"""

from __future__ import annotations

import difflib
import functools
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.atomic import write_text
from pipeline.constants import KAPPA, R_AIR, RHO_ANR, T_ANR
from pipeline.errors import ParameterError
from pipeline.model.layout import PARAM_NAMES

SCHEMA = "eer-params/1"
DEFAULT_SET = "yu2021-table1"


@dataclass(frozen=True)
class Parameter:
    """One model parameter.

    Attributes
    ----------
    name : str
        Identifier (the paper's symbol where there is one).
    value : float
        Value in ``unit`` (always SI).
    unit : str
        SI unit, ``-`` for dimensionless, ``flag`` for 0/1 switches.
    provenance : str
        Where the value comes from.
    description : str
        What it is.
    min, max : float or None
        Bounds (inclusive) [unit].
    vary : bool
        A rig property sensible to fit (calibration default).
    stderr : float or None
        Standard error from a fit [unit].
    """

    name: str
    value: float
    unit: str
    provenance: str
    description: str
    min: float | None = None
    max: float | None = None
    vary: bool = False
    stderr: float | None = None

    def to_dict(self) -> dict:
        """The ``parameters.<name>`` entry of the file format."""
        return {
            "value": self.value,
            "unit": self.unit,
            "provenance": self.provenance,
            "description": self.description,
            "stderr": self.stderr,
            "vary": self.vary,
            "min": self.min,
            "max": self.max,
        }


# ---------------------------------------------------------------------------
# the named sets: data files in sets/ (a base set, and overlays that change it)
#: folder of the named sets shipped with the package (``<name>.yaml``)
SETS_DIR = Path(__file__).with_name("sets")
#: format of an overlay file: ``base`` names the set it changes, ``parameters``
#: lists only the changed fields of the changed parameters
OVERLAY_SCHEMA = "eer-params-overlay/1"
#: the fields of a parameter in a named set's file (``stderr`` is optional)
SET_FIELDS = ("value", "unit", "min", "max", "vary", "provenance", "description")
#: nozzle choked-flow coefficient D of Eq. 3 for Table 1's kappa and R [s K^0.5 / m]
_D_COEF = (2.0 / (KAPPA + 1.0)) ** (1.0 / (KAPPA - 1.0)) * math.sqrt(
    2.0 * KAPPA / (R_AIR * (KAPPA + 1.0))
)
#: ISO 6358 reference density and temperature (physics.RHO0, T0)
_RHO0, _T0 = RHO_ANR, T_ANR


def area_to_conductance(area: float) -> float:
    """Sonic conductance C [m^3/(s Pa)] with the same choked flow as a nozzle of ``area`` [m^2].

    The C_* of ``yu2021-table1`` are this of its A_* (stored as numbers in
    sets/yu2021-table1.yaml; tests/test_model_params.py checks that they agree).
    """
    return area * _D_COEF / (_RHO0 * math.sqrt(_T0))


def _nearest(name: str, valid: Iterable[str]) -> str:
    """``'; did you mean X'`` for the closest of ``valid``, or ``''``."""
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.0)
    return f"; did you mean {close[0]!r}" if close else ""


def _read_yaml(path: Path) -> Mapping:
    import yaml

    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"{path}: cannot read parameter set ({exc})") from exc
    if not isinstance(doc, Mapping) or not isinstance(doc.get("parameters"), Mapping):
        raise ParameterError(f"{path}: no 'parameters' mapping")
    return doc


def _field(path: Path, name: str, key: str, raw):
    """One field of a parameter in a named set's file, type-checked."""
    where = f"{path.name}: parameter {name}: {key}"
    if key in ("unit", "provenance", "description"):
        if not isinstance(raw, str) or not raw:
            raise ParameterError(f"{where} = {raw!r} is not a non-empty string")
        return raw
    if key == "vary":
        if not isinstance(raw, bool):
            raise ParameterError(f"{where} = {raw!r} is not true/false")
        return raw
    if raw is None and key != "value":
        return None
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ParameterError(f"{where} = {raw!r} is not a number")
    return float(raw)


def _check_keys(path: Path, name: str, entry, required: bool) -> None:
    if not isinstance(entry, Mapping):
        raise ParameterError(f"{path.name}: parameter {name} is not a mapping of fields")
    valid = (*SET_FIELDS, "stderr")
    for key in entry:
        if key not in valid:
            raise ParameterError(
                f"{path.name}: parameter {name}: unknown field {key!r}{_nearest(str(key), valid)}"
            )
    if required:
        missing = [k for k in SET_FIELDS if k not in entry]
        if missing:
            raise ParameterError(f"{path.name}: parameter {name} lacks {', '.join(missing)}")


def _check_names(path: Path, names: Iterable[str]) -> None:
    for n in names:
        if n not in PARAM_NAMES:
            raise ParameterError(
                f"{path.name}: unknown parameter {n!r}{_nearest(str(n), PARAM_NAMES)}"
            )


def read_set_file(
    path: str | Path, sets: Mapping[str, dict[str, Parameter]]
) -> dict[str, Parameter]:
    """The parameters of a named set's file: a complete base set, or an overlay.

    Parameters
    ----------
    path : str or Path
        ``<name>.yaml``. A base set (``schema: eer-params/1``) gives every
        parameter of :data:`PARAM_NAMES` with every field of :data:`SET_FIELDS`;
        an overlay (``schema: eer-params-overlay/1``) names its ``base`` and
        gives only the fields it changes.
    sets : mapping
        The sets read so far (an overlay's base must be among them).

    Returns
    -------
    dict[str, Parameter]
        In :data:`PARAM_NAMES` order.

    Raises
    ------
    ParameterError
        A missing or unknown parameter or field, a value of the wrong type, an
        unknown base or schema, a ``name`` other than the file's stem.
    """
    path = Path(path)
    return _parse_set(path, _read_yaml(path), sets)


def _parse_set(path: Path, doc: Mapping, sets: Mapping[str, dict[str, Parameter]]):
    if doc.get("name") != path.stem:
        raise ParameterError(f"{path.name}: name {doc.get('name')!r}, expected {path.stem!r}")
    entries = doc["parameters"]
    _check_names(path, entries)
    schema = doc.get("schema")
    if schema == SCHEMA:
        out = {}
        for n in PARAM_NAMES:
            if n not in entries:
                raise ParameterError(f"{path.name}: lacks parameter {n}")
            e = entries[n]
            _check_keys(path, n, e, required=True)
            out[n] = Parameter(n, **{k: _field(path, n, k, v) for k, v in e.items()})
        return out
    if schema == OVERLAY_SCHEMA:
        base = doc.get("base")
        if base not in sets:
            raise ParameterError(
                f"{path.name}: base set {base!r} unknown{_nearest(str(base), sets)}"
            )
        out = dict(sets[base])
        for n, e in entries.items():
            _check_keys(path, n, e, required=False)
            out[n] = replace(out[n], **{k: _field(path, n, k, v) for k, v in e.items()})
        return {n: out[n] for n in PARAM_NAMES}
    raise ParameterError(
        f"{path.name}: schema {schema!r}, expected {SCHEMA!r} or {OVERLAY_SCHEMA!r}"
    )


@functools.lru_cache(maxsize=1)
def _read_named_sets() -> dict[str, dict[str, Parameter]]:
    docs = {f.stem: (f, _read_yaml(f)) for f in sorted(SETS_DIR.glob("*.yaml"))}
    if DEFAULT_SET not in docs:
        raise ParameterError(f"{SETS_DIR}: the default set {DEFAULT_SET}.yaml is missing")
    sets: dict[str, dict[str, Parameter]] = {}

    def resolve(name: str, chain: tuple[str, ...]) -> None:
        if name in sets or name not in docs:
            return  # read, or an unknown base (read_set_file names it)
        if name in chain:
            raise ParameterError(f"{SETS_DIR}: the overlays {', '.join(chain)} form a cycle")
        path, doc = docs[name]
        resolve(str(doc.get("base")), (*chain, name))  # a base before its overlays
        sets[name] = _parse_set(path, doc, sets)

    for name in (DEFAULT_SET, *docs):
        resolve(name, ())
    return {n: sets[n] for n in (DEFAULT_SET, *(n for n in docs if n != DEFAULT_SET))}


def _named_sets() -> dict[str, dict[str, Parameter]]:
    """``{set name: {parameter name: Parameter}}`` of every file in :data:`SETS_DIR`."""
    return {n: dict(p) for n, p in _read_named_sets().items()}


#: names of the named sets, the default first
NAMED_SETS = tuple(_named_sets())


@dataclass(frozen=True)
class ParameterSet:
    """A complete, immutable set of model parameters.

    Attributes
    ----------
    name : str
        Name of the set (``yu2021-table1``, a file stem, ...).
    parameters : dict[str, Parameter]
        Every name of :data:`PARAM_NAMES`.
    """

    name: str
    parameters: dict[str, Parameter] = field(repr=False)

    def __post_init__(self):
        missing = [n for n in PARAM_NAMES if n not in self.parameters]
        if missing:
            raise ParameterError(f"parameter set {self.name!r} lacks {', '.join(missing)}")
        for n, par in self.parameters.items():
            if not math.isfinite(par.value):
                raise ParameterError(
                    f"parameter set {self.name!r}: {n} = {par.value} is not finite"
                )

    # -- construction ---------------------------------------------------------------
    @classmethod
    def named(cls, name: str = DEFAULT_SET) -> ParameterSet:
        """A named set; ``ParameterError`` lists the valid names for an unknown one."""
        sets = _named_sets()
        if name not in sets:
            raise ParameterError(
                f"unknown parameter set {name!r}{_nearest(name, sets)}; "
                f"valid names: {', '.join(sets)}"
            )
        return cls(name, sets[name])

    @classmethod
    def from_file_or_name(cls, spec: str | Path) -> ParameterSet:
        """A named set (:data:`NAMED_SETS`) or a parameter file (JSON/YAML, :meth:`load`).

        ``spec`` with a ``.json``/``.yaml``/``.yml`` suffix, or naming an existing
        file, is loaded; anything else must be a set's name (``ParameterError``
        names the nearest valid one).
        """
        if str(spec) in NAMED_SETS:
            return cls.named(str(spec))
        path = Path(spec)
        if path.suffix.lower() in (".json", ".yaml", ".yml") or path.exists():
            return cls.load(path)
        return cls.named(str(spec))

    @classmethod
    def load(cls, path: str | Path) -> ParameterSet:
        """Read a JSON or YAML parameter file (format eer-params/1).

        Unknown keys are ignored; parameters the file lacks come from
        ``yu2021-table1`` with a provenance saying so.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ParameterError(f"{path}: cannot read parameter file ({exc.strerror})") from exc
        try:
            if path.suffix.lower() in (".yaml", ".yml"):
                import yaml

                doc = yaml.safe_load(text)
            else:
                doc = json.loads(text)
        except Exception as exc:
            raise ParameterError(f"{path}: not valid JSON/YAML ({exc})") from exc
        if not isinstance(doc, Mapping) or not isinstance(doc.get("parameters"), Mapping):
            raise ParameterError(f"{path}: no 'parameters' mapping (format {SCHEMA})")
        schema = doc.get("schema", SCHEMA)
        if schema != SCHEMA:
            raise ParameterError(f"{path}: schema {schema!r}, expected {SCHEMA!r}")
        base = _named_sets()[DEFAULT_SET]
        params = {}
        for name in PARAM_NAMES:
            entry = doc["parameters"].get(name)
            if entry is None:
                params[name] = replace(
                    base[name],
                    provenance=f"not in {path.name}: {DEFAULT_SET} ({base[name].provenance})",
                )
                continue
            if isinstance(entry, Mapping):
                raw = entry.get("value")
            else:
                raw, entry = entry, {}
            try:
                value = float(raw)
            except (TypeError, ValueError) as exc:
                raise ParameterError(
                    f"{path}: parameter {name} has no numeric value ({raw!r})"
                ) from exc
            b = base[name]

            def _opt(key, default, entry=entry):
                v = entry.get(key, default)
                return None if v is None else float(v)

            params[name] = Parameter(
                name=name,
                value=value,
                unit=str(entry.get("unit", b.unit)),
                provenance=str(entry.get("provenance", f"{path.name}")),
                description=str(entry.get("description", b.description)),
                min=_opt("min", b.min),
                max=_opt("max", b.max),
                vary=bool(entry.get("vary", b.vary)),
                stderr=_opt("stderr", None),
            )
            if params[name].unit != b.unit:
                raise ParameterError(
                    f"{path}: parameter {name} in {params[name].unit!r}, expected {b.unit!r}"
                )
        return cls(str(doc.get("name", path.stem)), params)

    def save(self, path: str | Path) -> None:
        """Write the set as JSON (or YAML for .yaml/.yml), atomically."""
        path = Path(path)
        doc = self.to_dict()
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            write_text(path, yaml.safe_dump(doc, sort_keys=False))
        else:
            write_text(path, json.dumps(doc, indent=2) + "\n")

    def to_dict(self) -> dict:
        """The file format as a dict."""
        return {
            "schema": SCHEMA,
            "name": self.name,
            "parameters": {n: self.parameters[n].to_dict() for n in PARAM_NAMES},
        }

    # -- access -----------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """All parameter names, in the kernel's order."""
        return PARAM_NAMES

    @property
    def vary_names(self) -> tuple[str, ...]:
        """Names marked as rig properties sensible to fit."""
        return tuple(n for n in PARAM_NAMES if self.parameters[n].vary)

    def values(self) -> dict[str, float]:
        """``{name: value}`` [SI]."""
        return {n: self.parameters[n].value for n in PARAM_NAMES}

    def __getitem__(self, name: str) -> Parameter:
        try:
            return self.parameters[name]
        except KeyError:
            raise ParameterError(f"unknown parameter {name!r} in set {self.name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.parameters

    def __iter__(self) -> Iterator[str]:
        return iter(PARAM_NAMES)

    def __len__(self) -> int:
        return len(PARAM_NAMES)

    def vector(self, names: Iterable[str] | None = None) -> np.ndarray:
        """Values of ``names`` (default: all, kernel order) as a float64 array."""
        names = PARAM_NAMES if names is None else tuple(names)
        return np.array([self[n].value for n in names], dtype=np.float64)

    def with_values(
        self, values: Mapping[str, float], *, provenance: str | None = None, name: str | None = None
    ) -> ParameterSet:
        """A new set with some values replaced (checked against the bounds).

        Parameters
        ----------
        values : mapping
            ``{name: value}`` [SI].
        provenance : str, optional
            Provenance of the new values (default: "set by with_values").
        name : str, optional
            Name of the new set (default: this one's).
        """
        params = dict(self.parameters)
        for n, v in values.items():
            par = self[n]
            v = float(v)
            if not math.isfinite(v):
                raise ParameterError(f"parameter {n} = {v} is not finite")
            if (par.min is not None and v < par.min) or (par.max is not None and v > par.max):
                raise ParameterError(
                    f"parameter {n} = {v:g} {par.unit} outside its bounds [{par.min}, {par.max}]"
                )
            params[n] = replace(par, value=v, provenance=provenance or "set by with_values")
        return ParameterSet(name or self.name, params)
