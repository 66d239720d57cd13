"""Nothing done is an error: no logs found, no run to fit, a report without any of its
inputs, a run whose required signal holds no sample. Each is one clear line and a
non-zero exit, and nothing is written; a report with some of its inputs is written
(exit 0) and says, in the report and on stderr, what is missing.

Everything runs in-process through ``pipeline.cli.main``.
"""

from __future__ import annotations

import numpy as np
import pytest
from bench_logs import profile_doc, write_lvm, write_profile
from conftest import REFERENCE_RUN

from pipeline.cli import main
from pipeline.ingest import ingest, read_run
from pipeline.ingest.run import AssemblyError, assemble
from pipeline.schema import REQUIRED_SENSORS


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_ingest_of_an_empty_folder_is_an_error_and_writes_nothing(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no logs here\n")
    out = tmp_path / "runs"
    assert main(["ingest", str(empty), "--out", str(out)]) == 1
    line = _one_line(capsys)
    assert line.startswith(f"eer ingest: {empty}: no bench log found (no mcap/csv file)"), line
    assert "--profile" in line  # TDMS and LVM logs need one
    assert not out.exists()


def test_run_on_a_folder_without_logs_says_so_before_any_step(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "o"
    assert main(["run", str(empty), "--out", str(out), "--quiet"]) == 1
    line = _one_line(capsys)
    assert line.startswith(f"eer run: {empty}: no bench log found"), line
    assert "runs.json" not in line
    assert not out.exists()


def test_fit_on_an_ingest_whose_every_run_failed_names_the_cause(tmp_path, capsys):
    """runs.csv of a failed ingest is the ingest's table, not a CSV log missing its
    sidecar (the message it got before)."""
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "broken.mcap").write_bytes(b"not an mcap file")
    runs = tmp_path / "runs"
    assert main(["ingest", "-q", "--workers", "1", str(logs), "--out", str(runs)]) == 1
    capsys.readouterr()
    assert (runs / "runs.csv").is_file()
    assert main(["fit", "-q", "--runs", str(runs), "--out", str(tmp_path / "p.json")]) == 1
    line = _one_line(capsys)
    assert line.startswith(f"eer fit: {runs}: no usable run: eer ingest read none"), line
    assert not (tmp_path / "p.json").exists()


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("nothing_runs") / "runs"
    assert main(["ingest", "-q", "--workers", "1", "--out", str(out), str(REFERENCE_RUN)]) == 0
    return out


def test_fit_that_holds_out_every_run_has_no_run_to_fit(one_run, tmp_path, capsys):
    out = tmp_path / "p.json"
    argv = ["fit", "-q", "--runs", str(one_run), "--out", str(out), "--holdout", "ps6_pb1.0_vt4"]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert line.startswith("eer fit: holdout 'ps6_pb1.0_vt4' holds out every run"), line
    assert "no run to fit" in line and not out.exists()


def test_report_without_any_input_is_an_error_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r1"
    argv = ["report", "-q", "--out", str(out)]
    for opt, name in (("--runs", "runs"), ("--energy", "energy"), ("--design", "design")):
        argv += [opt, str(tmp_path / name)]
    argv += ["--params", str(tmp_path / "p.json"), "--metrics", str(tmp_path / "m.csv")]
    assert main(argv) == 1
    line = _one_line(capsys)
    assert line.startswith(f"eer report: {tmp_path / 'runs'}: nothing to report"), line
    assert not out.exists()


def test_report_with_some_inputs_is_written_and_says_what_is_missing(one_run, tmp_path, capsys):
    out = tmp_path / "r2"
    argv = ["report", "-q", "--workers", "1", "--runs", str(one_run), "--out", str(out)]
    argv += ["--energy", str(tmp_path / "energy"), "--design", str(tmp_path / "design")]
    argv += ["--params", str(tmp_path / "p.json"), "--metrics", str(tmp_path / "m.csv")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    missing = [line for line in err.splitlines() if line.startswith("eer report: missing: ")]
    said = "\n".join(missing)
    for absent in ("energy_runs.csv", "energy_cycles.csv", "paper_tables.csv", "p.json", "m.csv"):
        assert absent in said, said
    assert str(one_run / "runs.csv") not in said  # the input that was there
    html = (out / "index.html").read_text("utf-8")
    assert "p.json does not exist" in html
    assert "every run was read" in html  # the run list was there, and its run was read


def test_report_without_a_run_list_does_not_claim_every_run_was_read(one_run, tmp_path, capsys):
    """Only the fit's params.json is there: the report is written, and it does not say
    that every run was read."""
    params = tmp_path / "params.json"
    params.write_text((REFERENCE_RUN.parents[1] / "tests" / "data" / "sample_fit.json").read_text())
    out = tmp_path / "r3"
    argv = ["report", "-q", "--workers", "1", "--runs", str(tmp_path / "none"), "--out", str(out)]
    argv += ["--energy", str(tmp_path / "e"), "--design", str(tmp_path / "d")]
    argv += ["--params", str(params), "--metrics", str(tmp_path / "m.csv")]
    assert main(argv) == 0
    assert "runs.csv does not exist" in capsys.readouterr().err
    html = (out / "index.html").read_text("utf-8")
    assert "every run was read" not in html
    assert "no run list" in html


# ---- a required signal without samples, in every format -------------------------------------


def _blank_lvm_columns(path, columns: list[int]) -> None:
    """Empty the given data columns (0 = X_Value) of an LVM file, as a logger writes a
    channel that recorded nothing."""
    raw = path.read_bytes().decode("cp1252").split("\r\n")
    start = next(i for i, line in enumerate(raw) if line.startswith("X_Value\t")) + 1
    for i in range(start, len(raw)):
        if raw[i]:
            fields = raw[i].split("\t")
            for c in columns:
                fields[c] = ""
            raw[i] = "\t".join(fields)
    path.write_bytes("\r\n".join(raw).encode("cp1252"))


def test_an_lvm_whose_pressure_columns_are_empty_is_refused_by_name(tmp_path):
    run = read_run(REFERENCE_RUN)
    folder = tmp_path / "lvm"
    folder.mkdir()
    log = write_lvm(folder / f"{run.run_id}.lvm", run)
    doc = profile_doc("lvm", run)
    doc["meta"]["ambient_pressure_pa"] = run.meta.ambient_pressure_pa
    doc["meta"]["notes"] = ""
    write_profile(folder / "bench.yaml", {k: v for k, v in doc.items() if v is not None})
    # the untouched log ingests: the refusal below is the empty columns'
    _, ok = ingest([folder], tmp_path / "ok", workers=1, quiet=True)
    assert [r.error for r in ok] == [None]
    _blank_lvm_columns(log, [1, 2, 3, 4])  # the four pressure channels
    _, results = ingest([folder], tmp_path / "runs", workers=1, quiet=True)
    (res,) = results
    assert res.error is not None and res.error.startswith(str(log)), res.error
    assert "p_a, p_b, p_t, p_s have no valid sample" in res.error, res.error
    assert not (tmp_path / "runs" / f"{run.run_id}.parquet").exists()


def test_a_csv_export_with_an_empty_valve_column_is_refused_by_name(tmp_path):
    src = REFERENCE_RUN.parent / "csv"
    csv = next(src.glob("*.csv"))
    lines = csv.read_text("utf-8").splitlines()
    header = lines[0].split(",")
    k = header.index("val2")
    rows = [line.split(",") for line in lines[1:]]
    for r in rows:
        r[k] = ""
    out = tmp_path / csv.name
    out.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n", "utf-8")
    (tmp_path / f"{csv.stem}.json").write_text((src / f"{csv.stem}.json").read_text("utf-8"))
    _, results = ingest([out], tmp_path / "runs", workers=1, quiet=True)
    (res,) = results
    assert res.error is not None and "val2 have no valid sample" in res.error, res.error


@pytest.mark.parametrize("column", REQUIRED_SENSORS)
def test_assembly_refuses_a_required_sensor_that_is_all_nan(column):
    """The check every reader shares (``pipeline.ingest.run.assemble``): an optional
    channel may be all NaN, a required one not."""
    run = read_run(REFERENCE_RUN)
    d = run.data.iloc[:200]
    t_ns = np.rint(d["t"].to_numpy() * 1e9).astype(np.int64)
    values = {c: d[c].to_numpy() for c in ("p_a", "p_b", "p_t", "p_s", "x", "force")}
    values["force"] = np.full(len(d), np.nan)  # optional: accepted
    channels = {
        "pressure": (t_ns, {c: values[c] for c in ("p_a", "p_b", "p_t", "p_s")}),
        "displacement": (t_ns, {"x": values["x"]}),
        "force": (t_ns, {"force": values["force"]}),
    }
    valves = (t_ns[:1], d[["val1", "val2", "val3"]].to_numpy()[:1])
    assert assemble(run.meta, t_ns, channels, valves, "ok").n_samples == len(d)
    group = "displacement" if column == "x" else "pressure"
    channels[group][1][column] = np.full(len(d), np.nan)
    with pytest.raises(AssemblyError, match=rf"required signal\(s\) {column} have no valid"):
        assemble(run.meta, t_ns, channels, valves, "bad")


def test_the_required_sensors_are_the_bench_contracts():
    """p_a, p_b, p_t, p_s and x (docs/contracts.md); force and flows are optional."""
    assert REQUIRED_SENSORS == ("p_a", "p_b", "p_t", "p_s", "x")
