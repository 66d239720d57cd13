"""The named parameter sets as data files (pipeline/model/sets/), and their reader.

The expected numbers are typed in from Yu et al. 2021, Table 1
(https://doi.org/10.3390/su13041645, "Basic parameters of the EER system"), not taken from the
code: R 287 J/(kg K), kappa 1.4, h_a 30, h_b 20, h_t 20 W/(m^2 K), F_s 110 N,
F_c 80 N, beta 10 N/(m/s), mu 5, A_e 0.0001 m^2 (one effective area for every
port, the paper's assumption 2).

Tolerances: CONDUCTANCE_RTOL: the test recomputes C = A D / (rho0 sqrt(T0)) with
its own operation order, so it agrees with the stored C to a few ulp (1e-12).
"""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from pipeline.errors import ParameterError
from pipeline.model import NAMED_SETS, Parameter, ParameterSet
from pipeline.model.layout import PARAM_NAMES, PATH_NAMES
from pipeline.model.params import SETS_DIR, read_set_file

CONDUCTANCE_RTOL = 1e-12

#: Yu 2021 Table 1, by the model's names: (value, unit)
TABLE1 = {
    "R": (287.0, "J/(kg K)"),
    "kappa": (1.4, "-"),
    "h_a": (30.0, "W/(m^2 K)"),
    "h_b": (20.0, "W/(m^2 K)"),
    "h_t": (20.0, "W/(m^2 K)"),
    "f_s": (110.0, "N"),
    "f_c": (80.0, "N"),
    "beta": (10.0, "N s/m"),
    "mu": (5.0, "N s/m"),
    **{f"A_{p}": (1e-4, "m^2") for p in PATH_NAMES if p != "reg"},
}


@pytest.fixture(scope="module")
def sets():
    return {n: ParameterSet.named(n) for n in NAMED_SETS}


def test_named_sets_are_the_files():
    assert NAMED_SETS[0] == "yu2021-table1"
    assert set(NAMED_SETS) == {f.stem for f in SETS_DIR.glob("*.yaml")}
    assert set(NAMED_SETS) >= {
        "yu2021-table1",
        "yu2021-table1-iso6358",
        "yu2021-table1-isothermal",
        "yu2021-table1-stick",
    }


def test_table1_values_from_the_paper(sets):
    t1 = sets["yu2021-table1"]
    for name, (value, unit) in TABLE1.items():
        assert t1[name].value == value, name
        assert t1[name].unit == unit, name
        assert t1[name].provenance.startswith("Yu 2021 Table 1"), name
    # no other value claims to be Table 1's (m_p and isothermal cite it as a reason)
    for name in set(PARAM_NAMES) - set(TABLE1) - {"m_p", "isothermal"}:
        assert not t1[name].provenance.startswith("Yu 2021 Table 1"), name


def test_structural_invariants(sets):
    for set_name, pset in sets.items():
        assert tuple(pset.parameters) == PARAM_NAMES, set_name
        for name in PARAM_NAMES:
            p = pset[name]
            where = f"{set_name}: {name}"
            assert p.name == name and p.unit and p.provenance and p.description, where
            assert math.isfinite(p.value) and p.stderr is None, where
            assert p.min is not None and p.max is not None and p.min < p.max, where
            assert p.min <= p.value <= p.max, where
            if p.unit == "flag":
                assert p.value in (0.0, 1.0) and (p.min, p.max) == (0.0, 1.0), where


def test_conductances_match_the_areas(sets):
    # ISO 6358 with the nozzle's choked flow (Eq. 3): C = A D / (rho0 sqrt(T0)),
    # D = (2/(k+1))^(1/(k-1)) sqrt(2k/(R (k+1))), rho0 = 1.185 kg/m^3, T0 = 293.15 K
    k, r = 1.4, 287.0
    d = (2.0 / (k + 1.0)) ** (1.0 / (k - 1.0)) * math.sqrt(2.0 * k / (r * (k + 1.0)))
    t1 = sets["yu2021-table1"]
    for path in PATH_NAMES:
        area = t1[f"A_{path}"].value
        expected = area * d / 1.185 / math.sqrt(293.15)
        assert t1[f"C_{path}"].value == pytest.approx(expected, rel=CONDUCTANCE_RTOL), path
        assert t1[f"b_{path}"].value == pytest.approx(
            (2.0 / (k + 1.0)) ** (k / (k - 1.0)), abs=1e-3
        )


def _differences(a: ParameterSet, b: ParameterSet) -> dict[str, set[str]]:
    out = {}
    for n in PARAM_NAMES:
        changed = {
            f.name for f in fields(Parameter) if getattr(a[n], f.name) != getattr(b[n], f.name)
        }
        if changed:
            out[n] = changed
    return out


def test_overlays_change_only_what_they_say(sets):
    base = sets["yu2021-table1"]
    iso = _differences(base, sets["yu2021-table1-iso6358"])
    assert iso.pop("flow_model") == {"value", "provenance"}
    assert sets["yu2021-table1-iso6358"]["flow_model"].value == 1.0
    # the C and b are fitted instead of the areas; b only where the data see choking
    fitted_b = {f"b_{p}" for p in ("sa", "sb", "ae")}
    assert iso == {
        **{f"A_{p}": {"vary"} for p in PATH_NAMES},
        **{f"C_{p}": {"vary"} for p in PATH_NAMES},
        **{b: {"vary"} for b in fitted_b},
    }
    assert all(not sets["yu2021-table1-iso6358"][f"A_{p}"].vary for p in PATH_NAMES)
    isot = _differences(base, sets["yu2021-table1-isothermal"])
    assert isot == {"isothermal": {"value", "provenance"}}
    assert sets["yu2021-table1-isothermal"]["isothermal"].value == 1.0
    stick = _differences(base, sets["yu2021-table1-stick"])
    assert stick == {"u_tanh": {"value", "provenance"}}
    assert sets["yu2021-table1-stick"]["u_tanh"].value == 0.0  # the kernel's stick state


def test_overlay_files_list_only_changes():
    import yaml

    base = read_set_file(SETS_DIR / "yu2021-table1.yaml", {})
    for f in SETS_DIR.glob("*.yaml"):
        doc = yaml.safe_load(f.read_text(encoding="utf-8"))
        if "base" not in doc:
            continue
        assert doc["schema"] == "eer-params-overlay/1" and doc["base"] == "yu2021-table1"
        for name, entry in doc["parameters"].items():
            for key, value in entry.items():
                assert getattr(base[name], key) != value, (f.name, name, key)


def test_base_file_is_an_ordinary_parameter_file(sets):
    # eer-params/1: `eer simulate --params sets/yu2021-table1.yaml` reads it as it is
    loaded = ParameterSet.load(SETS_DIR / "yu2021-table1.yaml")
    assert loaded.name == "yu2021-table1"
    assert loaded.parameters == sets["yu2021-table1"].parameters


def test_unknown_set_name_names_the_nearest(tmp_path):
    with pytest.raises(ParameterError, match="did you mean 'yu2021-table1-isothermal'"):
        ParameterSet.named("yu2021-table1-isothermel")
    with pytest.raises(ParameterError, match="did you mean 'yu2021-table1-iso6358'"):
        ParameterSet.from_file_or_name("yu2021-table1-iso")
    assert ParameterSet.from_file_or_name("yu2021-table1-iso6358")["flow_model"].value == 1.0
    path = tmp_path / "mine.json"
    ParameterSet.named().with_values({"f_c": 61.0}).save(path)
    assert ParameterSet.from_file_or_name(str(path))["f_c"].value == 61.0
    with pytest.raises(ParameterError, match="cannot read"):
        ParameterSet.from_file_or_name(str(tmp_path / "absent.json"))


def _write(tmp_path, name, text):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("  isothermal: {vlaue: 1.0}\n", "unknown field 'vlaue'; did you mean 'value'"),
        ("  isothrmal: {value: 1.0}\n", "unknown parameter 'isothrmal'; did you mean 'isothermal'"),
        ("  isothermal: {value: one}\n", "isothermal: value = 'one' is not a number"),
        ("  isothermal: {vary: 1}\n", "vary = 1 is not true/false"),
        ("  isothermal: {unit: ''}\n", "unit = '' is not a non-empty string"),
    ],
)
def test_bad_overlay_files(tmp_path, sets, body, message):
    base = {"yu2021-table1": sets["yu2021-table1"].parameters}
    path = _write(
        tmp_path,
        "x",
        "schema: eer-params-overlay/1\nname: x\nbase: yu2021-table1\nparameters:\n" + body,
    )
    with pytest.raises(ParameterError, match=message):
        read_set_file(path, base)


def test_bad_set_files(tmp_path, sets):
    base = {"yu2021-table1": sets["yu2021-table1"].parameters}
    head = "schema: eer-params-overlay/1\nname: {name}\nbase: {base}\nparameters: {{}}\n"
    path = _write(tmp_path, "x", head.format(name="x", base="yu2021-tabel1"))
    with pytest.raises(ParameterError, match="base set 'yu2021-tabel1' unknown; did you mean"):
        read_set_file(path, base)
    path = _write(tmp_path, "x", head.format(name="y", base="yu2021-table1"))
    with pytest.raises(ParameterError, match="name 'y', expected 'x'"):
        read_set_file(path, base)
    # a complete set must give every parameter with every field
    text = (SETS_DIR / "yu2021-table1.yaml").read_text(encoding="utf-8")
    short = _write(
        tmp_path, "yu2021-table1", text.replace("    provenance: Yu 2021 Table 1\n", "", 1)
    )
    with pytest.raises(ParameterError, match="parameter R lacks provenance"):
        read_set_file(short, {})
    gone = text.split("  kappa:\n")[0] + "\n"
    with pytest.raises(ParameterError, match="lacks parameter kappa"):
        read_set_file(_write(tmp_path, "yu2021-table1", gone), {})
    with pytest.raises(ParameterError, match="schema 'eer-params/9'"):
        read_set_file(
            _write(tmp_path, "yu2021-table1", text.replace("eer-params/1", "eer-params/9")), {}
        )
