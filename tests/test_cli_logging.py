"""Library messages go through ``logging``; the ``eer`` CLI shows them on stderr.

An API user routes or silences them with the ``logging`` module (here: pytest's
``caplog``); ``eer``'s ``main`` installs one stderr handler that prints each message
as the plain line the commands printed before, INFO and up, WARNING and up with
``--quiet``, and never twice however often ``main`` runs in one process.
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from pipeline.cli import main, setup_logging
from pipeline.workflow import steps as rs
from pipeline.workflow.run import run_pipeline


@pytest.fixture
def no_fit_possible(tmp_path) -> rs.Layout:
    """A layout whose fit fails at once: an ingest output without a single run."""
    lay = rs.Layout(raw=tmp_path / "raw", root=tmp_path, config=None)
    lay.runs.mkdir(parents=True)
    lay.runs_csv.write_text("run_id,source,status,error\n", "utf-8")
    return lay


def test_run_pipeline_logs_its_step_log_and_failures(no_fit_possible, caplog, capsys):
    lay = no_fit_possible
    with caplog.at_level(logging.INFO, logger="pipeline"):
        status, done, _ = run_pipeline(lay, ["fit"])
    assert status == 1 and done == {"fit": "failed"}
    records = [(r.name, r.levelno, r.getMessage()) for r in caplog.records]
    started = [m for n, lv, m in records if n == "pipeline.workflow.run" and lv == logging.INFO]
    assert started[0].startswith("eer run: [1/1] eer fit --runs ")
    assert started[-1].startswith("eer run: fit failed in ")
    errors = [m for n, lv, m in records if lv == logging.ERROR]
    assert any(m.startswith("eer fit: ") and str(lay.runs) in m for m in errors), errors


def test_eer_main_prints_the_messages_once_each(no_fit_possible, capsys):
    lay = no_fit_possible
    argv = ["run", "--steps", "fit", "--out", str(lay.root)]
    assert main(argv) == 1
    first = capsys.readouterr().err.splitlines()
    assert main(argv) == 1  # a second main() in this process: still one handler
    second = capsys.readouterr().err.splitlines()
    for err in (first, second):
        assert sum(ln.startswith("eer run: [1/1] eer fit --runs ") for ln in err) == 1, err
        assert sum(ln.startswith("eer fit: ") for ln in err) == 1, err
    handlers = logging.getLogger("pipeline").handlers
    assert [type(h).__name__ for h in handlers].count("_StderrHandler") == 1


def test_quiet_keeps_warnings_and_errors_only(no_fit_possible, capsys):
    lay = no_fit_possible
    assert main(["run", "--quiet", "--steps", "fit", "--out", str(lay.root)]) == 1
    err = capsys.readouterr().err
    assert "eer run: [1/1]" not in err  # the step log is INFO
    assert "eer fit: " in err  # the failure is not
    setup_logging(quiet=False)
    logging.getLogger("pipeline.test").info("shown again")
    assert capsys.readouterr().err == "shown again\n"


def test_design_campaign_warns_through_logging(tmp_path, caplog):
    """``eer design``'s campaign reader names missing fit runs as a logged warning."""
    import shutil

    from pipeline.design.campaign import fit_campaign

    raw = Path(__file__).resolve().parents[1] / "raw_data"
    runs = tmp_path / "runs"
    runs.mkdir()
    from pipeline.ingest.batch import ingest

    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(raw / "ps6_pb1.0_vt2.mcap", src / "ps6_pb1.0_vt2.mcap")
    ingest([str(src)], runs, workers=1, quiet=True)
    record = {"runs": {"fit": ["ps6_pb1.0_vt2", "ps9_gone"]}}
    with caplog.at_level(logging.WARNING, logger="pipeline"):
        campaign = fit_campaign(record, runs, "params.json")
    assert len(campaign.metas) == 1
    (rec,) = [r for r in caplog.records if r.name == "pipeline.design.campaign"]
    assert rec.levelno == logging.WARNING
    assert rec.getMessage() == (
        f"eer design: {runs}: 1 fit run(s) missing (ps9_gone): ranges from the others"
    )
