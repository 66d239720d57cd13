"""Information matrices: the equilibrated inverse of a normal (Fisher) matrix.

Shared by the fit's standard errors (``pipeline.calibrate.uncertainty``) and the
choice of the next runs (``pipeline.design.next_choice``), so that both invert the
same way. Imports numpy only.
"""

from __future__ import annotations

import numpy as np


def safe_inv(a: np.ndarray) -> np.ndarray:
    """Inverse of a normal matrix, equilibrated first.

    Parameters in their own units span many decades (areas ~1e-5 m^2, forces ~1e2 N), so
    J^T J is scaled by D = diag(1/sqrt(diag)) before inverting: the result does not
    depend on the parameters' units (a plain pseudo-inverse would drop the directions of
    the large-valued parameters as "singular").
    """
    d = np.diag(a).copy()
    d = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    scaled = a * np.outer(d, d)
    try:
        inv = np.linalg.inv(scaled)
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(scaled)
    return inv * np.outer(d, d)
