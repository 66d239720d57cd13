"""Bad profiles and bad logs of another bench: one line ``FILE: what is wrong``.

Each bad file of a batch is reported on its own line, leaves no output, and the
other files of the batch are still ingested (as for MCAP, tests/test_ingest_bad_input.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml
from bench_logs import logged_signals, profile_doc, write_profile, write_tdms
from conftest import RAW

from pipeline import read_run
from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.ingest.profile import ProfileError, load_profile

RID = "ps6_pb1.0_vt4"


@pytest.fixture(scope="module")
def run():
    return read_run(RAW / f"{RID}.mcap")


@pytest.fixture()
def good_doc(run):
    doc = profile_doc("tdms", run, group="Bench")
    doc["meta"]["notes"] = ""
    return doc


def _edit(doc, dotted, value):
    *head, last = dotted.split(".")
    node = doc
    for k in head:
        node = node[k]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return doc


@pytest.mark.parametrize(
    "key, value, words",
    [
        (
            "signals.forse",
            {"channel": "Load cell", "unit": "N"},
            ["signals.forse", "unknown signal 'forse'", "did you mean 'force'"],
        ),
        ("signals.p_a.chanel", "PT1", ["signals.p_a.chanel", "unknown key", "'channel'"]),
        ("signals.p_a.unit", "barr", ["signals.p_a.unit", "'barr'", "did you mean 'bar'"]),
        ("signals.p_b.reference", "gage", ["signals.p_b.reference", "did you mean 'gauge'"]),
        ("signals.q_tank.reference", "ANT", ["signals.q_tank.reference", "did you mean 'ANR'"]),
        ("signals.x.unit", "bar", ["signals.x.unit", "unknown length unit 'bar'"]),
        ("signals.val1.unit", "V", ["signals.val1.unit", "a valve takes only"]),
        ("signals.p_s", ..., ["signals.p_s is missing"]),
        ("signals.p_a.volts", [1.0, 1.0], ["empty span"]),
        ("signals.p_a.range", ..., ["'volts' and 'range' go together"]),
        ("signals.p_b.channel", "PT1 chamber a", ["signals.p_b.channel", "already mapped to p_a"]),
        ("fromat", "tdms", ["unknown key 'fromat'", "did you mean 'format'"]),
        ("format", "tdmss", ["format", "'tdmss'", "did you mean 'tdms'"]),
        ("time", {"waveform": True, "rate_hz": 1000}, ["exactly one of"]),
        ("meta.load_mas_kg", 30, ["meta.load_mas_kg", "did you mean 'load_mass_kg'"]),
        ("run_id_pattern", "ps{suply_pressure_bar}", ["did you mean 'supply_pressure_bar'"]),
    ],
)
def test_profile_schema_errors_name_the_key_and_the_nearest_name(
    tmp_path, good_doc, key, value, words
):
    prof = write_profile(tmp_path / "bench.yaml", _edit(good_doc, key, value))
    with pytest.raises(ProfileError) as info:
        load_profile(prof)
    msg = str(info.value)
    assert msg.startswith(f"{prof}: ") and "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_bad_profile_stops_the_ingest_before_any_file(tmp_path, run, good_doc, capsys):
    """Exit 1 with the profile's one line; no file is read, nothing is written."""
    prof = write_profile(
        tmp_path / "bench.yaml", _edit(good_doc, "signals.forse", {"channel": "x"})
    )
    log = write_tdms(tmp_path / f"{RID}.tdms", run)
    out = tmp_path / "out"
    rc = main(["ingest", str(log), "--profile", str(prof), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert err[0].startswith(f"eer ingest: {prof}: signals.forse: unknown signal 'forse'")
    assert not (out / f"{RID}.parquet").exists()


def test_unquoted_yaml_date_is_an_iso_string(tmp_path, good_doc):
    text = yaml.safe_dump(good_doc, sort_keys=False)
    good_doc["meta"]["date"] = "2020-11-03T10:12:00+08:00"
    text = yaml.safe_dump(good_doc, sort_keys=False).replace(
        "'2020-11-03T10:12:00+08:00'", "2020-11-03T10:12:00+08:00"
    )
    assert "date: 2020-11-03T10:12:00+08:00" in text
    (tmp_path / "b.yaml").write_text(text, "utf-8")
    assert load_profile(tmp_path / "b.yaml").meta["date"] == "2020-11-03T10:12:00+08:00"


def test_not_yaml_and_missing_profile(tmp_path):
    bad = tmp_path / "bench.yaml"
    bad.write_text("name: [unclosed\n", "utf-8")
    with pytest.raises(ProfileError, match="not valid YAML at line"):
        load_profile(bad)
    with pytest.raises(ProfileError, match="bench profile not found"):
        load_profile(tmp_path / "nope.yaml")


def _truncate(src, dst, keep_fraction):
    raw = src.read_bytes()
    dst.write_bytes(raw[: int(len(raw) * keep_fraction)])
    return dst


def _unequal(path, run):
    """A TDMS file whose LVDT channel is 100 samples shorter than the others."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    sig = logged_signals(run)
    with TdmsWriter(str(path)) as w:
        objs = [
            RootObject({"ambient_pressure_pa": "101000.0", "date": run.meta.date}),
            GroupObject("Bench"),
        ]
        from bench_logs import TDMS_NAMES

        for s, name in TDMS_NAMES.items():
            data = sig[s][:-100] if s == "x" else sig[s]
            props = {"wf_increment": 0.001, "wf_start_offset": 0.0}
            objs.append(ChannelObject("Bench", name, data, properties=props))
        w.write_segment(objs)
    return path


def test_bad_logs_in_a_batch(tmp_path, run, good_doc, capsys):
    """Every bad file: one line FILE: defect, exit 1, no output; the good ones are ingested."""
    from nptdms import ChannelObject, GroupObject, TdmsWriter

    logs = tmp_path / "logs"
    logs.mkdir()
    good = write_tdms(logs / "ps6_pb1.0_vt4.tdms", run)
    write_tdms(logs / "ps5_pb1.0_vt3.tdms", run)  # a second good file (same data, other name)
    trunc = _truncate(good, logs / "ps7_pb1.0_vt4.tdms", 0.6)
    unequal = _unequal(logs / "ps7_pb1.5_vt4.tdms", run)
    wrong_name = write_tdms(logs / "run_042.tdms", run)
    lacking = logs / "ps5_pb1.5_vt2.tdms"
    with TdmsWriter(str(lacking)) as w:
        w.write_segment(
            [
                GroupObject("Bench"),
                ChannelObject(
                    "Bench", "PT1 Chamber A", np.ones(10), properties={"wf_increment": 0.001}
                ),
            ]
        )
    not_tdms = logs / "ps5_pb0.5_vt2.tdms"
    not_tdms.write_bytes(b"PK\x03\x04 this is a zip file")
    prof = write_profile(tmp_path / "bench.yaml", good_doc)
    out = tmp_path / "out"
    rc = main(
        [
            "ingest",
            str(logs),
            "--profile",
            str(prof),
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "1",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    expected = {
        trunc: ["truncated TDMS", "use --salvage"],
        unequal: ["channels of unequal length", "'LVDT' 11977", "the others 12077"],
        wrong_name: ["'run_042' does not match run_id_pattern"],
        lacking: [
            "maps p_a to channel 'PT1 chamber a', which the file lacks",
            "did you mean 'PT1 Chamber A'",
        ],
        not_tdms: ["not a TDMS file"],
    }
    assert len(err) == len(expected), err
    for f, words in expected.items():
        line = next(line for line in err if line.startswith(f"{f}: "))
        for w in words:
            assert w in line, line
        assert not (out / f"{f.stem}.parquet").exists()
    for f in (good, logs / "ps5_pb1.0_vt3.tdms"):
        assert (out / f"{f.stem}.parquet").exists()
    runs = __import__("pandas").read_csv(out / "runs.csv")
    assert sorted(runs.loc[runs.status == "ok", "run_id"]) == ["ps5_pb1.0_vt3", "ps6_pb1.0_vt4"]
    assert (runs.loc[runs.status == "failed", "error"].str.len() > 0).all()


def test_truncated_tdms_salvaged(tmp_path, run, good_doc):
    """A crashed logger: --salvage keeps the samples every channel holds and says so."""
    full = write_tdms(tmp_path / "full.tdms", run)
    trunc = _truncate(full, tmp_path / f"{RID}.tdms", 0.6)
    prof = load_profile(write_profile(tmp_path / "bench.yaml", good_doc))
    with pytest.raises(InputError, match="truncated TDMS"):
        read_run(trunc, profile=prof)
    got = read_run(trunc, salvage=True, profile=prof)
    assert any(w.startswith("salvaged truncated TDMS") for w in got.warnings)
    n = len(got.data)
    # 60 % of the bytes: 3 of the 6 complete 2000-sample segments plus part of the 4th
    assert 6000 <= n < 8000
    want = run.data.iloc[:n].reset_index(drop=True)
    assert np.allclose(got.data["p_a"], want["p_a"], atol=40.0)
    assert (got.data["val3"] == want["val3"]).all()


def test_voltage_outside_the_span_is_flagged_out_of_range(tmp_path, run, good_doc):
    """p_a at 5.3 V (7.5 % of the 4 V span above 5 V) for 50 samples: out of range; p_b at
    5.06 V (within 2 %) for 10: at the end of its span; both with their share of 12077."""
    data = run.data.copy()
    data.loc[1000:1049, "p_a"] = run.meta.ambient_pressure_pa + 10.75e5  # 5.3 V
    data.loc[2000:2009, "p_b"] = run.meta.ambient_pressure_pa + 10.15e5  # 5.06 V: within 2 %
    f = write_tdms(tmp_path / f"{RID}.tdms", type(run)(data, run.meta, run.source))
    got = read_run(f, profile=load_profile(write_profile(tmp_path / "b.yaml", good_doc)))
    flags = [w for w in got.warnings if "out of range" in w]
    assert len(flags) == 1 and flags[0].startswith("p_a: sensor voltage out of range")
    assert "for 50 sample(s) (0.41 %), first at 1.000 s" in flags[0]
    ends = [w for w in got.warnings if "at the end of its span" in w]
    assert ends == [
        "p_b: sensor voltage at the end of its span (5 V, 10 bar) "
        "for 10 sample(s) (0.083 %), first at 2.000 s"
    ]


def test_without_a_profile_a_tdms_log_asks_for_one(tmp_path, run):
    f = write_tdms(tmp_path / f"{RID}.tdms", run)
    with pytest.raises(InputError, match="needs a bench profile"):
        read_run(f)


def test_profile_for_another_format(tmp_path, run, good_doc):
    f = write_tdms(tmp_path / f"{RID}.tdms", run)
    good_doc["format"] = "lvm"
    prof = load_profile(write_profile(tmp_path / "b.yaml", good_doc))
    with pytest.raises(InputError, match=r"reads lvm logs, not \.tdms files"):
        read_run(f, profile=prof)


def test_eer_run_passes_the_profile_and_reingests_when_it_changes(tmp_path, good_doc):
    from pipeline.workflow import steps as rs

    prof = write_profile(tmp_path / "bench.yaml", good_doc)
    lay = rs.Layout(raw=tmp_path / "raw", root=tmp_path, config=None, profile=prof)
    assert rs.step_argv("ingest", lay)[-2:] == ["--profile", str(prof)]
    before = rs.fingerprint("ingest", lay, "code")
    prof.write_text(yaml.safe_dump({**good_doc, "name": "renamed"}), "utf-8")
    assert rs.fingerprint("ingest", lay, "code")["inputs"] != before["inputs"]
    assert "--profile" not in rs.step_argv("ingest", rs.Layout())
    # a raw folder's own bench.yaml: part of the raw folder, an input of ingest (DVC: raw_data)
    raw = tmp_path / "raw"
    raw.mkdir()
    lay = rs.Layout(raw=raw, root=tmp_path, config=None)
    write_profile(raw / "bench.yaml", good_doc)
    before = rs.fingerprint("ingest", lay, "code")
    write_profile(raw / "bench.yaml", {**good_doc, "name": "renamed"})
    assert rs.fingerprint("ingest", lay, "code")["inputs"] != before["inputs"]


def _short(run, n=2000):
    """The first 2 s of a run (idle and the first extension): enough for a log's checks."""
    return type(run)(run.data.iloc[:n].reset_index(drop=True), run.meta, run.source)


def test_bad_text_logs_in_a_batch_of_two_folders(tmp_path, run, capsys):
    """A German CSV folder and an LVM folder, each with its own bench.yaml, in one ingest."""
    from bench_logs import GERMAN_NAMES, german_profile_doc, write_german_csv, write_lvm

    short = _short(run)
    csv_dir, lvm_dir = tmp_path / "csv", tmp_path / "lvm"
    csv_dir.mkdir()
    lvm_dir.mkdir()
    doc = german_profile_doc(short)
    doc["meta"]["notes"] = ""
    write_profile(csv_dir / "bench.yaml", doc)
    good_csv = write_german_csv(csv_dir / "ps6_pb1.0_vt4.csv", short)
    text = good_csv.read_bytes().decode("cp1252").splitlines()
    bad_number = csv_dir / "ps5_pb1.0_vt4.csv"
    row = text[812].split(";")
    row[1] = "12.34,5"  # no thousands separator (that is 1.234,5): refused
    bad_number.write_bytes("\n".join([*text[:812], ";".join(row), *text[813:]]).encode("cp1252"))
    backwards = csv_dir / "ps7_pb1.0_vt4.csv"
    backwards.write_bytes(
        "\n".join([*text[:500], text[501], text[500], *text[502:]]).encode("cp1252")
    )
    lacking = csv_dir / "ps7_pb1.5_vt4.csv"
    header = text[0].split(";")
    drop = header.index(GERMAN_NAMES["x"])
    lacking.write_bytes(
        "\n".join(
            ";".join(c for i, c in enumerate(line.split(";")) if i != drop) for line in text
        ).encode("cp1252")
    )
    lvm_doc = profile_doc("lvm", short)
    lvm_doc["meta"].update(notes="", ambient_pressure_pa=short.meta.ambient_pressure_pa)
    write_profile(lvm_dir / "bench.yaml", lvm_doc)
    good_lvm = write_lvm(lvm_dir / "ps5_pb0.5_vt2.lvm", short, decimal=",")
    not_lvm = lvm_dir / "ps5_pb0.5_vt3.lvm"
    not_lvm.write_text("time,p\n0,1\n", "utf-8")
    lvm_lacking = lvm_dir / "ps5_pb0.5_vt4.lvm"
    lvm_lacking.write_bytes(good_lvm.read_bytes().replace(b"PT3 tank", b"PT3 Tank"))
    out = tmp_path / "out"
    rc = main(
        ["ingest", str(csv_dir), str(lvm_dir), "--out", str(out), "--quiet", "--workers", "1"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    expected = {
        bad_number: ["row 813, column 'Druck Kammer A [V]': '12.34,5' is not a number"],
        backwards: ["time channel 'Zeit [s]': times go backwards at sample 500"],
        lacking: ["maps x to channel 'Weg [V]', which the file lacks"],
        not_lvm: ["not an LVM file"],
        lvm_lacking: ["maps p_t to channel 'PT3 tank'", "did you mean 'PT3 Tank'"],
    }
    assert len(err) == len(expected), err
    for f, words in expected.items():
        line = next(line for line in err if line.startswith(f"{f}: "))
        for w in words:
            assert w in line, line
        assert not (out / f"{f.stem}.parquet").exists()
    runs = pd.read_csv(out / "runs.csv", keep_default_na=False)
    ok = runs[runs.status == "ok"].set_index("run_id")["profile"].to_dict()
    assert ok == {"ps6_pb1.0_vt4": "test-csv", "ps5_pb0.5_vt2": "test-lvm"}


def test_several_groups_need_a_group(tmp_path, run, good_doc):
    f = write_tdms(tmp_path / f"{RID}.tdms", _short(run))
    del good_doc["group"]
    prof = load_profile(write_profile(tmp_path / "b.yaml", good_doc))
    with pytest.raises(InputError, match="has 2 groups \\('Bench', 'Environment'\\)"):
        read_run(f, profile=prof)
    good_doc["group"] = "bench"
    prof = load_profile(write_profile(tmp_path / "b.yaml", good_doc))
    with pytest.raises(InputError, match=r"reads group 'bench'.*did you mean 'Bench'"):
        read_run(f, profile=prof)


def test_labview_crash_segment_of_unknown_size(tmp_path, run, good_doc):
    """LabVIEW crashed while writing: the last segment's length is 0xFFFF... and cut short."""
    full = write_tdms(tmp_path / "full.tdms", _short(run, 6000))
    raw = bytearray(full.read_bytes())
    last = raw.rfind(b"TDSm")
    raw[last + 12 : last + 20] = b"\xff" * 8
    raw_offset = int.from_bytes(raw[last + 20 : last + 28], "little")
    cut = tmp_path / f"{RID}.tdms"
    cut.write_bytes(bytes(raw[: last + 28 + raw_offset + 5000]))
    prof = load_profile(write_profile(tmp_path / "b.yaml", good_doc))
    with pytest.raises(InputError, match=r"truncated TDMS.*use --salvage"):
        read_run(cut, profile=prof)
    got = read_run(cut, profile=prof, salvage=True)
    # the two complete 2000-sample segments and some samples of the first channels' third
    assert 4000 <= len(got.data) < 6000


def test_eer_run_steps_ingest_with_a_profile(tmp_path, run, good_doc, capsys):
    """``eer run RAW --profile`` ingests through it, and again only when the profile changes."""
    raw = tmp_path / "raw"
    raw.mkdir()
    write_tdms(raw / f"{RID}.tdms", _short(run))
    prof = write_profile(tmp_path / "bench.yaml", good_doc)
    argv = ["run", str(raw), "--out", str(tmp_path), "--steps", "ingest", "--profile", str(prof)]
    assert main(argv) == 0
    runs = pd.read_csv(tmp_path / "data/runs/runs.csv")
    assert runs["profile"].tolist() == ["test-tdms"] and runs["status"].tolist() == ["ok"]
    capsys.readouterr()
    assert main(argv) == 0
    assert "ingest: up to date" in capsys.readouterr().err
    write_profile(prof, {**good_doc, "name": "nilab-2"})
    assert main(argv) == 0
    assert "ingest: up to date" not in capsys.readouterr().err
    assert pd.read_csv(tmp_path / "data/runs/runs.csv")["profile"].tolist() == ["nilab-2"]
