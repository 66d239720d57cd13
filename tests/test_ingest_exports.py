"""CSV exports as a lab really has them, read through a bench profile.

A sample-campaign run (raw_data/*.mcap, read with ``pipeline.read_run``) is
written as a German Excel export: Windows-1252, ``;``, decimal comma, a
two-line preamble, a header without units and a units row under it
(``bar``, ``°C``), an ISO 8601 timestamp column, a comment column
(``Bemerkung``, with ``Ölstand`` and a quoted ``;``), an oil-temperature column
and the supply pressure in mbar with a thousands separator (``5.013,2``).
Read through a profile, it must give the MCAP's run table.

Tolerance: half a unit of the last decimal written, converted to SI: pressures
2 decimals of bar (500 Pa; the MCAP holds 0.001 bar, so the rounding is real),
the supply 1 decimal of mbar (5 Pa), the displacement 2 decimals of mm (5e-6 m),
the force 1 decimal of N (0.05 N), the flows 3 decimals of L/min (0.5e-3 L/min
x 1.185e-3/60 kg/s per L/min = 9.9e-9 kg/s); times in microseconds (0.5 us).
Float round-off (1e-9 of the value) on top. The valves come back exactly.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from bench_logs import RHO_ANR, write_profile
from conftest import RAW

from pipeline import read_run
from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.ingest import csv_text, ingest, load_table
from pipeline.ingest.profile import load_profile

RID = "ps5_pb0.5_vt2"
LPM = 1e3 * 60.0 / RHO_ANR  # kg/s -> L/min ANR
#: column, unit in the units row, SI -> written value, decimals, SI per written unit
COLUMNS = {
    "p_a": ("Druck Kammer A", "bar", 2, 1e5),
    "p_b": ("Druck Kammer B", "bar", 2, 1e5),
    "p_t": ("Druck Speicher", "bar", 2, 1e5),
    "p_s": ("Versorgungsdruck", "mbar", 1, 1e2),
    "x": ("Weg", "mm", 2, 1e-3),
    "force": ("Kraft", "N", 1, 1.0),
    "q_supply": ("Durchfluss Versorgung", "l/min", 3, 1.0 / LPM),
    "q_tank": ("Durchfluss Speicher", "l/min", 3, 1.0 / LPM),
}
VALVES = {"val1": "Ventil 1", "val2": "Ventil 2", "val3": "Ventil 3"}
PREAMBLE = ["Messprotokoll Prüfstand 2;;", "Datum;03.11.2020;"]


@pytest.fixture(scope="module")
def run():
    return read_run(RAW / f"{RID}.mcap")


def _german(v: float, decimals: int, thousands: bool = False) -> str:
    if np.isnan(v):
        return ""
    text = f"{v:,.{decimals}f}" if thousands else f"{v:.{decimals}f}"
    return text.replace(",", "\0").replace(".", ",").replace("\0", ".")


def write_export(path, run, preamble=PREAMBLE, encoding="cp1252"):
    """``run`` as a German Excel export with a preamble, a units row, times and comments."""
    d, p_amb = run.data, run.meta.ambient_pressure_pa
    start = pd.Timestamp("2020-11-03T10:12:00")
    stamps = start + pd.to_timedelta(np.rint(d["t"].to_numpy() * 1e6), unit="us")
    frame = {"Zeitstempel": [s.strftime("%Y-%m-%dT%H:%M:%S.%f") for s in stamps]}
    units = {"Zeitstempel": ""}
    for s, (name, unit, decimals, si) in COLUMNS.items():
        v = d[s].to_numpy() - (p_amb if s.startswith("p_") else 0.0)
        frame[name] = [_german(x / si, decimals, thousands=s == "p_s") for x in v]
        units[name] = unit
    for s, name in VALVES.items():
        frame[name] = d[s].astype(int).astype(str).tolist()
        units[name] = ""
    frame["Öltemperatur"] = ["20,5"] * len(d)
    units["Öltemperatur"] = "°C"
    notes = [""] * len(d)
    notes[0], notes[len(d) // 2] = "Bemerkung: Ölstand geprüft", "Filter neu; Druck ok"
    frame["Bemerkung"] = notes
    units["Bemerkung"] = ""
    table = pd.concat([pd.DataFrame([units]), pd.DataFrame(frame)], ignore_index=True)
    text = table.to_csv(sep=";", index=False, lineterminator="\r\n")
    path.write_bytes(("\r\n".join(preamble) + "\r\n" * bool(preamble) + text).encode(encoding))
    return path


def export_profile(run, **csv) -> dict:
    m = run.meta
    signals = {
        "p_a": {"channel": "Druck Kammer A", "reference": "gauge"},  # unit from the units row
        "p_b": {"channel": "Druck Kammer B", "unit": "bar", "reference": "gauge"},  # both agree
        "p_t": {"channel": "Druck Speicher", "reference": "gauge"},
        "p_s": {"channel": "Versorgungsdruck", "unit": "mbar", "reference": "gauge"},
        "x": {"channel": "Weg"},
        "force": {"channel": "Kraft", "unit": "N"},
        "q_supply": {"channel": "Durchfluss Versorgung", "reference": "ANR"},
        "q_tank": {"channel": "Durchfluss Speicher", "unit": "L/min", "reference": "ANR"},
        **{s: {"channel": name, "threshold": 0.5} for s, name in VALVES.items()},
    }
    return {
        "name": "lab-export",
        "time": {"channel": "Zeitstempel"},
        "csv": {"delimiter": ";", "decimal": ",", "skip_rows": len(PREAMBLE), **csv},
        "signals": signals,
        "meta": {
            "rig": m.rig,
            "load_mass_kg": m.load_mass_kg,
            "ambient_pressure_pa": m.ambient_pressure_pa,
            "ambient_temperature_k": m.ambient_temperature_k,
            "recovery": m.recovery,
            "date": m.date,
            "notes": "",
        },
        "run_id_pattern": "ps{supply_pressure_bar}_pb{critical_pressure_bar}_vt{tank_volume_l}",
    }


def tolerance(col: str, values: np.ndarray) -> float:
    if col == "t":
        return 0.5e-6
    if col in COLUMNS:
        _, _, decimals, si = COLUMNS[col]
        return 0.5 * 10.0**-decimals * si + 1e-9 * float(np.nanmax(np.abs(values)))
    return 0.0


def test_windows_1252_export_gives_the_mcap_run_table(tmp_path, run):
    f = write_export(tmp_path / f"{RID}.csv", run)
    raw = f.read_bytes()
    assert "Ölstand".encode("cp1252") in raw and "°C".encode("cp1252") in raw
    with pytest.raises(UnicodeDecodeError):
        raw.decode("utf-8")
    assert b"5.0" in raw or b"4.9" in raw  # the supply in mbar with a thousands separator
    prof = write_profile(tmp_path / "bench.yaml", export_profile(run))
    runs, results = ingest([f], tmp_path / "runs", profile=prof, workers=1, quiet=True)
    assert all(r.ok for r in results), [r.error for r in results]
    got = load_table(tmp_path / "runs" / f"{RID}.parquet")
    want = run.data
    assert list(got.data.columns) == list(want.columns) and len(got.data) == len(want)
    diffs = {}
    for col in want.columns:
        a, b = got.data[col].to_numpy(float), want[col].to_numpy(float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), col
        diffs[col] = float(np.nanmax(np.abs(a - b)))
        assert diffs[col] <= tolerance(col, b), f"{col}: {diffs[col]}"
    assert diffs["p_a"] > 100.0  # the rounding to 2 decimals of bar really happened
    assert got.meta.run_id == RID and got.gaps == []
    # the encoding was detected and said; no other note
    assert got.warnings == [
        "read as cp1252 text (detected; csv.encoding in profile bench.yaml fixes it)"
    ]
    assert "cp1252" in runs.loc[0, "warnings"] and runs.loc[0, "status"] == "ok"


def test_latin_1_export_and_given_encoding(tmp_path, run):
    """A Latin-1 file reads as its Windows-1252 superset; a given encoding is used as given."""
    short = type(run)(run.data.iloc[:300].reset_index(drop=True), run.meta, run.source)
    f = write_export(tmp_path / f"{RID}.csv", short, encoding="latin_1")
    doc = export_profile(short)
    got = read_run(f, profile=write_profile(tmp_path / "a.yaml", doc))
    assert any("cp1252" in w for w in got.warnings)
    doc["csv"]["encoding"] = "latin-1"
    got = read_run(f, profile=write_profile(tmp_path / "b.yaml", doc))
    assert got.warnings == []
    doc["csv"]["encoding"] = "utf-8"
    with pytest.raises(InputError, match=r"not utf-8 text .*csv\.encoding in profile c\.yaml"):
        read_run(f, profile=write_profile(tmp_path / "c.yaml", doc))


def test_units_row_units_and_a_disagreement(tmp_path, run):
    """The profile's unit wins over the units row's, with a warning; none from either: an error."""
    short = type(run)(run.data.iloc[:300].reset_index(drop=True), run.meta, run.source)
    f = write_export(tmp_path / f"{RID}.csv", short)
    doc = export_profile(short, encoding="cp1252")
    doc["signals"]["p_t"]["unit"] = "kPa"  # the units row says bar
    got = read_run(f, profile=write_profile(tmp_path / "a.yaml", doc))
    assert got.warnings == [
        "p_t: the file gives channel 'Druck Speicher' in bar, profile a.yaml in kPa; "
        "the profile's is used"
    ]
    gauge = short.data["p_t"].to_numpy() - short.meta.ambient_pressure_pa
    read = got.data["p_t"].to_numpy() - short.meta.ambient_pressure_pa
    np.testing.assert_allclose(read, gauge / 100, rtol=0, atol=tolerance("p_t", gauge) / 100)
    doc["signals"]["force"] = {"channel": "Bemerkung"}
    with pytest.raises(InputError, match=r"row 5, column 'Bemerkung': 'Bemerkung: Ölstand"):
        read_run(f, profile=write_profile(tmp_path / "b.yaml", doc))
    doc["signals"]["force"] = {"channel": "Ventil 1"}
    doc["signals"]["val1"] = {"channel": "Öltemperatur"}
    with pytest.raises(InputError, match=r"gives signals\.force no unit and the file states no"):
        read_run(f, profile=write_profile(tmp_path / "c.yaml", doc))


def test_eer_profile_finds_preamble_units_encoding_and_times(tmp_path, run, capsys):
    f = write_export(tmp_path / f"{RID}.csv", run)
    out = tmp_path / "bench.yaml"
    assert main(["profile", str(f), "--out", str(out)]) == 0
    listing = capsys.readouterr().out
    assert (
        "CSV (cp1252 text, detected; delimiter ';', decimal ','; header on line 3, "
        "units row under it)" in listing
    )
    assert "'Öltemperatur'" in listing and "[°C]" in listing and "[mbar]" in listing
    assert "'Bemerkung'" in listing and "text (not read)" in listing
    prof = load_profile(out)
    assert (prof.csv.delimiter, prof.csv.decimal, prof.csv.skip_rows) == (";", ",", 2)
    assert prof.csv.encoding == "cp1252" and prof.time.channel == "Zeitstempel"
    mapped = {s: sig.channel for s, sig in prof.mapped().items()}
    assert mapped == {s: c[0] for s, c in COLUMNS.items()} | VALVES
    assert prof.signals.p_s.unit == "mbar" and prof.signals.x.unit == "mm"
    # --skip-rows given: used as given (0 reads the preamble as the header)
    assert main(["profile", str(f), "--out", str(out), "--force", "--skip-rows", "2"]) == 0
    assert load_profile(out).csv.skip_rows == 2
    capsys.readouterr()
    assert main(["profile", str(f), "--out", str(out), "--force", "--skip-rows", "0"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(
        "not a readable CSV with delimiter ';' after 0 preamble line(s) "
        "(Expected 3 fields in line 3, saw 14); check --delimiter and --skip-rows"
    )


def test_a_bad_cell_in_a_mapped_column_only(tmp_path, run):
    """Garbage in an unmapped column is ignored; in a mapped one it is refused by row and column."""
    short = type(run)(run.data.iloc[:300].reset_index(drop=True), run.meta, run.source)
    f = write_export(tmp_path / f"{RID}.csv", short)
    lines = f.read_bytes().decode("cp1252").split("\r\n")
    cells = lines[10].split(";")
    cells[-2] = "n/a #?"  # Öltemperatur, unmapped
    lines[10] = ";".join(cells)
    f.write_bytes("\r\n".join(lines).encode("cp1252"))
    prof = write_profile(tmp_path / "a.yaml", export_profile(short))
    read_run(f, profile=prof)
    cells[1] = "1,2.3"  # Druck Kammer A
    lines[10] = ";".join(cells)
    f.write_bytes("\r\n".join(lines).encode("cp1252"))
    with pytest.raises(
        InputError, match=r"row 11, column 'Druck Kammer A': '1,2\.3' is not a number"
    ):
        read_run(f, profile=prof)


@pytest.mark.parametrize(
    "cell, value",
    [
        ("1.013,2", 1013.2),
        ("1.013", 1013.0),
        ("-12.345.678,25", -12345678.25),
        ("5,5", 5.5),
        ("", np.nan),
        ("12.34,5", None),
        ("0.5", None),
        ("1.0132,5", None),
        ("1.013.2", None),
    ],
)
def test_thousands_separator_only_where_unambiguous(cell, value):
    values, bad = csv_text.numbers(pd.Series([cell]), ",")
    if value is None:
        assert bad[0]
    else:
        assert not bad[0] and (np.isnan(values[0]) if np.isnan(value) else values[0] == value)


def test_iso_times_with_offsets_and_decimal_commas():
    got = csv_text.times(pd.Series(["2020-11-03T10:12:00,5+01:00", "2020-11-03 09:12:01.25Z", ""]))
    seconds = (got - got[0]) / np.timedelta64(1, "ns") * 1e-9
    assert seconds[1] == pytest.approx(0.75) and np.isnat(got[2])
    assert csv_text.times(pd.Series(["2020-11-03T10:12:00", "gestern"])) is None


@pytest.mark.parametrize("given", ["\t", "tab", "\\t", "TAB"])
def test_tab_delimited_export(tmp_path, run, given, capsys):
    """Excel's "Unicode text" (UTF-16, tab): every way of naming a tab reads it."""
    short = type(run)(run.data.iloc[:200].reset_index(drop=True), run.meta, run.source)
    src = write_export(tmp_path / "src.csv", short, preamble=[])
    text = src.read_bytes().decode("cp1252").replace(";", "\t")
    f = tmp_path / f"{RID}.txt"
    f.write_bytes(text.encode("utf-16"))
    out = tmp_path / "bench.yaml"
    assert main(["profile", str(f), "--out", str(out), "--delimiter", given]) == 0
    assert "CSV (utf-16 text, detected; delimiter '\\t'" in capsys.readouterr().out
    assert load_profile(out).csv.delimiter == "\t"
    doc = export_profile(short, delimiter=given, skip_rows=0)
    got = read_run(f, profile=write_profile(tmp_path / "p.yaml", doc))
    want = short.data["p_a"].to_numpy()
    np.testing.assert_allclose(got.data["p_a"], want, rtol=0, atol=tolerance("p_a", want))


def test_hints_name_the_command_s_own_flags(tmp_path, run, capsys):
    short = type(run)(run.data.iloc[:50].reset_index(drop=True), run.meta, run.source)
    f = write_export(tmp_path / f"{RID}.csv", short)
    out = str(tmp_path / "b.yaml")
    assert main(["profile", str(f), "--out", out, "--encoding", "utf-8"]) == 1
    err = capsys.readouterr().err
    assert "give the encoding with --encoding" in err and "csv." not in err
    assert main(["profile", str(f), "--out", out, "--delimiter", "|"]) == 1
    err = capsys.readouterr().err
    assert "--delimiter" in err and "--skip-rows" in err and "csv." not in err
    assert main(["profile", str(f), "--out", out, "--skip-rows", "-1"]) == 2
    assert "--skip-rows -1: must be 0 or more" in capsys.readouterr().err


@pytest.mark.parametrize(
    "text, layout, columns, units",
    [
        # an Excel preamble padded with delimiters to the table's width, a units row
        (
            "Protokoll;;\nDatum;03.11.2020;\nVersuch;12;\nZeit;p_a;x\ns;bar;mm\n0,0;1,5;2\n0,1;1,6;2\n",
            (";", ",", 3, True),
            ["Zeit", "p_a", "x"],
            ["s", "bar", "mm"],
        ),
        # a trailing delimiter on the data lines only
        ("a;b;c\n1,5;2;3;\n1,6;2;3;\n", (";", ",", 0, False), ["a", "b", "c"], ["", "", ""]),
        ("t,p\n[s],[bar]\n0,1\n1,2\n", (",", ".", 0, True), ["t", "p"], ["[s]", "[bar]"]),
        ("t\tp\n0\t1,5\n1\t1,5\n", ("\t", ",", 0, False), ["t", "p"], ["", ""]),
        # a quoted delimiter in a comment; short names are no units row
        ('t;pa;c\n0;1,5;"a;b"\n1;1,5;\n', (";", ",", 0, False), ["t", "pa", "c"], ["", "", ""]),
    ],
)
def test_layout_is_found(text, layout, columns, units):
    found = csv_text.find_layout(text)
    assert (found.delimiter, found.decimal, found.header, found.units) == layout
    frame, got_units, _ = csv_text.read_cells(text, found)
    assert list(frame.columns) == columns and got_units == units and len(frame) == 2


def test_a_first_data_row_of_ones_is_no_units_row():
    text = "a;b;c\n1;1;1\n0;1;2\n"
    for header in (None, 0):
        found = csv_text.find_layout(text, header=header)
        assert (found.header, found.units) == (0, False)
        assert len(csv_text.read_cells(text, found)[0]) == 2


def test_a_time_off_by_orders_of_magnitude_is_refused(tmp_path):
    """``0.2e9`` for ``0.2`` s in the bench's own export: refused by name, not a 1.5 TB clock."""
    src = RAW / "csv" / "ps6_pb1.0_vt4.csv"
    lines = src.read_text().splitlines()[:301]
    cells = lines[300].split(",")  # the last sample
    cells[0] = "0.2e9"
    lines[300] = ",".join(cells)
    f = tmp_path / src.name
    f.write_text("\n".join(lines) + "\n")
    (tmp_path / "ps6_pb1.0_vt4.json").write_text((RAW / "csv" / "ps6_pb1.0_vt4.json").read_text())
    with pytest.raises(InputError, match=r"times jump by 2e\+08 s after sample 298"):
        read_run(f)
