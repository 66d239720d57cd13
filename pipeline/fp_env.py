"""The floating-point environment: one arithmetic path on every x86-64 machine.

The default fit stops in a flat valley of its cost (issue 13, docs/calibration.md), so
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

:func:`pin` sets, before numpy is loaded (``import pipeline`` calls it first):

* ``NPY_DISABLE_CPU_FEATURES``: numpy's dispatched targets above its x86-64-v2 baseline,
  which every x86-64 CPU of the last 15 years has;
* ``OPENBLAS_CORETYPE=Haswell``, where the CPU has AVX2 and FMA (every x86 server CPU
  since 2013 to 2015); without them OpenBLAS keeps its own choice, and the record says so;
* ``OPENBLAS_NUM_THREADS=1``.

The worker processes are started from this environment and inherit it. Together with
the exact versions of the numerical packages (``pyproject.toml``'s ``numerics`` extra,
which ``make`` installs), a fit then takes the same arithmetic path on every x86-64
machine with AVX2 and FMA. The cost is about 1 % of a fit: the parent's SVD of the
Jacobian on one thread (docs/calibration.md, "The same optimum on any machine").

``EER_NATIVE_FP=1`` leaves the environment alone: each machine's fastest paths, and its
own optimum. On other architectures (ARM) nothing is pinned.
"""

from __future__ import annotations

import os
import platform
import sys

#: set to 1 to keep each machine's own (fastest) floating-point paths
NATIVE_ENV = "EER_NATIVE_FP"

#: numpy's dispatched x86 targets above its X86_V2 baseline (numpy >= 2.4's names; a name
#: a numpy does not dispatch only earns an ImportWarning)
NUMPY_TARGETS = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"

#: the OpenBLAS kernel every x86-64 CPU with AVX2 and FMA can run
OPENBLAS_CORE = "Haswell"

#: the modules that read the environment when they are loaded
_READERS = ("numpy", "scipy")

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
        The environment to set (None: ``os.environ``, which child processes inherit).
    loaded : iterable of str or None
        Names of the modules already imported (None: ``sys.modules``).

    Returns
    -------
    dict
        The record of :func:`record`: ``pinned`` (bool), ``env`` (the variables set),
        ``reason`` (why not, or what is left to the machine).
    """
    environ = os.environ if environ is None else environ
    loaded = set(sys.modules if loaded is None else loaded)
    if environ.get(NATIVE_ENV, "").strip() not in ("", "0"):
        return {
            "pinned": False,
            "env": {},
            "reason": f"{NATIVE_ENV} is set: each machine's own floating-point paths",
        }
    values = pinned_values()
    if not values:
        return {
            "pinned": False,
            "env": {},
            "reason": f"not an x86-64 CPU ({platform.machine()}): nothing pinned",
        }
    environ.update(values)
    late = [m for m in _READERS if m in loaded]
    notes = []
    if late:
        notes.append(
            f"{', '.join(late)} was imported before pipeline: this process keeps its "
            "machine's paths (its worker processes are pinned)"
        )
    if "OPENBLAS_CORETYPE" not in values:
        notes.append("the CPU lacks AVX2 or FMA: OpenBLAS chooses its own kernels")
    return {"pinned": not late, "env": dict(values), "reason": "; ".join(notes)}


def record() -> dict:
    """What :func:`pin` did in this process (params.json's ``fit.fp_environment``),
    with the versions of the numerical packages."""
    out = dict(_RECORD if _RECORD is not None else {"pinned": False, "env": {}, "reason": "pin() not run"})
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for pkg in ("numpy", "scipy", "numba", "llvmlite", "lmfit"):
        try:
            versions[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover - a broken install
            versions[pkg] = None
    out["versions"] = versions
    out["machine"] = platform.machine()
    return out


def pin_once() -> dict:
    """:func:`pin` on the first call of the process; later calls return its record."""
    global _RECORD
    if _RECORD is None:
        _RECORD = pin()
    return _RECORD
