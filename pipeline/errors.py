"""Exception types of the pipeline, in one place.

Every message names the file (or run) and what is wrong with it, so that a
batch can print ``FILE: defect`` lines and go on with the other runs.
"""

from __future__ import annotations

from pathlib import Path


class EERError(Exception):
    """Base class of every error the pipeline raises on purpose."""


class InputError(EERError):
    """A bench log (or other input file) breaks its contract.

    Parameters
    ----------
    path : str or Path
        The offending file.
    defect : str
        What is wrong, in words a lab engineer can act on.
    """

    def __init__(self, path: str | Path, defect: str):
        self.path = str(path)
        self.defect = defect
        super().__init__(f"{self.path}: {defect}")


class TruncatedFileError(InputError):
    """An MCAP file ends early; ``salvage`` holds what could be read (or None)."""

    def __init__(self, path: str | Path, defect: str, salvage=None):
        super().__init__(path, defect)
        self.salvage = salvage


class ParameterError(EERError):
    """A parameter name, value or file is not valid."""


class ModelError(EERError):
    """The simulation failed (solver stalled, non-finite state)."""


class FitError(EERError):
    """A calibration did not converge or produced an unusable result."""
