"""eer-pipeline: bench logs of the exhaust-energy-recovery cylinder to calibrated models and reports.

SI units inside (Pa absolute, m, kg/s, s, K); conversions happen once, in the readers.
"""

from __future__ import annotations

# first of all: pin numpy's and OpenBLAS's CPU-dependent arithmetic before numpy loads
# (pipeline.fp_env: the same optimum on every x86-64 machine; EER_NATIVE_FP=1 opts out)
from pipeline import fp_env as _fp_env

_fp_env.pin_once()

from importlib import import_module  # noqa: E402
from importlib.metadata import PackageNotFoundError, version  # noqa: E402

try:
    __version__ = version("eer-pipeline")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

# Public API, imported lazily so `import pipeline` stays cheap (numba, matplotlib load on use).
_LAZY = {
    "read_run": "pipeline.ingest",
    "read_campaign": "pipeline.ingest",
    "Run": "pipeline.ingest",
    "find_cycles": "pipeline.cycles",
    "simulate": "pipeline.model",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
