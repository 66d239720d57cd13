"""The floating-point pin (pipeline.fp_env): which variables it sets, when it cannot,
who calls it (the eer entry point, the pools' worker initialisers, a library user by
hand; never ``import pipeline``), and that numpy and OpenBLAS follow it when it comes
before numpy loads."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from pipeline import fp_env

AVX2_FMA = {"sse4_2", "avx", "avx2", "fma"}


def test_values_per_machine():
    x86 = fp_env.pinned_values("x86_64", AVX2_FMA)
    assert x86 == {
        "NPY_DISABLE_CPU_FEATURES": fp_env.NUMPY_TARGETS,
        "OPENBLAS_NUM_THREADS": "1",
        "OPENBLAS_CORETYPE": "Haswell",
    }
    # a CPU without AVX2/FMA cannot run the Haswell kernels: OpenBLAS keeps its choice
    old = fp_env.pinned_values("x86_64", {"sse4_2", "avx"})
    assert "OPENBLAS_CORETYPE" not in old and old["OPENBLAS_NUM_THREADS"] == "1"
    assert fp_env.pinned_values("aarch64", {"asimd"}) == {}


def test_pin_sets_the_environment_and_says_when_it_is_late():
    env: dict[str, str] = {}
    rec = fp_env.pin(env, loaded=["sys"])
    assert env == fp_env.pinned_values() == rec["env"]
    assert rec["pinned"] is bool(env)
    late = fp_env.pin({}, loaded=["numpy"])
    assert late["pinned"] is False
    assert ("numpy was imported before the pin" in late["reason"]) is bool(env)


def test_opt_out_leaves_the_environment_alone():
    env = {fp_env.NATIVE_ENV: "1", "OPENBLAS_NUM_THREADS": "8"}
    rec = fp_env.pin(env, loaded=[])
    assert env == {fp_env.NATIVE_ENV: "1", "OPENBLAS_NUM_THREADS": "8"}
    assert rec["pinned"] is False and fp_env.NATIVE_ENV in rec["reason"]


def _child(code: str, extra_path=None, drop=(), **extra) -> dict:
    """Run ``code`` in a fresh interpreter with this environment, less NATIVE_ENV, the
    pinned variables (a clean host: nothing pinned by this test process) and the names in
    ``drop``, plus ``extra``; return the JSON of its last output line."""
    env = {k: v for k, v in os.environ.items() if k != fp_env.NATIVE_ENV and k not in drop}
    for k in fp_env.pinned_values():
        env.pop(k, None)
    env.update(extra)
    if extra_path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(extra_path), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


#: what a process's numpy and OpenBLAS run on, as JSON (numpy imported here)
PROBE = (
    "import json, os, numpy\n"
    "from numpy._core._multiarray_umath import __cpu_features__ as f, __cpu_dispatch__ as d\n"
    "from pipeline import fp_env\n"
    "def probe(*_):\n"
    "    return {'dispatched_on': [n for n in d if f.get(n)],\n"
    "            'threads': os.environ.get('OPENBLAS_NUM_THREADS'), 'record': fp_env.record()}\n"
)
#: the library user's explicit call, before numpy loads
CHILD = "from pipeline import fp_env\nfp_env.pin()\n" + PROBE + "print(json.dumps(probe()))"


def _assert_pinned(got: dict) -> None:
    if not fp_env.pinned_values():  # not x86-64: nothing pinned, and the record says why
        assert got["record"]["pinned"] is False and got["record"]["reason"]
        return
    assert got["dispatched_on"] == []
    assert got["threads"] == "1"
    assert got["record"]["pinned"] is True
    assert got["record"]["env"] == fp_env.pinned_values()


def test_a_library_user_who_pins_first_runs_numpy_on_its_baseline():
    # the user's own OPENBLAS_NUM_THREADS is overridden: the pin decides
    got = _child(CHILD, OPENBLAS_NUM_THREADS="4")
    assert set(got["record"]["versions"]) >= {"numpy", "scipy", "numba", "lmfit"}
    _assert_pinned(got)


def test_importing_pipeline_changes_nothing_in_the_host_process():
    code = (
        "import json, os, sys, pipeline, pipeline.cli, pipeline.ingest, pipeline.model\n"
        "from pipeline import fp_env\n"
        "print(json.dumps({'env': {k: os.environ.get(k) for k in fp_env.pinned_values()},\n"
        "  'numpy': 'numpy' in sys.modules, 'record': fp_env.record()}))"
    )
    got = _child(code)
    assert got["env"] == dict.fromkeys(fp_env.pinned_values())
    assert got["numpy"] is False  # the CLI's module and the packages load no numpy
    assert got["record"]["pinned"] is False and "pin() not run" in got["record"]["reason"]


def test_the_eer_entry_point_pins_before_its_command_loads_numpy():
    """``pipeline.cli:entry`` (the ``eer`` script, ``python -m pipeline``) pins first:
    a command that imports numpy (here a probe in place of :func:`pipeline.cli.main`)
    runs on the pinned paths."""
    code = (
        "import json, sys\n"
        "from pipeline import cli\n"
        "assert 'numpy' not in sys.modules\n"
        "def main():\n"
        "    exec(PROBE, globals())\n"
        "    print(json.dumps(probe()))\n"
        "    return 0\n"
        "cli.main = main\n"
        "sys.argv = ['eer', '--version']\n"
        "cli.entry()\n"
    )
    got = _child(f"PROBE = {PROBE!r}\n" + code, OPENBLAS_NUM_THREADS="4")
    _assert_pinned(got)


def _pool_child(pin_workers: bool) -> str:
    """A parent that pins itself, then hides the pin from its children's environment
    (so only the initializer can pin them), and runs the probe in a spawned worker."""
    init = (
        "init, initargs = fp_env.worker_initializer(None)"
        if pin_workers
        else "init, initargs = None, ()"
    )
    return (
        "import json, os\n"
        "from pipeline import fp_env\n"
        "fp_env.pin()\n"
        "for k in fp_env.pinned_values(): os.environ.pop(k, None)\n"
        "from concurrent.futures import ProcessPoolExecutor\n"
        "from multiprocessing import get_context\n"
        "import fp_probe\n"
        f"{init}\n"
        "with ProcessPoolExecutor(1, mp_context=get_context('spawn'), initializer=init,\n"
        "                         initargs=initargs) as pool:\n"
        "    print(json.dumps(pool.submit(fp_probe.probe).result()))\n"
    )


def test_a_spawned_worker_pins_in_its_initializer_before_numpy_loads(tmp_path):
    """The pools' initializer (``fp_env.worker_initializer``: the fit's spawned
    evaluators, ``pipeline.parallel``'s pool) pins the worker as its parent was pinned,
    even where the worker does not inherit the parent's environment."""
    (tmp_path / "fp_probe.py").write_text(PROBE)
    got = _child(_pool_child(True), extra_path=tmp_path)
    _assert_pinned(got)
    unpinned = _child(_pool_child(False), extra_path=tmp_path)
    assert unpinned["record"]["pinned"] is False  # without it the worker is not pinned
    if fp_env.pinned_values():
        assert unpinned["threads"] is None


def test_the_opt_out_keeps_numpy_on_the_machines_own_paths():
    got = _child(CHILD, **{fp_env.NATIVE_ENV: "1", "OPENBLAS_NUM_THREADS": "4"})
    assert got["threads"] == "4" and got["record"]["pinned"] is False


def test_this_test_process_is_pinned():
    """conftest pins before numpy loads: the suite runs on the pinned paths."""
    rec = fp_env.record()
    assert rec["pinned"] is bool(fp_env.pinned_values()), rec


def test_the_report_says_which_floating_point_paths_the_fit_took():
    from pipeline.report.trust_section import fp_lines

    rec = fp_env.record()
    (line,) = fp_lines({"fp_environment": rec})
    assert f"numpy {rec['versions']['numpy']}" in line
    if rec["pinned"]:
        assert line.startswith("Floating point: pinned") and "to the bit" in line
    native = fp_env.pin({fp_env.NATIVE_ENV: "1"}, loaded=[])
    (line,) = fp_lines({"fp_environment": {**native, "versions": rec["versions"]}})
    assert line.startswith("Floating point: not pinned") and fp_env.NATIVE_ENV in line
    assert fp_lines({}) == []  # a params.json of an older eer fit
    other = {**rec, "pinned": True, "versions_match": False, "reason": "numpy 2.2.0"}
    (line,) = fp_lines({"fp_environment": other})
    assert "not those of the numerics extra" in line and "numpy 2.2.0" in line


def test_the_numerics_extra_is_read_from_the_package_metadata():
    from importlib.metadata import requires

    reqs = ['numpy==2.4.6; extra == "numerics"', "pandas>=2.1", 'pytest>=8; extra == "test"',
            'SciPy == 1.17.1 ; extra == "numerics"']
    assert fp_env.extra_versions(reqs) == {"numpy": "2.4.6", "scipy": "1.17.1"}
    assert fp_env.version_mismatches({"numpy": "2.4.6"}, {"numpy": "2.2.0"}) == [
        "numpy 2.2.0 (numerics: 2.4.6)"
    ]
    assert fp_env.version_mismatches({"numpy": "2.4.6"}, {"numpy": "2.4.6"}) == []
    # this package's own metadata: the extra pins numpy, scipy, numba and lmfit
    assert {"numpy", "scipy", "numba", "lmfit"} <= set(
        fp_env.extra_versions(requires("eer-pipeline")))


def test_a_numpy_that_still_dispatches_is_not_called_pinned(monkeypatch):
    """With the opt-out numpy dispatches to the CPU's targets; had the pin's names not
    matched them, the record must say so instead of claiming the pin."""
    # a pin() that claims success, and a numpy that still dispatches two targets
    monkeypatch.setattr(fp_env, "_RECORD", {"pinned": True, "env": {}, "reason": ""})
    monkeypatch.setattr(fp_env, "numpy_dispatched", lambda: ["X86_V3", "X86_V4"])
    rec = fp_env.record()
    assert rec["pinned"] is False
    assert "numpy still dispatches X86_V3, X86_V4 (its target names differ)" in rec["reason"]
    # numpy itself, with the opt-out: on a CPU with AVX2 and FMA it dispatches X86_V3
    # (numpy's x86-64-v3 target), and the record of a claimed pin is corrected
    code = (
        "import json, numpy\n"
        "from pipeline import fp_env\n"
        "fp_env._RECORD = {'pinned': True, 'env': {}, 'reason': ''}  # as if pin() had run\n"
        "print(json.dumps({'active': fp_env.numpy_dispatched(), 'record': fp_env.record()}))"
    )
    # the child starts from the native environment: without the variables this process's
    # pin set (inherited, they would switch numpy's dispatch off before it is loaded)
    got = _child(code, drop=set(fp_env.pinned_values()), **{fp_env.NATIVE_ENV: "1"})
    if {"avx2", "fma"} <= fp_env.cpu_flags():
        assert "X86_V3" in got["active"], got["active"]
        assert got["record"]["pinned"] is False
        assert "numpy still dispatches X86_V3" in got["record"]["reason"]
