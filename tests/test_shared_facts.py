"""One definition of each shared fact: the report needs no model or calibration
code, the neutral modules import none, and params.json is read into one typed record."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imported(module: str) -> list[str]:
    """The pipeline modules a fresh interpreter holds after ``import module``."""
    code = (
        f"import sys, {module}\n"
        "print('\\n'.join(sorted(m for m in sys.modules if m.startswith('pipeline'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    return out.stdout.split()


@pytest.mark.parametrize(
    "module",
    [
        "pipeline.report",
        "pipeline.report.sections",
        "pipeline.report.trust_section",
        "pipeline.report.next_section",
        "pipeline.report.run_page",
        "pipeline.schema",
        "pipeline.fit_record",
        "pipeline.formatting",
        "pipeline.campaign",
        "pipeline.friction_figure",
        "pipeline.ingest.store",
        "pipeline.ingest.reader",
    ],
)
def test_imports_nothing_from_the_model_or_the_calibration(module):
    mods = _imported(module)
    assert module in mods  # the probe did import it
    bad = [m for m in mods if m.startswith(("pipeline.calibrate", "pipeline.model"))]
    assert bad == [], f"{module} imports {bad}"


def test_the_old_import_places_still_give_the_same_objects():
    from pipeline import fit_record, schema
    from pipeline.calibrate import params_file
    from pipeline.ingest import run
    from pipeline.model import layout

    assert params_file.read_fit_record is fit_record.read_fit_record
    assert run.COLUMNS == schema.RUN_COLUMNS and layout.SIGNAL_NAMES == schema.RUN_COLUMNS[1:]
    assert set(schema.RUN_COLUMN_UNITS) == set(schema.RUN_COLUMNS)


def _doc(**extra) -> dict:
    doc = {
        "parameters": {
            "h_a": {"value": 42.0, "vary": True, "stderr": 4.2, "ci95": [35.0, 50.0]},
            "M": {"value": 30.0, "vary": False, "stderr": None},
        },
        "fit": {"status": "success", "success": True, "message": "ok"},
        "runs": {"fit": ["a", "b"], "holdout": ["c"], "failed": []},
        "failed_runs": [],
    }
    doc.update(extra)
    return doc


def test_fit_record_types_the_writer_shapes():
    from pipeline.fit_record import FailedRun, fit_record

    rec = fit_record(_doc(failed_runs=[{"run_id": "d", "reason": "d: model stalled"}]), "p.json")
    assert rec.status == "success" and rec.usable and not rec.stopped_at_nfev
    assert rec.runs_fit == ("a", "b") and rec.runs_holdout == ("c",)
    assert rec.failed_runs == (FailedRun("d", "d: model stalled"),)
    assert rec.free == ["h_a"]
    assert rec.parameters["h_a"].ci95 == (35.0, 50.0) and rec.parameters["M"].stderr is None
    # without the top-level list the runs.failed copy is read
    doc = _doc(runs={"fit": [], "holdout": [], "failed": [{"run_id": "e", "reason": "r"}]})
    del doc["failed_runs"]
    assert fit_record(doc).failed_runs == (FailedRun("e", "r"),)
    # a hand-made set without a fit record counts as a successful one
    assert fit_record({"parameters": {}}).status == "success"


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ({"failed_runs": ["a"]}, "failed_runs[0]"),
        ({"failed_runs": {"a": "why"}}, "failed_runs"),
        ({"runs": ["a", "b"]}, "'runs'"),
        ({"runs": {"fit": "a,b"}}, "runs.fit"),
        ({"parameters": {"h_a": {"value": 1.0, "ci95": [1.0]}}}, "h_a.ci95"),
        ({"parameters": {"h_a": {"value": "big"}}}, "h_a.value"),
    ],
)
def test_a_shape_the_writer_never_gives_is_an_error_naming_the_key(extra, key):
    from pipeline.fit_record import FitRecordError, fit_record

    with pytest.raises(FitRecordError, match=key.replace("[", r"\[").replace("]", r"\]")):
        fit_record(_doc(**extra), "p.json")


def test_read_fit_record_refuses_a_failed_fit_and_warns_on_a_stopped_one(tmp_path, caplog):
    from pipeline.errors import FitError
    from pipeline.fit_record import read_fit_record

    path = tmp_path / "params.json"
    path.write_text(json.dumps(_doc(fit={"status": "stopped-at-nfev-limit", "success": False})))
    with caplog.at_level("WARNING", logger="pipeline.fit_record"):
        assert read_fit_record(path).stopped_at_nfev
    assert [r.levelname for r in caplog.records] == ["WARNING"]
    assert "evaluation limit" in caplog.records[0].getMessage()
    path.write_text(json.dumps(_doc(fit={"status": "failed", "success": False})))
    with pytest.raises(FitError, match="not a successful fit"):
        read_fit_record(path)
    path.write_text("{not json")
    with pytest.raises(FitError, match="cannot read"):
        read_fit_record(path)


def test_run_meta_and_operating_point_give_the_same_si_values():
    """The SI views convert with the factors written out here independently."""
    from pipeline.ingest.meta import parse_meta
    from pipeline.model.operating import OperatingPoint

    meta, _ = parse_meta(
        {
            "run_id": "a",
            "supply_pressure_bar": "6.5",
            "critical_pressure_bar": "1.25",
            "tank_volume_l": "3",
            "load_mass_kg": "30",
            "ambient_pressure_pa": "100800",
            "ambient_temperature_k": "293",
            "recovery": "true",
            "date": "2024-05-01T10:00:00Z",
            "rig": "r",
            "notes": "",
        },
        {"bore_mm": "63", "rod_mm": "20", "stroke_mm": "200"},
    )
    op = OperatingPoint.from_meta(meta)
    for rec in (meta, op):
        assert rec.supply_gauge_pa == pytest.approx(650_000.0, rel=1e-15)
        assert rec.supply_abs_pa == pytest.approx(750_800.0, rel=1e-15)
        assert rec.critical_pa == pytest.approx(125_000.0, rel=1e-15)
        assert rec.setting_pa == pytest.approx(625_800.0, rel=1e-15)
        assert rec.tank_volume_m3 == pytest.approx(0.003, rel=1e-15)
        assert (rec.bore_m, rec.rod_m, rec.stroke_m) == pytest.approx((0.063, 0.020, 0.200))
    g = op.vector()
    assert g[0] == op.supply_abs_pa and g[1] == op.critical_pa and g[2] == op.tank_volume_m3


def test_one_formatting_rule():
    from pipeline.formatting import MISSING, finite_or_none, fmt_num

    assert fmt_num(0.12345, ".2f", 100.0) == "12.35"
    assert fmt_num(None) == MISSING and fmt_num(float("nan")) == MISSING
    assert fmt_num(float("nan"), missing="n/a", suffix=" %") == "n/a"
    assert fmt_num(0.5, ".1f", 100.0, suffix=" %") == "50.0 %"
    assert fmt_num("text") == "text" and fmt_num(True) == "True"
    assert finite_or_none("2.5") == 2.5 and finite_or_none(float("inf")) is None
    assert finite_or_none(None) is None and finite_or_none("x") is None


@pytest.mark.parametrize("module", ["holdout", "runs_io", "figures"])
def test_the_calibration_keeps_no_re_export_modules(module):
    """The split, the run loader and the friction figure have one home each
    (pipeline.campaign, pipeline.ingest.reader, pipeline.friction_figure)."""
    import importlib.util

    assert importlib.util.find_spec(f"pipeline.calibrate.{module}") is None


def test_library_defaults_are_the_project_layout():
    """The report's and the ingest's default folders are ``paths.DEFAULT``'s (one place)."""
    import inspect

    from pipeline.ingest.batch import ingest
    from pipeline.paths import DEFAULT
    from pipeline.report import build_report
    from pipeline.report.inputs import load_inputs

    layout = {"out_dir": DEFAULT.reports, "runs_dir": DEFAULT.runs,
              "energy_dir": DEFAULT.energy, "params_path": DEFAULT.params,
              "metrics_path": DEFAULT.metrics_csv}  # fmt: skip
    for fn, names in ((build_report, layout), (load_inputs, list(layout)[1:])):
        params = inspect.signature(fn).parameters
        for name in names:
            assert params[name].default == layout[name], (fn.__name__, name)
    assert inspect.signature(ingest).parameters["out_dir"].default == DEFAULT.runs
