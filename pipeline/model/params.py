"""Parameter sets of the rig model: values with unit, provenance, bounds.

A :class:`ParameterSet` holds one :class:`Parameter` per name of
:data:`pipeline.model.layout.PARAM_NAMES`. The named sets are built here:

- ``yu2021-table1``: Yu et al. 2021, Table 1, plus documented engineering
  defaults for everything Table 1 does not give (each provenance says which).
- ``yu2021-table1-iso6358``: the same with the ISO 6358 flow model (C, b).
- ``yu2021-table1-isothermal``: the same with isothermal gas volumes.

Files: JSON or YAML in the ``eer-params/1`` format of docs/contracts.md;
unknown keys are ignored (so ``eer fit``'s params.json loads), parameters a
file lacks are taken from ``yu2021-table1`` with a provenance that says so.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.atomic import write_text
from pipeline.errors import ParameterError
from pipeline.model.layout import PARAM_NAMES, PATH_NAMES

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
# the named default set
T1 = "Yu 2021 Table 1"
ENG = "engineering default (not in Yu 2021 Table 1)"
NUM = "numerical regularisation (not physics)"
#: nozzle choked-flow coefficient D of Eq. 3 for kappa 1.4, R 287 [s K^0.5 / m]
_D_COEF = (2.0 / 2.4) ** (1.0 / 0.4) * math.sqrt(2.0 * 1.4 / (287.0 * 2.4))
#: ISO 6358 reference density and temperature (physics.RHO0, T0)
_RHO0, _T0 = 1.185, 293.15


def area_to_conductance(area: float) -> float:
    """Sonic conductance C [m^3/(s Pa)] with the same choked flow as a nozzle of ``area`` [m^2]."""
    return area * _D_COEF / (_RHO0 * math.sqrt(_T0))


_PATH_TEXT = {
    "reg": "regulator -> supply line (the regulator, FRL and supply hose)",
    "sa": "supply line -> chamber a through Val2 (energised)",
    "sb": "supply line -> chamber b through Val3 (energised)",
    "ae": "chamber a -> exhaust line through the meter-out restrictor and Val2 (restricted direction)",
    "ea": "exhaust line -> chamber a through the one-way restrictor's check (free direction)",
    "et": "exhaust line -> tank through Val1 (energised) and the check valve",
    "eo": "exhaust line -> silencer (ambient) through Val1 (de-energised)",
    "bo": "chamber b -> silencer (ambient) through Val3 (de-energised)",
}
#: regulator effective area: an AR5000-class regulator (rated ~5000 L/min ANR) [m^2]
_A_REG = 5e-5


def _table1_parameters() -> dict[str, Parameter]:
    p: list[Parameter] = [
        Parameter("R", 287.0, "J/(kg K)", T1, "specific gas constant of air", 280.0, 295.0),
        Parameter("kappa", 1.4, "-", T1, "ratio of specific heats of air", 1.3, 1.45),
        Parameter(
            "h_a",
            30.0,
            "W/(m^2 K)",
            T1,
            "wall heat transfer coefficient, chamber a",
            0.0,
            500.0,
            True,
        ),
        Parameter(
            "h_b",
            20.0,
            "W/(m^2 K)",
            T1,
            "wall heat transfer coefficient, chamber b",
            0.0,
            500.0,
            True,
        ),
        Parameter(
            "h_t", 20.0, "W/(m^2 K)", T1, "wall heat transfer coefficient, tank", 0.0, 500.0, True
        ),
        Parameter(
            "h_e",
            20.0,
            "W/(m^2 K)",
            ENG + ": as h_t",
            "wall heat transfer coefficient, exhaust line",
            0.0,
            500.0,
        ),
        Parameter(
            "h_s",
            20.0,
            "W/(m^2 K)",
            ENG + ": as h_t",
            "wall heat transfer coefficient, supply line",
            0.0,
            500.0,
        ),
        Parameter(
            "f_s",
            110.0,
            "N",
            T1 + " (F_s)",
            "maximum static (break-away) friction force",
            0.0,
            1000.0,
            True,
        ),
        Parameter("f_c", 80.0, "N", T1 + " (F_c)", "Coulomb friction force", 0.0, 1000.0, True),
        Parameter(
            "beta", 10.0, "N s/m", T1, "viscous friction coefficient below u_e", 0.0, 5000.0, True
        ),
        Parameter(
            "mu",
            5.0,
            "N s/m",
            T1 + " (dynamic friction factor)",
            "viscous friction slope above u_e (Eq. 10, made continuous)",
            0.0,
            5000.0,
        ),
        Parameter(
            "u_s",
            0.01,
            "m/s",
            ENG + ": inside the paper's range 0.0001-0.1 m/s",
            "Stribeck velocity",
            1e-4,
            0.1,
        ),
        Parameter(
            "delta",
            1.0,
            "-",
            ENG + ": inside the paper's range 0.5-2",
            "Stribeck exponent",
            0.5,
            2.0,
        ),
        Parameter(
            "u_e",
            0.1,
            "m/s",
            ENG + ": Eq. 10 gives no value",
            "critical velocity of Eq. 10",
            1e-3,
            2.0,
        ),
        Parameter(
            "u_tanh",
            1e-3,
            "m/s",
            NUM,
            "velocity scale of the tanh that smooths sgn(u) in Eq. 10 (no stick state); "
            "0: exact sgn(u) with a stick state at u = 0 (Karnopp-style, docs/model.md "
            "'Friction')",
            0.0,
            0.01,
        ),
        Parameter(
            "m_p",
            0.0,
            "kg",
            T1 + " (M lumps every moving mass into the load)",
            "mass of piston and rod: moves with the load but acts on the cylinder side "
            "of the force sensor (the sensor reads the load's M du/dt, not (M + m_p) du/dt)",
            0.0,
            20.0,
            True,
        ),
        Parameter(
            "flow_model",
            0.0,
            "flag",
            ENG + ": Eq. 1 (nozzle) as in the paper",
            "0 = nozzle Eq. 1 (areas A_*), 1 = ISO 6358 (C_*, b_*)",
            0.0,
            1.0,
        ),
        Parameter(
            "isothermal",
            0.0,
            "flag",
            T1 + " gives h_a, h_b, h_t, so the energy equations are used",
            "1 = isothermal volumes (assumption 5 of the paper), 0 = Eqs. 4-7, 11",
            0.0,
            1.0,
        ),
        Parameter(
            "r_lam",
            0.995,
            "-",
            NUM,
            "pressure ratio above which every flow is linear in the pressure difference",
            0.9,
            0.9999,
        ),
    ]
    for path in PATH_NAMES:
        area = _A_REG if path == "reg" else 1e-4
        prov = (
            ENG + ": AR5000-class regulator, rated about 5000 L/min ANR"
            if path == "reg"
            else T1 + " (A_e, the same for all ports by the paper's assumption 2)"
        )
        p.append(
            Parameter(
                f"A_{path}",
                area,
                "m^2",
                prov,
                "effective area, " + _PATH_TEXT[path],
                0.0,
                1e-3,
                True,
            )
        )
    for path in PATH_NAMES:
        area = _A_REG if path == "reg" else 1e-4
        p.append(
            Parameter(
                f"C_{path}",
                area_to_conductance(area),
                "m^3/(s Pa)",
                ENG + f": ISO 6358 conductance with the choked flow of A_{path}",
                "sonic conductance (ISO 6358), " + _PATH_TEXT[path],
                0.0,
                1e-5,
            )
        )
    for path in PATH_NAMES:
        p.append(
            Parameter(
                f"b_{path}",
                0.528,
                "-",
                ENG + ": the ideal nozzle's critical ratio",
                "critical pressure ratio (ISO 6358), " + _PATH_TEXT[path],
                0.0,
                0.99,
            )
        )
    p += [
        Parameter(
            "p_crack",
            5000.0,
            "Pa",
            ENG + ": typical cracking pressure of a small check valve",
            "cracking pressure of the check valve before the tank",
            0.0,
            1e5,
            True,
        ),
        Parameter(
            "V0_a",
            3e-5,
            "m^3",
            ENG + ": port, cushion and about 1 m of 6 mm tube",
            "dead volume of chamber a (at x = 0)",
            1e-6,
            5e-4,
            True,
        ),
        Parameter(
            "V0_b",
            3e-5,
            "m^3",
            ENG + ": port, cushion and about 1 m of 6 mm tube",
            "dead volume of chamber b (at x = L)",
            1e-6,
            5e-4,
            True,
        ),
        Parameter(
            "V_e",
            3e-5,
            "m^3",
            ENG + ": about 1 m of 6 mm tube",
            "volume of the exhaust line between Val2, Val1 and the check valve "
            "(0 = quasi-steady junction, docs/model.md)",
            0.0,
            5e-4,
            True,
        ),
        Parameter(
            "V_s",
            5e-4,
            "m^3",
            ENG + ": filter-regulator-lubricator bowls and supply hose",
            "volume of the supply line after the regulator",
            1e-5,
            5e-3,
            True,
        ),
        Parameter(
            "S_e",
            0.02,
            "m^2",
            ENG + ": wall of about 1 m of 6 mm tube",
            "heat transfer area of the exhaust line",
            1e-4,
            1.0,
        ),
        Parameter("S_s", 0.1, "m^2", ENG, "heat transfer area of the supply line", 1e-4, 10.0),
        Parameter(
            "k_St",
            5.81,
            "-",
            ENG + ": cylindrical tank, height = 2 diameters",
            "tank wall area S_t = k_St V_t^(2/3)",
            4.8,
            20.0,
        ),
        Parameter(
            "d_v1",
            0.015,
            "s",
            ENG + ": typical 3/2 solenoid valve response",
            "switching delay of Val1 (command to flow)",
            0.0,
            0.1,
            True,
        ),
        Parameter(
            "d_v2",
            0.015,
            "s",
            ENG + ": typical 3/2 solenoid valve response",
            "switching delay of Val2 (command to flow)",
            0.0,
            0.1,
            True,
        ),
        Parameter(
            "d_v3",
            0.015,
            "s",
            ENG + ": typical 3/2 solenoid valve response",
            "switching delay of Val3 (command to flow)",
            0.0,
            0.1,
            True,
        ),
        Parameter(
            "dp_reg",
            0.0,
            "Pa",
            ENG + ": an ideal regulator delivers its setting",
            "offset of the regulated pressure from the setting",
            -5e4,
            5e4,
            True,
        ),
        Parameter(
            "tau_qs",
            0.02,
            "s",
            ENG + ": response of a thermal mass-flow sensor (tens of ms)",
            "time constant of the supply flow sensor (first-order lag; 0 = ideal)",
            0.0,
            0.5,
            True,
        ),
        Parameter(
            "tau_qt",
            0.02,
            "s",
            ENG + ": response of a thermal mass-flow sensor (tens of ms)",
            "time constant of the tank flow sensor (first-order lag; 0 = ideal)",
            0.0,
            0.5,
            True,
        ),
        Parameter(
            "regulator",
            0.0,
            "flag",
            "Yu 2021 Fig. 1 (an ideal regulated source)",
            "regulator model: 0 ideal source at the setting + dp_reg behind A_reg; "
            "1 proportional regulator (A_reg fully open p_band below its set point) "
            "fed by a receiver V_u that the main p_main refills through A_main",
            0.0,
            1.0,
        ),
        Parameter(
            "p_band",
            0.5e5,
            "Pa",
            ENG + ": proportional band of a diaphragm regulator",
            "regulator model 1: droop below the set point at which A_reg is fully open",
            1e3,
            5e5,
            True,
        ),
        Parameter(
            "p_main",
            9e5,
            "Pa",
            ENG + ": workshop compressed-air main, 9 bar gauge",
            "regulator model 1: pressure of the main that feeds the receiver (gauge)",
            1e5,
            2e6,
            True,
        ),
        Parameter(
            "A_main",
            2e-5,
            "m^2",
            ENG + ": feed hose of the bench's receiver",
            "regulator model 1: effective area from the main into the receiver",
            1e-7,
            1e-3,
            True,
        ),
        Parameter(
            "V_u",
            0.02,
            "m^3",
            ENG + ": a 20 L receiver upstream of the regulator",
            "regulator model 1: receiver volume upstream of the regulator",
            1e-4,
            1.0,
            True,
        ),
        *(
            Parameter(
                f"g_p{k}",
                0.0,
                "-",
                ENG + ": a calibrated sensor (paper section 4: 1 % accuracy)",
                f"gain error of the p_{k} sensor: reading - p_amb = (1 + g) (p_{k} - p_amb)",
                -0.03,
                0.03,
                True,
            )
            for k in ("a", "b", "t", "s")
        ),
    ]
    out = {q.name: q for q in p}
    assert tuple(out) == PARAM_NAMES, "params.py and layout.PARAM_NAMES disagree"
    return out


def _named_sets() -> dict[str, dict[str, Parameter]]:
    base = _table1_parameters()
    iso = dict(base)
    iso["flow_model"] = replace(
        base["flow_model"], value=1.0, provenance="yu2021-table1-iso6358: ISO 6358"
    )
    for path in PATH_NAMES:
        iso[f"A_{path}"] = replace(iso[f"A_{path}"], vary=False)
        iso[f"C_{path}"] = replace(iso[f"C_{path}"], vary=True)
        iso[f"b_{path}"] = replace(iso[f"b_{path}"], vary=path in ("sa", "sb", "ae"))
    isot = dict(base)
    isot["isothermal"] = replace(
        base["isothermal"], value=1.0, provenance="Yu 2021 assumption 5 (isothermal process)"
    )
    return {DEFAULT_SET: base, "yu2021-table1-iso6358": iso, "yu2021-table1-isothermal": isot}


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
            raise ParameterError(f"unknown parameter set {name!r}; valid names: {', '.join(sets)}")
        return cls(name, dict(sets[name]))

    @classmethod
    def from_file_or_name(cls, spec: str | Path) -> ParameterSet:
        """A named set if ``spec`` is one of :data:`NAMED_SETS`, else :meth:`load` it."""
        if str(spec) in NAMED_SETS:
            return cls.named(str(spec))
        if not Path(spec).exists():
            raise ParameterError(
                f"{spec}: no such parameter file, and not a named set ({', '.join(NAMED_SETS)})"
            )
        return cls.load(spec)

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
