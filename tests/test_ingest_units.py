"""Unit factors of the ingest against constants written out here, not the project's.

The files are written with the ``mcap`` library and ``csv`` directly (not with
``pipeline.ingest.mcap_writer``, which imports the reader's unit tables, so that a
wrong factor would cancel out), hold known values in every unit the reader accepts,
and the read run tables are compared with SI values computed from the definitions
below. Sources:

* NIST SP 811 (2008), Appendix B.8/B.9 and the SI prefixes: 1 bar = 1e5 Pa, 1 mbar =
  1e2 Pa, 1 psi = 1 lbf/in^2 with 1 lb = 0.453 592 37 kg, g_n = 9.806 65 m/s^2 and
  1 in = 0.0254 m (all exact), 1 L = 1e-3 m^3 (exact).
* ISO 8778: the ANR reference atmosphere of pneumatic flow ratings (100 kPa, 20 °C,
  65 % relative humidity), air density 1.185 kg/m^3.

Tolerances: the values are exact in binary to about 1e-16 relative; the reader does a
multiply and an add, so rel 1e-12 (with abs 1e-9 in [Pa]) is round-off only, and any
wrong factor (the smallest plausible error is a prefix, 10x, or a dropped gauge
offset, ~1e5 Pa) fails by many orders of magnitude. The ANR density is checked at
rel 1e-9: ISO 8778's value is given to four digits and used as exact.

The ANR density test fails while ``pipeline.constants`` computes the dry-air
p/(R T) = 1.1885 kg/m^3 instead of ISO 8778's 1.185 kg/m^3.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import orjson
import pytest

from pipeline.ingest import read_run

# -- independent constants (NIST SP 811, ISO 8778) --------------------------------------
PA = 1.0
BAR = 1.0e5 * PA
POUND_KG = 0.45359237
G_N = 9.80665
INCH_M = 0.0254
PSI = POUND_KG * G_N / INCH_M**2  # 6894.757... Pa
PRESSURE_PA = {"Pa": PA, "kPa": 1e3 * PA, "MPa": 1e6 * PA, "bar": BAR, "mbar": 1e-3 * BAR}
LENGTH_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "um": 1e-6, "µm": 1e-6}
FORCE_N = {"N": 1.0, "kN": 1e3}
LITRE_M3 = 1e-3
VOLUME_FLOW_M3_S = {
    "L/min": LITRE_M3 / 60.0,
    "l/min": LITRE_M3 / 60.0,
    "m3/s": 1.0,
    "m3/h": 1.0 / 3600.0,
}
RHO_ANR_ISO8778 = 1.185  # kg/m^3
MASS_FLOW_KG_S = {"kg/s": 1.0, "g/s": 1e-3}

REL, ABS_PA = 1e-12, 1e-9
#: the known values in SI (absolute pressures [Pa], x [m], force [N], volume flow [m^3/s])
P_GAUGE = {"chamber_a": 3.5 * BAR, "chamber_b": 0.25 * BAR, "tank": 2.0 * BAR, "supply": 6 * BAR}
X_M, FORCE, Q_M3_S = 0.1234, 250.0, {"supply": 100.0 * LITRE_M3 / 60.0, "to_tank": 0.02e-3}
P_AMB = 101_000.0
N = 20  # samples at 1 kHz
META = {
    "run_id": "units",
    "supply_pressure_bar": "6.0",
    "critical_pressure_bar": "1.0",
    "tank_volume_l": "4.0",
    "load_mass_kg": "30",
    "ambient_pressure_pa": str(P_AMB),
    "ambient_temperature_k": "293.0",
    "recovery": "true",
    "date": "2020-11-03T10:41:00+08:00",
    "rig": "imust-eer-1",
    "notes": "",
}
SCHEMAS = {
    "/bench/pressure": ("eer.Pressure", ("chamber_a", "chamber_b", "tank", "supply")),
    "/bench/displacement": ("eer.Displacement", ("x",)),
    "/bench/force": ("eer.Force", ("force",)),
    "/bench/flow": ("eer.Flow", ("supply", "to_tank")),
    "/bench/valves": ("eer.Valves", ("val1", "val2", "val3")),
}


def write_mcap(path: Path, p_unit="bar", p_ref="gauge", x_unit="mm", f_unit="N", q_unit="L/min"):
    """A bench MCAP file with constant readings of the known values in the given units."""
    from mcap.writer import Writer

    offset = P_AMB if p_ref == "gauge" else 0.0
    raw = {
        "/bench/pressure": {
            k: (v + P_AMB - offset) / PRESSURE_PA[p_unit] for k, v in P_GAUGE.items()
        },
        "/bench/displacement": {"x": X_M / LENGTH_M[x_unit]},
        "/bench/force": {"force": FORCE / FORCE_N[f_unit]},
        "/bench/flow": {k: v / VOLUME_FLOW_M3_S[q_unit] for k, v in Q_M3_S.items()},
    }
    chan_meta = {
        "/bench/pressure": {"unit": p_unit, "reference": p_ref},
        "/bench/displacement": {"unit": x_unit},
        "/bench/force": {"unit": f_unit},
        "/bench/flow": {"unit": q_unit, "reference": "ANR"},
        "/bench/valves": {},
    }
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        ids = {}
        for topic, (name, fields) in SCHEMAS.items():
            kind = "boolean" if topic == "/bench/valves" else "number"
            schema = {"type": "object", "properties": {f: {"type": kind} for f in fields}}
            sid = w.register_schema(name=name, encoding="jsonschema", data=orjson.dumps(schema))
            ids[topic] = w.register_channel(
                topic=topic, message_encoding="json", schema_id=sid, metadata=chan_meta[topic]
            )
        w.add_metadata("eer.run", META)
        t0 = 1_600_000_000_000_000_000
        for i in range(N):
            t = t0 + i * 1_000_000
            if i == 0:
                msg = orjson.dumps({"val1": False, "val2": False, "val3": True})
                w.add_message(ids["/bench/valves"], log_time=t, publish_time=t, data=msg)
            for topic, values in raw.items():
                w.add_message(ids[topic], log_time=t, publish_time=t, data=orjson.dumps(values))
        w.finish()
    return path


def _close(got, want, atol=0.0):
    got = np.asarray(got, dtype=float)
    assert np.allclose(got, want, rtol=REL, atol=atol), (got[:3], want)


def test_the_independent_tables_cover_every_unit_the_readers_accept():
    """A unit added to the readers without a check here fails this test."""
    from pipeline.ingest import profile, units

    assert set(units.PRESSURE_UNITS) == set(PRESSURE_PA)
    assert set(profile.PRESSURE_UNITS) == set(PRESSURE_PA) | {"psi"}
    assert set(units.LENGTH_UNITS) == set(LENGTH_M)
    assert set(units.FORCE_UNITS) == set(FORCE_N)
    assert set(units.FLOW_UNITS) == set(VOLUME_FLOW_M3_S)
    assert set(profile.MASS_FLOW_UNITS) == set(MASS_FLOW_KG_S)


@pytest.mark.parametrize("unit", sorted(PRESSURE_PA))
@pytest.mark.parametrize("reference", ["gauge", "absolute"])
def test_pressure_units_and_references(tmp_path, unit, reference):
    run = read_run(write_mcap(tmp_path / "units.mcap", p_unit=unit, p_ref=reference))
    for col, field in zip(("p_a", "p_b", "p_t", "p_s"), P_GAUGE, strict=True):
        _close(run.data[col], P_GAUGE[field] + P_AMB, atol=ABS_PA)


@pytest.mark.parametrize("unit", sorted(LENGTH_M))
def test_length_units(tmp_path, unit):
    run = read_run(write_mcap(tmp_path / "units.mcap", x_unit=unit))
    _close(run.data["x"], X_M)


@pytest.mark.parametrize("unit", sorted(FORCE_N))
def test_force_units(tmp_path, unit):
    run = read_run(write_mcap(tmp_path / "units.mcap", f_unit=unit))
    _close(run.data["force"], FORCE)


@pytest.mark.parametrize("unit", sorted(VOLUME_FLOW_M3_S))
def test_volume_flow_units_give_the_same_mass_flow(tmp_path, unit):
    """The same volume flow in every unit gives the same mass flow (the density aside)."""
    ref = read_run(write_mcap(tmp_path / "ref.mcap", q_unit="L/min")).data
    run = read_run(write_mcap(tmp_path / "units.mcap", q_unit=unit)).data
    for col in ("q_supply", "q_tank"):
        _close(run[col], ref[col].to_numpy(float))


def test_psi_and_mass_flow_units_of_bench_profiles():
    """psi and g/s exist only in bench profiles (their tables are checked directly)."""
    from pipeline.ingest import profile

    assert profile.PRESSURE_UNITS["psi"] == pytest.approx(PSI, rel=REL)
    for unit, factor in MASS_FLOW_KG_S.items():
        assert profile.MASS_FLOW_UNITS[unit] == pytest.approx(factor, rel=REL)


def test_anr_density_is_iso_8778():
    from pipeline.constants import RHO_ANR

    assert RHO_ANR == pytest.approx(RHO_ANR_ISO8778, rel=1e-9)


def test_anr_flow_of_an_mcap_file_is_mass_flow_at_iso_8778_density(tmp_path):
    run = read_run(write_mcap(tmp_path / "units.mcap")).data
    for col, field in (("q_supply", "supply"), ("q_tank", "to_tank")):
        assert np.allclose(run[col], Q_M3_S[field] * RHO_ANR_ISO8778, rtol=1e-9), col


def test_csv_export_columns_including_flows(tmp_path):
    """The logger's CSV export (bench-log-format.md): gauge bar, mm, N and L/min ANR."""
    header = "time_s,p_a_bar,p_b_bar,p_t_bar,p_s_bar,x_mm,force_n,q_supply_lpm,q_tank_lpm"
    q_lpm = {"supply": 120.0, "to_tank": 30.5}
    row = [P_GAUGE[k] / BAR for k in ("chamber_a", "chamber_b", "tank", "supply")]
    row += [X_M / 1e-3, FORCE, q_lpm["supply"], q_lpm["to_tank"]]
    lines = [header + ",val1,val2,val3"]
    lines += [f"{i * 1e-3:.3f}," + ",".join(repr(v) for v in row) + ",0,0,1" for i in range(N)]
    csv = tmp_path / "units.csv"
    csv.write_text("\n".join(lines) + "\n", encoding="utf-8")
    (tmp_path / "units.json").write_text(json.dumps(META), encoding="utf-8")
    d = read_run(csv).data
    for col, field in zip(("p_a", "p_b", "p_t", "p_s"), P_GAUGE, strict=True):
        _close(d[col], P_GAUGE[field] + P_AMB, atol=ABS_PA)
    _close(d["x"], X_M)
    _close(d["force"], FORCE)
    _close(d["t"], np.arange(N) * 1e-3)
    for col, field in (("q_supply", "supply"), ("q_tank", "to_tank")):
        want = q_lpm[field] * LITRE_M3 / 60.0 * RHO_ANR_ISO8778
        assert np.allclose(d[col], want, rtol=1e-9), (col, d[col].iloc[0], want)
