"""The floating-point environment: one arithmetic path on every x86-64 machine.

The default fit stops in a flat valley of its cost (docs/calibration.md), so
where it ends depends on the last bits of its arithmetic. Three libraries choose their
arithmetic by the CPU they find. Each was measured on one machine (an AVX-512 AMD
EPYC), by switching its choice with its own environment variable:

* **numpy** dispatches its loops (``exp``, ``log``, ``tanh``, ``power``, ...) to AVX-512
  (X86_V4), AVX2 (X86_V3) or baseline (X86_V2) code. The three give different last bits
  for the same million arguments.
* **OpenBLAS** picks its kernels by CPU: SkylakeX on Intel's AVX-512 CPUs, Haswell or
  Zen on AVX2 ones. The SVD of a 300 000 x 22 matrix (the fit's Jacobian is of that
  shape, and scipy's trust-region step takes its SVD) and ``J.T @ J`` differ between
  SkylakeX and Haswell.
* **OpenBLAS's threads**: the same SVD differs between 1 and 2 threads, and a machine
  with more cores runs more threads.

numba's code needs nothing (no fast-math): a loop of ``pow``, ``exp``, ``log`` and ``tanh``
gave the same bits compiled for the generic x86-64, Haswell and the host CPU, and the
whole pinned fit the same bits with its kernel compiled for Haswell and for Intel's
AVX-512. glibc's libm selects the same FMA variants of ``pow``, ``exp`` and ``log`` on
every CPU with AVX2 and FMA (with FMA masked off, ``GLIBC_TUNABLES``, its bits differ).

:func:`pin` sets, before numpy is loaded:

* ``NPY_DISABLE_CPU_FEATURES``: numpy's dispatched targets above its x86-64-v2 baseline,
  which every x86-64 CPU of the last 15 years has;
* ``OPENBLAS_CORETYPE=Haswell``, where the CPU has AVX2 and FMA (every x86 server CPU
  since 2013 to 2015); without them OpenBLAS keeps its own choice, and the record says so;
* ``OPENBLAS_NUM_THREADS=1``.

Who pins: ``import pipeline`` changes nothing in the host process. The ``eer`` command
(``pipeline.cli:entry``, also ``python -m pipeline``) calls :func:`pin` first, before
any command loads numpy; the worker processes of its pools start with
:func:`worker_initializer`, which pins them as their parent was pinned before the
worker imports anything numerical. A library user who wants the same arithmetic calls
``pipeline.fp_env.pin()`` before the first ``import numpy`` (scipy, pandas, ...) of the
process; called later it still sets the environment of the process's children, and its
record says that this process keeps its machine's paths.

The worker processes are started from this environment and inherit it. Together with
the exact versions of the numerical packages (``pyproject.toml``'s ``numerics`` extra,
which ``make`` installs), a fit then takes the same arithmetic path on every x86-64
machine with AVX2 and FMA and the same C library (glibc's libm). The cost is about 1 %
of a fit: the parent's SVD of the Jacobian on one thread (docs/calibration.md, "The
same optimum on any machine").

``EER_NATIVE_FP=1`` leaves the environment alone: each machine's fastest paths, and its
own optimum. On other architectures (ARM) nothing is pinned.
"""

from __future__ import annotations

import os
import platform
import re
import sys
from importlib import import_module

#: set to 1 to keep each machine's own (fastest) floating-point paths
NATIVE_ENV = "EER_NATIVE_FP"

#: numpy's dispatched x86 targets above its X86_V2 baseline (numpy >= 2.4's names; a name
#: a numpy does not dispatch only earns an ImportWarning)
NUMPY_TARGETS = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"

#: the OpenBLAS kernel every x86-64 CPU with AVX2 and FMA can run
OPENBLAS_CORE = "Haswell"

#: the modules that read the environment when they are loaded
_READERS = ("numpy", "scipy")

#: the packages whose versions the record names
RECORDED = ("numpy", "scipy", "numba", "llvmlite", "lmfit")

_RECORD: dict | None = None


def cpu_flags() -> set[str]:
    """The CPU's feature flags (``/proc/cpuinfo``; empty where it cannot be read)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def pinned_values(machine: str | None = None, flags: set[str] | None = None) -> dict[str, str]:
    """The variables :func:`pin` sets on a machine.

    Parameters
    ----------
    machine : str or None
        ``platform.machine()`` (None: this machine's).
    flags : set of str or None
        The CPU's feature flags (None: this machine's, :func:`cpu_flags`).

    Returns
    -------
    dict of str to str
        Empty on a CPU that is not x86-64; without ``OPENBLAS_CORETYPE`` on one without
        AVX2 and FMA.
    """
    machine = platform.machine() if machine is None else machine
    if machine.lower() not in ("x86_64", "amd64"):
        return {}
    flags = cpu_flags() if flags is None else flags
    out = {"NPY_DISABLE_CPU_FEATURES": NUMPY_TARGETS, "OPENBLAS_NUM_THREADS": "1"}
    if {"avx2", "fma"} <= set(flags):
        out["OPENBLAS_CORETYPE"] = OPENBLAS_CORE
    return out


def pin(environ=None, loaded=None) -> dict:
    """Pin the floating-point paths of numpy and OpenBLAS (see the module docstring).

    Parameters
    ----------
    environ : mutable mapping or None
        The environment to set (None: ``os.environ``, which child processes inherit;
        the result is then this process's record, :func:`record`).
    loaded : iterable of str or None
        Names of the modules already imported (None: ``sys.modules``).

    Returns
    -------
    dict
        The record of :func:`record`: ``pinned`` (bool), ``env`` (the variables set),
        ``reason`` (why not, or what is left to the machine).
    """
    global _RECORD
    if environ is None:  # this process: what record() reports
        if _RECORD is not None and _RECORD["pinned"]:
            return _RECORD  # pinned before numpy loaded: a later call changes nothing
        _RECORD = pin(os.environ, loaded)
        return _RECORD
    loaded = set(sys.modules if loaded is None else loaded)
    if environ.get(NATIVE_ENV, "").strip() not in ("", "0"):
        return _unpinned(f"{NATIVE_ENV} is set: each machine's own floating-point paths")
    values = pinned_values()
    if not values:
        return _unpinned(f"not an x86-64 CPU ({platform.machine()}): nothing pinned")
    environ.update(values)
    late = [m for m in _READERS if m in loaded]
    notes = []
    if late:
        notes.append(
            f"{', '.join(late)} was imported before the pin: this process keeps its "
            "machine's paths (its worker processes are pinned)"
        )
    if "OPENBLAS_CORETYPE" not in values:
        notes.append("the CPU lacks AVX2 or FMA: OpenBLAS chooses its own kernels")
    return {"pinned": not late, "env": dict(values), "reason": "; ".join(notes)}


def _unpinned(reason: str) -> dict:
    """The record of a process whose floating-point paths are left to the machine."""
    return {"pinned": False, "env": {}, "reason": reason}


#: the extra of pyproject.toml with the exact versions the pin assumes
EXTRA = "numerics"

#: ``name==version; extra == "numerics"``, as ``importlib.metadata.requires`` gives it
_EXTRA_PIN = re.compile(
    r'^\s*([A-Za-z0-9_.\-]+)\s*==\s*([^;\s]+)\s*;\s*extra\s*==\s*"' + EXTRA + '"'
)


def extra_versions(requirements) -> dict[str, str]:
    """The exact versions of the ``numerics`` extra, by package name, from the package's
    requirement strings (``importlib.metadata.requires``)."""
    out = {}
    for req in requirements or ():
        m = _EXTRA_PIN.match(req)
        if m:
            out[m.group(1).lower()] = m.group(2)
    return out


def version_mismatches(expected: dict[str, str], installed: dict[str, str | None]) -> list[str]:
    """``"name installed (numerics: expected)"`` for every package whose installed
    version differs from the extra's."""
    return [
        f"{name} {installed.get(name)} ({EXTRA}: {want})"
        for name, want in sorted(expected.items())
        if installed.get(name) != want
    ]


def numpy_dispatched() -> list[str] | None:
    """numpy's dispatched CPU targets that are in use in this process (empty when the
    pin took effect); None when numpy is not loaded or does not say."""
    if "numpy" not in sys.modules:
        return None
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # pragma: no cover - numpy < 2
        try:
            from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        except ImportError:
            return None
    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]


def record() -> dict:
    """What :func:`pin` did in this process (params.json's ``fit.fp_environment``).

    Besides :func:`pin`'s ``pinned``, ``env`` and ``reason``: ``versions`` of the
    numerical packages, ``versions_match`` (they are those of the ``numerics`` extra)
    and ``machine``. ``pinned`` is checked against numpy itself: a numpy whose target
    names differ from :data:`NUMPY_TARGETS` still dispatches, and is not pinned.
    """
    from importlib.metadata import PackageNotFoundError, requires, version

    out = dict(_RECORD if _RECORD is not None else _unpinned("pin() not run"))
    notes = [out["reason"]] if out.get("reason") else []
    active = numpy_dispatched()
    if out.get("pinned") and active:
        out["pinned"] = False
        notes.append(f"numpy still dispatches {', '.join(active)} (its target names differ)")
    try:
        expected = extra_versions(requires("eer-pipeline"))
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        expected = {}
    installed = {}
    for pkg in sorted({*RECORDED, *expected}):
        try:
            installed[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover - a broken install
            installed[pkg] = None
    wrong = version_mismatches(expected, installed)
    if wrong:
        notes.append(f"versions other than the {EXTRA} extra's: {', '.join(wrong)}")
    out["reason"] = "; ".join(notes)
    out["versions"] = {k: installed[k] for k in RECORDED}
    out["versions_match"] = bool(expected) and not wrong
    out["machine"] = platform.machine()
    return out


def pin_once() -> dict:
    """:func:`pin` on the first call of the process; later calls return its record."""
    return _RECORD if _RECORD is not None else pin()


def worker_initializer(target: str, *args) -> tuple:
    """``(initializer, initargs)`` of a process pool whose workers pin their floating-point
    paths as this process did (:func:`pin`), then call ``target(*args)``.

    The initializer is :func:`init_worker`, in this light module: a worker started
    afresh (``spawn``, ``forkserver``) imports only ``pipeline.fp_env`` to run it, so the
    pin comes before the worker's first ``import numpy``; ``target``'s module is
    imported after it. A forked worker has its parent's numpy already, and its record.

    Parameters
    ----------
    target : str or None
        ``"module:function"``, the pool's own initializer (None: none).
    *args
        Its arguments (picklable).
    """
    env = dict(_RECORD["env"]) if _RECORD is not None else {}
    return init_worker, (env, target, args)


def init_worker(env: dict, target: str | None, args: tuple) -> None:
    """A pool worker's initializer (:func:`worker_initializer`): pin when the parent
    pinned (``env``, the variables it set; empty: the parent left its paths alone),
    then run ``target(*args)``."""
    if env and _RECORD is None:
        pin()
    if target:
        module, name = target.split(":")
        getattr(import_module(module), name)(*args)
