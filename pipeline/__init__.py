"""eer-pipeline: bench logs of the exhaust-energy-recovery cylinder to calibrated models and reports.

SI units inside (Pa absolute, m, kg/s, s, K); conversions happen once, in the readers.

Importing the package changes nothing in the host process. The ``eer`` command and its
worker processes pin the floating-point paths of numpy and OpenBLAS before numpy loads
(:mod:`pipeline.fp_env`); a library user who wants the same arithmetic calls
``pipeline.fp_env.pin()`` before importing numpy.
"""

from __future__ import annotations

from pipeline.lazy import exports

# Public API, imported lazily so `import pipeline` stays cheap (numba, matplotlib load on use).
_LAZY = {
    "read_run": "pipeline.ingest",
    "read_campaign": "pipeline.ingest",
    "Run": "pipeline.ingest",
    "find_cycles": "pipeline.cycles",
    "simulate": "pipeline.model",
}

__all__ = ["__version__", *_LAZY]

_api_getattr, __dir__ = exports(__name__, _LAZY)


def _version() -> str:
    """The installed distribution's version (importlib.metadata loads only when asked)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("eer-pipeline")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0.0.0+unknown"


def __getattr__(name: str):
    if name == "__version__":
        global __version__
        __version__ = _version()
        return __version__
    return _api_getattr(name)
