"""The DVC pipeline in a fresh clone: full run, no-op rerun, a fit parameter re-runs
fit/validate/report only, ``dvc exp run -S fit.<param>=...``.

The clone keeps two runs of the sample campaign and fast fit settings (the fit's
quality is the calibration tests' business), so the module stays near a minute or
two on two cores. ``eer`` comes from this checkout's virtual environment.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import FAST_FIT

from pipeline.workflow import steps as rs

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DVC = str(BIN / "dvc")
KEEP = ("ps6_pb1.0_vt2", "ps7_pb1.5_vt4")
STAGES = ("ingest", "energy", "identify", "fit", "validate", "report", "summary")
TIMEOUT = 900  # a hang guard [s], not a speed target


def test_dvc_yaml_runs_the_same_command_lines_as_eer_run():
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text("utf-8"))["stages"]
    assert tuple(stages) == STAGES
    lay = rs.Layout()
    for step in STAGES:
        assert stages[step]["cmd"] == "eer " + shlex.join(rs.step_argv(step, lay)), step
        outs = [o if isinstance(o, str) else next(iter(o)) for o in stages[step].get("outs", [])]
        metrics = [next(iter(m)) for m in stages[step].get("metrics", [])]
        assert sorted(outs + metrics) == sorted(map(str, rs.step_outputs(step, lay))), step
        deps = set(stages[step]["deps"])
        assert "pipeline" in deps
        assert {str(p) for p in rs.step_inputs(step, lay)} <= deps | {str(lay.runs_csv)}
        assert stages[step].get("params", []) == (
            [rs.PARAM_SECTIONS[step]] if step in rs.PARAM_SECTIONS else []
        )
    assert stages["summary"]["metrics"] == [{"data/metrics.json": {"cache": False}}]


def test_dvc_yaml_is_the_rendering_of_the_step_table():
    """The committed dvc.yaml is what ``python -m pipeline.workflow.dvc`` writes, so a
    step's command line, inputs, outputs or parameters change in the table only."""
    from pipeline.workflow.dvc import render

    committed = (ROOT / "dvc.yaml").read_text("utf-8")
    assert committed == render(), "dvc.yaml is stale: python -m pipeline.workflow.dvc > dvc.yaml"


def test_rendering_follows_the_table():
    """A rendering of another layout names that layout's paths (the renderer reads the
    table, it does not restate it)."""
    from pipeline.workflow.dvc import render

    lay = rs.Layout(raw=Path("logs"), root=Path("out"), config=None)
    stages = yaml.safe_load(render(lay))["stages"]
    assert stages["ingest"]["cmd"] == "eer ingest logs --out out/data/runs"
    assert "--config" not in stages["fit"]["cmd"]
    assert stages["summary"]["metrics"] == [{"out/data/metrics.json": {"cache": False}}]
    assert stages["summary"]["outs"] == ["out/data/runs.csv"]
    assert "params" not in stages["report"] and stages["validate"]["params"] == ["validate"]


def test_dvc_analytics_off_in_repo_config():
    text = (ROOT / ".dvc" / "config").read_text("utf-8")
    assert "analytics = false" in text


def _env() -> dict:
    env = {
        **os.environ,
        "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
        "GIT_AUTHOR_NAME": "test",
        "GIT_AUTHOR_EMAIL": "test@example.org",
        "GIT_COMMITTER_NAME": "test",
        "GIT_COMMITTER_EMAIL": "test@example.org",
        "DVC_NO_ANALYTICS": "1",
    }
    env.pop("EER_SCHEDULER", None)
    return env


def sh(cwd: Path, *cmd: str) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0, f"{' '.join(cmd)}:\n{res.stdout}\n{res.stderr}"
    return res


def ran(output: str) -> set[str]:
    return {s for s in STAGES if f"Running stage '{s}'" in output}


def skipped(output: str) -> set[str]:
    return {s for s in STAGES if f"Stage '{s}' didn't change, skipping" in output}


def max_nfev(entry: dict) -> int:
    """``fit.local.max_nfev`` of params.yaml in one revision of ``dvc exp show --json``."""
    return entry["data"]["params"]["params.yaml"]["data"]["fit"]["local"]["max_nfev"]


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    repo = tmp_path_factory.mktemp("dvc") / "repo"
    sh(ROOT, "git", "clone", "--quiet", str(ROOT), str(repo))
    raw = repo / "raw_data"
    for f in raw.rglob("*"):
        if f.is_file() and f.suffix != ".md" and f.stem not in KEEP:
            f.unlink()
    params = yaml.safe_load((repo / "params.yaml").read_text("utf-8"))
    params["fit"] = FAST_FIT
    params["validate"] = {**params.get("validate", {}), "workers": 1}
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False), "utf-8")
    sh(repo, "git", "commit", "--quiet", "-am", "small campaign, fast fit")
    first = sh(repo, DVC, "repro")
    second = sh(repo, DVC, "repro")
    return repo, first.stdout + first.stderr, second.stdout + second.stderr


def test_fresh_clone_repro_runs_everything(clone):
    repo, first, _ = clone
    assert ran(first) == set(STAGES)
    for out in (
        "data/runs/runs.csv",
        "data/fit/params.json",
        "data/validate/metrics.csv",
        "reports/index.html",
        "reports/report.pdf",
        "data/metrics.json",
    ):
        assert (repo / out).exists(), out
    metrics = json.loads(sh(repo, DVC, "metrics", "show", "--json").stdout)
    flat = json.dumps(metrics)
    assert "efficiency" in flat and "nrmse" in flat and "redchi" in flat
    assert (repo / "dvc.lock").exists()


def test_second_repro_does_nothing(clone):
    repo, _, second = clone
    assert ran(second) == set()
    assert "Data and pipelines are up to date" in second
    assert "Data and pipelines are up to date" in sh(repo, DVC, "status").stdout


def test_fit_parameter_reruns_fit_validate_report_only(clone):
    repo, _, _ = clone
    params_file = repo / "params.yaml"
    original = params_file.read_text("utf-8")
    params = yaml.safe_load(original)
    params["fit"]["local"]["max_nfev"] = 31
    params_file.write_text(yaml.safe_dump(params, sort_keys=False), "utf-8")
    status = sh(repo, DVC, "status", "--json").stdout
    assert set(json.loads(status)) == {"fit"}  # the only stage whose own deps changed
    params_file.write_text(original, "utf-8")

    # dvc exp run -S changes params.yaml and reproduces what depends on it
    exp = sh(repo, DVC, "exp", "run", "-S", "fit.local.max_nfev=32")
    out = exp.stdout + exp.stderr
    assert ran(out) == {"fit", "validate", "report", "summary"}
    assert skipped(out) == {"ingest", "energy", "identify"}
    # dvc exp show --json: the workspace, then the commit with its experiments beneath it
    workspace, commit = json.loads(sh(repo, DVC, "exp", "show", "--json").stdout)[:2]
    (exp,) = [rev for e in commit["experiments"] for rev in e["revs"]]
    assert workspace["rev"] == "workspace"
    assert max_nfev(workspace) == max_nfev(exp) == 32
    assert max_nfev(commit) == FAST_FIT["local"]["max_nfev"] == 30
    # and the fit ran with it
    config = json.loads((repo / "data/fit/params.json").read_text("utf-8"))["config"]
    assert config["local"]["max_nfev"] == 32
