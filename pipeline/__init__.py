"""eer-pipeline: bench logs of the exhaust-energy-recovery cylinder to calibrated models and reports.

SI units inside (Pa absolute, m, kg/s, s, K); conversions happen once, in the readers.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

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
