"""A directly measured quantity and how per-run values pool into a campaign's value.

Every number of ``identify.json`` has the same shape (:class:`Quantity`): a value, its
standard uncertainty, the 16-84 % spread of the runs' own values, how many runs it
rests on, and its unit. The pooled value of a set of runs is the inverse-variance
weighted mean of the runs' values; its standard error is the larger of the weighted
mean's own error and the runs' scatter about it divided by sqrt(n) (the runs' errors
are lower bounds where samples are correlated, so the scatter decides when it is
larger). A run whose value lies further from the median than :data:`OUTLIER_Z` robust
standard deviations (and further than that many of its own standard errors) is named
in ``excluded`` and left out of the pooled value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

#: a run further than this many robust standard deviations (1.4826 MAD) from the
#: median, and this many of its own standard errors, is an outlier
OUTLIER_Z = 4.0


@dataclass(frozen=True)
class Quantity:
    """One directly measured quantity.

    Attributes
    ----------
    value : float
        The measured value [unit].
    stderr : float
        Its standard uncertainty [unit].
    p16, p84 : float
        16th and 84th percentiles of the runs' own values [unit] (the value itself
        where a single run or a pooled fit gives it).
    n_runs : int
        Runs it rests on.
    unit : str
        Unit of ``value``, ``stderr``, ``p16``, ``p84`` (SI).
    """

    value: float
    stderr: float
    p16: float
    p84: float
    n_runs: int
    unit: str

    def as_dict(self) -> dict:
        """The JSON form (``value``, ``stderr``, ``p16``, ``p84``, ``n_runs``, ``unit``)."""
        return {k: (float(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, doc: Mapping) -> Quantity:
        """The inverse of :meth:`as_dict`."""
        return cls(
            float(doc["value"]), float(doc["stderr"]), float(doc["p16"]), float(doc["p84"]),
            int(doc["n_runs"]), str(doc["unit"]),
        )


def outliers(values: Sequence[float], stderr: Sequence[float]) -> np.ndarray:
    """Mask of the outlying values (module docstring; False for every value when fewer
    than four are given: too few for a robust spread)."""
    v, se = np.asarray(values, dtype=float), np.asarray(stderr, dtype=float)
    if v.size < 4:
        return np.zeros(v.size, dtype=bool)
    med = float(np.median(v))
    mad = 1.4826 * float(np.median(np.abs(v - med)))
    dev = np.abs(v - med)
    return (dev > OUTLIER_Z * mad) & (dev > OUTLIER_Z * se)


def pool(
    per_run: Mapping[str, tuple[float, float]], unit: str, exclude_outliers: bool = True
) -> tuple[Quantity | None, dict[str, str]]:
    """Pool per-run (value, stderr) pairs into one :class:`Quantity`.

    Parameters
    ----------
    per_run : mapping
        run id -> (value, standard error) [unit]; non-finite pairs are skipped.
    unit : str
        The quantity's unit.
    exclude_outliers : bool
        Leave out the runs of :func:`outliers`.

    Returns
    -------
    (Quantity or None, dict)
        The pooled quantity (None without a finite run) and the excluded runs, run
        id -> reason.
    """
    ids = [k for k, (v, s) in per_run.items() if math.isfinite(v) and math.isfinite(s) and s > 0]
    if not ids:
        return None, {}
    v = np.array([per_run[k][0] for k in ids])
    se = np.array([per_run[k][1] for k in ids])
    bad = outliers(v, se) if exclude_outliers else np.zeros(v.size, dtype=bool)
    med = float(np.median(v))
    excluded = {
        k: f"{v[i]:.6g} {unit} is {abs(v[i] - med) / max(se[i], 1e-300):.1f} standard errors "
        f"from the runs' median {med:.6g} {unit}, beyond their spread"
        for i, k in enumerate(ids)
        if bad[i]
    }
    v, se = v[~bad], se[~bad]
    w = 1.0 / se**2
    mean = float(np.sum(w * v) / np.sum(w))
    se_mean = float(math.sqrt(1.0 / np.sum(w)))
    if v.size > 1:
        scatter = float(np.std(v, ddof=1) / math.sqrt(v.size))
        se_mean = max(se_mean, scatter)
    p16, p84 = (float(np.percentile(v, q)) for q in (16, 84))
    return Quantity(mean, se_mean, p16, p84, int(v.size), unit), excluded
