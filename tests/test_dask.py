"""``eer run --scheduler``: the per-run work on a Dask cluster gives the local results.

A ``LocalCluster`` of two single-threaded worker processes stands in for a real
cluster (same protocol: tasks are pickled and run in other processes). Ingest and
validation of three real runs plus a broken file go through ``eer run``'s own code
path (``run_pipeline`` with ``scheduler=``); the outputs must equal the local,
serial run's byte for byte (the model is deterministic, so no tolerance is needed).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import distributed  # a hard dependency (pyproject.toml): a missing one fails, never skips
import pytest
import yaml
from conftest import one_parameter_fit

from pipeline.model import ParameterSet
from pipeline.workflow import steps as rs
from pipeline.workflow.run import run_pipeline

RAW = Path(__file__).resolve().parents[1] / "raw_data"
RUNS = ("ps5_pb0.5_vt3", "ps6_pb1.0_vt4", "ps7_pb1.5_vt2")
STEPS = ["ingest", "validate", "summary"]
SIG = ("x", "p_a", "p_b", "p_t")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    work = tmp_path_factory.mktemp("dask")
    raw = work / "raw"
    raw.mkdir()
    for name in RUNS:
        shutil.copy(RAW / f"{name}.mcap", raw / f"{name}.mcap")
    (raw / "empty.mcap").write_bytes(b"")
    config = work / "params.yaml"
    config.write_text(yaml.safe_dump({"validate": {"modes": ["replay", "predict"]}}), "utf-8")
    return work


def _layout(work: Path, name: str) -> rs.Layout:
    lay = rs.Layout(raw=work / "raw", root=work / name, config=work / "params.yaml")
    lay.params.parent.mkdir(parents=True, exist_ok=True)
    ParameterSet.named().save(lay.params)  # the paper's Table 1: no fit needed here
    return lay


@pytest.fixture(scope="module")
def both(campaign, cluster):
    local = _layout(campaign, "local")
    remote = _layout(campaign, "dask")
    st_local = run_pipeline(local, STEPS, workers=1, quiet=True)
    st_dask = run_pipeline(remote, STEPS, scheduler=cluster.scheduler_address, quiet=True)
    return local, remote, st_local, st_dask, cluster


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and ".eer-run" not in p.parts
    }


def test_work_went_to_the_cluster(both):
    *_, cluster = both
    prefixes = set(cluster.scheduler.task_prefixes)
    assert "ingest_file" in prefixes
    assert "validate_run" in prefixes


def test_dask_run_gives_the_local_outputs_byte_for_byte(both):
    local, remote, st_local, st_dask, _ = both
    assert st_local[0] == st_dask[0] == 1  # the empty file failed in both
    a = _files(local.data)
    b = _files(remote.data)
    assert sorted(a) == sorted(b)
    for name in RUNS:
        assert f"runs/{name}.parquet" in a
    assert "runs/empty.parquet" not in a
    differ = [k for k in a if a[k] != b[k] and k != "runs/runs.csv"]
    assert differ == []
    # runs.csv names each source by its path, which is the same folder for both
    assert a["runs/runs.csv"] == b["runs/runs.csv"]


def test_failed_file_reported_the_same_way(both):
    local, remote, *_ = both
    for lay in (local, remote):
        text = lay.status_csv.read_text("utf-8")
        assert "empty," in text and "failed,ingest" in text


def test_fit_residual_simulations_on_the_cluster_equal_the_local_ones(both):
    """The Dask drop-in for the fit's evaluator gives the local evaluator's arrays."""
    import numpy as np

    from pipeline.calibrate.evaluators import DaskEvaluator, Evaluator
    from pipeline.calibrate.problem import prepare_run
    from pipeline.ingest import load_table

    local, *_, cluster = both
    runs = [load_table(local.runs / f"{name}.parquet") for name in RUNS[:2]]
    items = [prepare_run(r, ("x", "p_a", "p_b", "p_t"), 20) for r in runs]
    base = ParameterSet.named()
    names = ["h_t", "A_et"]
    start = np.array([base.values()[n] for n in names])
    vectors = [start, start * np.array([1.5, 0.8])]
    solver = {"rtol": 1e-7, "atol": 1e-9}
    with Evaluator(items, base, names, solver, 1) as ev:
        expected = ev.simulate(vectors)
    with distributed.Client(cluster) as client:
        with DaskEvaluator(items, base, names, solver, client=client) as dev:
            got = dev.simulate(vectors)
            again = dev.simulate(vectors[:1], runs=[1])  # simulators reused on the workers
    assert any("simulate_remote" in p for p in cluster.scheduler.task_prefixes), list(
        cluster.scheduler.task_prefixes
    )
    for k in range(len(vectors)):
        for j in range(len(items)):
            assert isinstance(expected[k][j], np.ndarray), expected[k][j]
            assert np.array_equal(got[k][j], expected[k][j], equal_nan=True)
    assert np.array_equal(again[0][0], expected[0][1], equal_nan=True)
    assert dev.n_sim == len(vectors) * len(items) + 1


def test_eer_fit_sends_its_simulations_to_the_scheduler(both, monkeypatch):
    """Given a scheduler address (as ``eer fit --scheduler`` and ``eer run --scheduler``
    pass it) the fit itself runs on the cluster and lands on exactly the local result;
    without one it stays local even with ``EER_SCHEDULER`` set (only the CLI reads it)."""
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.evaluators import DaskEvaluator
    from pipeline.calibrate.fitting import fit_campaign
    from pipeline.ingest import load_table

    local, *_, cluster = both
    runs = []
    for name in RUNS[:2]:
        r = load_table(local.runs / f"{name}.parquet")
        runs.append(SimpleNamespace(meta=r.meta, data=r.data[r.data["t"] <= 2.0]))
    cfg = load_fit_config(overrides=one_parameter_fit(3))
    calls = []
    original = DaskEvaluator.simulate

    def counted(self, vectors, runs=None):
        calls.append(len(vectors))
        return original(self, vectors, runs)

    monkeypatch.setattr(DaskEvaluator, "simulate", counted)
    monkeypatch.setenv("EER_SCHEDULER", cluster.scheduler_address)
    expected = fit_campaign(runs, cfg)
    assert calls == [], "the library read EER_SCHEDULER: only the CLI may"
    got = fit_campaign(runs, cfg, scheduler=cluster.scheduler_address)
    assert calls, "the fit did not go through the Dask evaluator"
    assert got.values.tolist() == expected.values.tolist()
    assert got.stats["chisqr"] == expected.stats["chisqr"]


def test_dask_evaluator_reports_every_batch(both):
    """``on_batch`` hears the number of simulations of every ``simulate`` batch."""
    from pipeline.calibrate.evaluators import DaskEvaluator
    from pipeline.calibrate.problem import prepare_run
    from pipeline.ingest import load_table

    local, *_, cluster = both
    r = load_table(local.runs / f"{RUNS[0]}.parquet")
    item = prepare_run(SimpleNamespace(meta=r.meta, data=r.data[r.data["t"] <= 1.0]), SIG, 20)
    base = ParameterSet.named()
    start = [base.values()["h_t"]]
    heard = []
    with DaskEvaluator([item, item], base, ["h_t"], {}, address=cluster.scheduler_address) as dev:
        dev.on_batch = heard.append
        dev.simulate([start, start, start])
        dev.simulate([start], runs=[1])
    assert heard == [6, 1]
    assert dev.n_sim == 7


def test_scheduler_address_is_read_at_the_cli_edge_only(monkeypatch):
    """``--scheduler`` wins; without it ``$EER_SCHEDULER``; an empty value means local."""
    from pipeline.parallel import scheduler_address

    monkeypatch.setenv("EER_SCHEDULER", "tcp://env:8786")
    assert scheduler_address(None) == "tcp://env:8786"
    assert scheduler_address("tcp://opt:8786") == "tcp://opt:8786"
    assert scheduler_address("") is None
    monkeypatch.delenv("EER_SCHEDULER")
    assert scheduler_address(None) is None


def test_eer_run_gives_the_address_to_every_step_that_maps_over_runs(tmp_path, monkeypatch):
    """``eer run --scheduler`` passes ``--scheduler`` on the command line of each step whose
    table entry says it uses workers (no environment variable in between)."""
    from pipeline.workflow import run as wr

    monkeypatch.delenv("EER_SCHEDULER", raising=False)
    lay = rs.Layout(raw=tmp_path / "raw", root=tmp_path, config=None)
    lay.raw.mkdir()
    argvs = []

    def record(argv):  # each step "writes" what the next ones need
        argvs.append(argv)
        assert "EER_SCHEDULER" not in os.environ
        for p in rs.step_needs("validate", lay):
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text("run_id\n", "utf-8")
        return 0

    monkeypatch.setattr(wr, "_call_step", record)
    run_pipeline(
        lay, [s for s in rs.STEPS if s != "summary"], scheduler="tcp://sched:8786", quiet=True
    )
    given = {a[0]: a[a.index("--scheduler") + 1] if "--scheduler" in a else None for a in argvs}
    assert given == {
        s.name: "tcp://sched:8786" if s.workers else None for s in rs.TABLE if s.name != "summary"
    }
    assert set(rs.WORKER_STEPS) == {"ingest", "fit", "validate", "report"}
