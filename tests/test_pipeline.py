"""``eer run`` end to end on a small real campaign with broken files in it.

The run is interrupted twice on its way (SIGINT during the fit, SIGKILL of the whole
process group during the report), then completed; the outputs of the completed run
are what the other tests check: every output written, the broken files listed with
their reason everywhere (closing summary, runs.csv, metrics.json, report), exit
status 1, and a second ``eer run`` that finds every step up to date.

Fast fit settings (one free parameter, loose tolerances) keep the module at about a
minute on two cores; the fit's own quality is tested in the calibration tests.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import FAST_FIT

from pipeline.workflow import steps as rs
from pipeline.workflow.summary import STATUS_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
#: Real runs of the sample campaign used here (two tank volumes, two supply pressures).
GOOD = ("ps6_pb1.0_vt2", "ps7_pb1.5_vt4")
#: Broken inputs the batch must survive.
BROKEN = ("broken_trunc", "not_mcap")
#: The fit settings of these tests: fast, deterministic.
FAST_PARAMS = {
    "fit": FAST_FIT,
    "validate": {"modes": ["replay", "predict"], "workers": 2},
}
#: Longest any single eer run may take here [s] (a hang guard, not a speed target).
TIMEOUT = 600


def make_campaign(folder: Path, good=GOOD) -> Path:
    """A campaign folder: real runs, a truncated MCAP and a file that is not MCAP."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in good:
        shutil.copy(RAW / f"{name}.mcap", folder / f"{name}.mcap")
    data = (RAW / f"{good[0]}.mcap").read_bytes()
    (folder / "broken_trunc.mcap").write_bytes(data[: len(data) // 3])
    (folder / "not_mcap.mcap").write_bytes(b"this is a text file, not a bench log\n" * 10)
    return folder


def write_params(path: Path, params=FAST_PARAMS) -> Path:
    path.write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
    return path


def eer_run_cmd(work: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "pipeline",
        "run",
        str(work / "raw"),
        "--out",
        str(work / "out"),
        "--config",
        str(work / "params.yaml"),
        *extra,
    ]


def start(cmd: list[str], cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("EER_SCHEDULER", None)
    return subprocess.Popen(
        cmd,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )


def wait_for_step(proc: subprocess.Popen, marker: str, log: list[str]) -> None:
    """Read stderr until a line contains ``marker`` (the step has started)."""
    deadline = time.monotonic() + TIMEOUT
    for line in proc.stderr:
        log.append(line)
        if marker in line:
            return
        if time.monotonic() > deadline:
            break
    proc.kill()
    raise AssertionError(f"{marker!r} never appeared:\n{''.join(log)}")


def child_pids(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def temporaries(out: Path) -> list[Path]:
    return [p for p in out.rglob("*.tmp")]


def assert_no_partial_outputs(out: Path) -> None:
    """Every file under its final name is complete and readable."""
    for f in out.rglob("*.parquet"):
        pq.read_table(f)
    for f in out.rglob("*.csv"):
        if f.stat().st_size:
            pd.read_csv(f)
    for f in out.rglob("*.json"):
        json.loads(f.read_text("utf-8"))
    pdf = out / "reports" / "report.pdf"
    if pdf.exists():
        from pypdf import PdfReader

        assert len(PdfReader(pdf).pages) > 0
    html = out / "reports" / "index.html"
    if html.exists():
        assert html.read_text("utf-8").rstrip().endswith("</html>")


@pytest.fixture(scope="module")
def interrupted_then_done(tmp_path_factory):
    """Run eer run three times: SIGINT in the fit, SIGKILL in the report, then to the end."""
    work = tmp_path_factory.mktemp("eer_run")
    make_campaign(work / "raw")
    write_params(work / "params.yaml")
    out = work / "out"
    lay = rs.Layout(raw=work / "raw", root=out, config=work / "params.yaml")
    record: dict = {"work": work, "out": out, "lay": lay}

    # 1) Ctrl-C (SIGINT to the process group) while the fit runs
    log: list[str] = []
    p = start(eer_run_cmd(work), work)
    wait_for_step(p, "[4/6] eer fit", log)
    # inside the fit's local stage (its first evaluation logged; about 5 s of the fit
    # are still to come here), not a fixed time: on a fast machine the fit may be over
    # in 2 s
    wait_for_step(p, "local evaluation 1:", log)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=TIMEOUT)
    record["sigint"] = {
        "rc": p.returncode,
        "stderr": "".join(log) + err,
        "tmp": temporaries(out),
        "params_exists": lay.params.exists(),
        "stamps": sorted(f.stem for f in lay.state.glob("*.json")),
    }
    assert_no_partial_outputs(out)

    # 2) SIGTERM to eer run alone (``kill PID``) while the validation's pool works
    log = []
    p = start(eer_run_cmd(work), work)
    wait_for_step(p, "[5/6] eer validate", log)
    # wait (polling, not a fixed sleep: a quiet machine is fast) for the pool's workers
    deadline = time.monotonic() + TIMEOUT
    children = child_pids(p.pid)
    while len(children) < 2 and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.02)
        children = child_pids(p.pid)
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=TIMEOUT)
    record["sigterm"] = {
        "rc": p.returncode,
        "stderr": "".join(log) + err,
        "children": children,
        "tmp": temporaries(out),
        "stamps": sorted(f.stem for f in lay.state.glob("*.json")),
    }
    time.sleep(1.0)
    record["sigterm"]["orphans"] = [c for c in children if alive(c)]
    assert_no_partial_outputs(out)

    # 3) SIGKILL of the whole process group while the report is being written
    log = []
    p = start(eer_run_cmd(work), work)
    wait_for_step(p, "[6/6] eer report", log)
    time.sleep(2.0)
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=TIMEOUT)
    record["sigkill"] = {
        "rc": p.returncode,
        "stderr": "".join(log),
        "stamps": sorted(f.stem for f in lay.state.glob("*.json")),
    }
    assert_no_partial_outputs(out)

    # 4) the rerun finishes what was not finished
    p = start(eer_run_cmd(work), work)
    stdout, stderr = p.communicate(timeout=TIMEOUT)
    record["final"] = {"rc": p.returncode, "stdout": stdout, "stderr": stderr}
    return record


def test_sigint_stops_cleanly_and_keeps_finished_steps(interrupted_then_done):
    r = interrupted_then_done["sigint"]
    assert r["rc"] == 130, r["stderr"]
    assert "interrupted" in r["stderr"]
    assert r["tmp"] == []  # Ctrl-C unwinds: no temporary file left behind
    assert not r["params_exists"]  # the fit was not finished: no params.json
    assert r["stamps"] == ["energy", "identify", "ingest"]


def test_sigterm_stops_the_worker_pool_and_cleans_up(interrupted_then_done):
    r = interrupted_then_done["sigterm"]
    assert r["rc"] == 143, r["stderr"]
    assert "terminated" in r["stderr"]
    assert "[4/6] eer fit" in r["stderr"] and "fit ran" in r["stderr"]  # redone after SIGINT
    assert len(r["children"]) == 2  # validate.workers: 2
    assert r["orphans"] == []  # the pool's workers are stopped, not left running
    assert r["tmp"] == []
    assert r["stamps"] == ["energy", "fit", "identify", "ingest"]


def test_sigkill_leaves_no_stamp_for_the_unfinished_step(interrupted_then_done):
    r = interrupted_then_done["sigkill"]
    assert r["rc"] == -signal.SIGKILL
    assert "[1/6] ingest: up to date" in r["stderr"]
    assert "[2/6] energy: up to date" in r["stderr"]
    assert r["stamps"] == ["energy", "fit", "identify", "ingest", "validate"]


def test_rerun_redoes_only_the_unfinished_step(interrupted_then_done):
    f = interrupted_then_done["final"]
    for step in ("ingest", "energy", "fit", "validate"):
        assert f"{step}: up to date" in f["stderr"]
    assert "eer report --runs" in f["stderr"]  # the report is redone
    out = interrupted_then_done["out"]
    assert temporaries(out) == []  # what the SIGKILL left was cleaned up
    assert_no_partial_outputs(out)


def test_all_outputs_written_and_exit_status_says_something_failed(interrupted_then_done):
    f, lay = interrupted_then_done["final"], interrupted_then_done["lay"]
    assert f["rc"] == 1, f["stderr"]
    for step in rs.STEPS:
        for path in rs.step_outputs(step, lay):
            assert path.exists(), f"{step}: {path} missing"
    for run_id in GOOD:
        assert (lay.runs / f"{run_id}.parquet").exists()
    for run_id in BROKEN:
        assert not (lay.runs / f"{run_id}.parquet").exists()


def test_failed_runs_listed_with_reason_everywhere(interrupted_then_done):
    f, lay = interrupted_then_done["final"], interrupted_then_done["lay"]
    summary = f["stdout"]
    assert "2 read, 2 failed, 2 fitted" in summary
    assert "broken_trunc.mcap (ingest): truncated MCAP" in summary
    assert "not_mcap.mcap (ingest):" in summary

    status = pd.read_csv(lay.status_csv, dtype=str, keep_default_na=False)
    assert list(status.columns) == list(STATUS_COLUMNS)
    by_id = status.set_index("run_id")
    for run_id in BROKEN:
        assert by_id.loc[run_id, "status"] == "failed"
        assert by_id.loc[run_id, "failed_step"] == "ingest"
        assert by_id.loc[run_id, "error"]
    for run_id in GOOD:
        assert by_id.loc[run_id, "status"] == "ok"
        assert by_id.loc[run_id, "fit"] == "fit"
        assert by_id.loc[run_id, "validate"] == "ok"

    ingest_csv = pd.read_csv(lay.runs_csv, dtype={"run_id": str}).set_index("run_id")
    assert "truncated" in ingest_csv.loc["broken_trunc", "error"]

    metrics = json.loads(lay.metrics_json.read_text("utf-8"))
    failed = {(x["run_id"], x["step"]): x["reason"] for x in metrics["failed"]}
    assert set(failed) == {(r, "ingest") for r in BROKEN}
    assert "truncated MCAP" in failed[("broken_trunc", "ingest")]
    assert metrics["runs"] == {
        "inputs": 4,
        "read": 2,
        "failed": 2,
        "fitted": 2,
        "holdout": 0,
        "validated": 2,
    }
    assert metrics["ok"] is False
    # headline numbers are plain numbers, within their physical range
    assert 0 < metrics["efficiency"]["min"] <= metrics["efficiency"]["max"] < 1
    assert metrics["fit"]["success"] is True
    # metrics.json's NRMSE per mode is the mean over the runs of metrics.csv's rows
    # (both from the same CSV numbers: rel 1e-12 is float round-off of a 2-run mean)
    table = pd.read_csv(lay.metrics_csv)
    for mode in ("replay", "predict"):
        rows = table[(table["mode"] == mode) & (table["status"] == "ok")]
        assert sorted(rows["run_id"]) == sorted(GOOD), mode
        for s in ("x", "p_a", "p_b", "p_t"):
            assert metrics["nrmse"][mode][s] == pytest.approx(
                rows[f"nrmse_{s}"].mean(), rel=1e-12
            ), (mode, s)
        assert metrics["nrmse"][mode]["fit_n_runs"] == len(GOOD)


def _text_lines(pdf: Path) -> list[str]:
    from pypdf import PdfReader

    pages = [page.extract_text() for page in PdfReader(pdf).pages]
    return [" ".join(line.split()) for page in pages for line in page.splitlines()]


def _pct(value: float) -> str:
    """A metrics.csv NRMSE (a ratio) as the report prints it: percent, two decimals."""
    return f"{100.0 * value:.2f}"


def test_report_of_the_run_shows_its_runs_metrics_and_failed_files(interrupted_then_done):
    """The report of this real ``eer run`` (test_report.py tests hand-made inputs): every
    good run has one section whose replay NRMSE is metrics.csv's, the summary's table is
    the mean over the runs, and each broken file is listed with its ingest error, in
    both index.html and report.pdf."""
    import html as html_lib

    from pipeline.report.campaign import anchor

    lay = interrupted_then_done["lay"]
    html = (lay.reports / "index.html").read_text("utf-8")
    lines = _text_lines(lay.reports / "report.pdf")
    text = "\n".join(lines)
    metrics = pd.read_csv(lay.metrics_csv)
    signals = ("x", "p_a", "p_b", "p_t")
    for run_id in GOOD:
        assert html.count(f'id="{anchor(run_id)}"') == 1, run_id
        section = html.split(f'id="{anchor(run_id)}"', 1)[1].split("</details>", 1)[0]
        replay = metrics[(metrics["run_id"] == run_id) & (metrics["mode"] == "replay")]
        headline = "replay NRMSE " + ", ".join(
            f"{s} {_pct(replay[f'nrmse_{s}'].iloc[0])} %" for s in signals
        )
        assert headline in section, (run_id, headline)
        assert headline in text, (run_id, headline)  # the PDF prints it under the heading
        assert run_id in lines  # the run's heading is a line of its own
    # the summary table: "replay fit 2 mean x p_a p_b p_t ..." over the two fitted runs
    for mode in ("replay", "predict"):
        rows = metrics[metrics["mode"] == mode]
        means = " ".join(_pct(rows[f"nrmse_{s}"].mean()) for s in signals)
        assert any(line.startswith(f"{mode} fit {len(GOOD)} mean {means} ") for line in lines), (
            mode,
            means,
        )
    runs_csv = pd.read_csv(lay.runs_csv, dtype={"run_id": str}).set_index("run_id")
    flat = " ".join(text.split())
    for run_id in BROKEN:
        error = str(runs_csv.loc[run_id, "error"])
        assert html_lib.escape(error, quote=False) in html, (run_id, error)
        assert run_id in flat and "truncated MCAP" in flat


def test_second_run_finds_everything_up_to_date(interrupted_then_done):
    work, lay = interrupted_then_done["work"], interrupted_then_done["lay"]
    before = {s: rs.hash_paths(rs.step_outputs(s, lay)) for s in rs.STEPS}
    p = start(eer_run_cmd(work, "--quiet"), work)
    stdout, stderr = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 1  # the broken files are still broken
    assert stdout == ""  # --quiet: no summary, no progress
    assert "━" not in stderr and "up to date" not in stderr  # no progress, no step log
    said = [ln for ln in stderr.splitlines() if ln.startswith("eer run: ")]
    for run_id in BROKEN:  # ...but every failure is still said, with its reason
        assert sum(f"{run_id}.mcap (ingest): " in ln for ln in said) == 1
    after = {s: rs.hash_paths(rs.step_outputs(s, lay)) for s in rs.STEPS}
    assert before == after
    for step in ("ingest", "energy", "fit", "validate", "report"):
        assert rs.up_to_date(step, lay, rs.fingerprint(step, lay, rs.code_hash()))


def test_changed_input_invalidates_its_step_and_the_ones_after(tmp_path, interrupted_then_done):
    lay = interrupted_then_done["lay"]
    code = rs.code_hash()
    params = yaml.safe_load(lay.config.read_text("utf-8"))
    params["validate"]["modes"] = ["replay"]
    cfg = write_params(tmp_path / "params.yaml", params)
    changed = rs.Layout(raw=lay.raw, root=lay.root, config=cfg)
    assert rs.up_to_date("fit", changed, rs.fingerprint("fit", changed, code))
    assert not rs.up_to_date("validate", changed, rs.fingerprint("validate", changed, code))
    assert not rs.up_to_date("ingest", lay, rs.fingerprint("ingest", lay, "other code"))


def test_step_argv_refuses_unknown_step():
    with pytest.raises(ValueError, match="unknown step"):
        rs.step_argv("train", rs.Layout())


def test_summary_lists_failures_of_every_step(tmp_path):
    """Failures recorded by the ingest, energy, fit and validation outputs all reach
    metrics.json and the status table, once each, with their reasons."""
    from pipeline.workflow.summary import collect, write_outputs

    lay = rs.Layout(raw=tmp_path / "raw", root=tmp_path, config=None)
    lay.runs.mkdir(parents=True)
    pd.DataFrame(
        {
            "run_id": ["a", "b", "c", "bad"],
            "source": ["raw/a.mcap", "raw/b.mcap", "raw/c.mcap", "raw/bad.mcap"],
            "status": ["ok", "ok", "ok", "failed"],
            "error": ["", "", "", "raw/bad.mcap: not an MCAP file"],
        }
    ).to_csv(lay.runs_csv, index=False)
    lay.energy.mkdir(parents=True)
    pd.DataFrame(
        {
            "run_id": ["a", "b", "c", "bad"],
            "recovery": [True, True, False, True],
            "efficiency": [0.3, 0.4, 0.0, float("nan")],
            "status": ["ok", "ok", "ok", "failed"],
            "message": ["", "", "", "failed to ingest"],
        }
    ).to_csv(lay.energy / "energy_runs.csv", index=False)
    lay.params.parent.mkdir(parents=True)
    lay.params.write_text(
        json.dumps(
            {
                "fit": {"success": True, "chisqr": 10.0, "redchi": 1.1, "nfev": 12, "nvarys": 2},
                "runs": {"fit": ["a"], "holdout": ["c"]},
                "failed_runs": [{"run_id": "b", "reason": "b: model stalled"}],
            }
        ),
        "utf-8",
    )
    lay.validate.mkdir(parents=True)
    pd.DataFrame(
        {
            "run_id": ["a", "a", "c", "c"],
            "mode": ["replay", "predict"] * 2,
            "split": ["fit", "fit", "holdout", "holdout"],
            "nrmse_x": [0.01, 0.02, 0.03, float("nan")],
            "nrmse_p_a": [0.01, 0.02, 0.03, float("nan")],
            "nrmse_p_b": [0.01, 0.02, 0.03, float("nan")],
            "nrmse_p_t": [0.01, 0.02, 0.03, float("nan")],
            "status": ["ok", "ok", "ok", "failed"],
            "error": ["", "", "", "c: solver stalled at t=1.2 s"],
        }
    ).to_csv(lay.metrics_csv, index=False)

    out = collect(lay)
    write_outputs(lay, out)
    doc = json.loads(lay.metrics_json.read_text("utf-8"))
    failed = {(f["run_id"], f["step"]): f["reason"] for f in doc["failed"]}
    assert failed == {
        ("bad", "ingest"): "raw/bad.mcap: not an MCAP file",  # listed once, not again by energy
        ("b", "fit"): "b: model stalled",
        ("c", "validate (predict)"): "c: solver stalled at t=1.2 s",
    }
    assert doc["runs"] == {
        "inputs": 4,
        "read": 3,
        "failed": 3,
        "fitted": 1,
        "holdout": 1,
        "validated": 2,
    }
    assert doc["efficiency"] == {"n_runs": 2, "min": 0.3, "max": 0.4, "mean": pytest.approx(0.35)}
    assert doc["nrmse"]["replay"]["x"] == pytest.approx(0.02)  # mean of a and c
    assert doc["nrmse"]["predict"]["x"] == pytest.approx(0.02)  # c's failed row left out
    status = pd.read_csv(lay.status_csv, dtype=str, keep_default_na=False).set_index("run_id")
    assert status.loc["a", "status"] == "ok"
    assert status.loc[["bad", "b", "c"], "failed_step"].tolist() == [
        "ingest",
        "fit",
        "validate (predict)",
    ]
    assert status.loc["c", "fit"] == "holdout"


def test_failed_step_leaves_no_stale_output_for_the_next(tmp_path):
    """A fit that fails now must not leave an earlier params.json to the validation."""
    from pipeline.workflow.run import run_pipeline

    lay = rs.Layout(raw=tmp_path / "raw", root=tmp_path, config=None)
    lay.runs.mkdir(parents=True)
    lay.runs_csv.write_text("run_id,source,status,error\n", "utf-8")  # no run to fit
    lay.params.parent.mkdir(parents=True)
    lay.params.write_text('{"parameters": {}}', "utf-8")  # left by an earlier run
    status, done, outcome = run_pipeline(lay, ["fit", "validate", "summary"], quiet=True)
    assert status == 1
    assert done == {"fit": "failed", "validate": "skipped", "summary": "ran"}
    assert not lay.params.exists()
    steps = {f["step"]: f["reason"] for f in outcome.metrics["failed"]}
    assert str(lay.runs) in steps["fit"]  # the fit's own message, naming the folder
    assert "params.json missing" in steps["validate"]
