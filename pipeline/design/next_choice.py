"""The greedy choice of the next runs: D-optimality on the targets (pure numpy).

With ``F`` the information of the campaign plus the points chosen so far and ``F_k``
a candidate's [1/unit^2], the linearised covariance after adding it is
``C = (F + F_k)^-1``. Each next point is the candidate that most lowers
``log det C_TT``, the target block of ``C``: the volume of the targets' joint
confidence ellipsoid. Its gain ``0.5 (log det C_TT(F) - log det C_TT(F + F_k))``
[nats] is the information about the targets it adds. D-optimality on the target
block (Ds-optimality) does not depend on the targets' units and counts their
correlations; the largest relative interval reduction would not.
"""

from __future__ import annotations

import numpy as np

from pipeline.information import safe_inv


def target_logdet(info: np.ndarray, idx: list[int]) -> float:
    """``log det`` of the target block of ``info``'s inverse (inf when not positive)."""
    c = safe_inv(info)[np.ix_(idx, idx)]
    sign, value = np.linalg.slogdet(c)
    return float(value) if sign > 0 else np.inf


def gain(info: np.ndarray, added: np.ndarray, idx: list[int]) -> float:
    """Information about the targets that ``added`` adds to ``info`` [nats]."""
    return 0.5 * (target_logdet(info, idx) - target_logdet(info + added, idx))


def shrink(info: np.ndarray, added: np.ndarray, idx: list[int]) -> np.ndarray:
    """Per target ``sqrt(C_ii(info + added) / C_ii(info))`` [-]: the factor on its
    interval's half-widths."""
    before = np.diag(safe_inv(info))[idx]
    after = np.diag(safe_inv(info + added))[idx]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.clip(after / before, 0.0, None))


def greedy(info0: np.ndarray, candidates: list, idx: list[int], count: int) -> list[dict]:
    """Choose ``count`` candidates one after the other by the largest :func:`gain`.

    Parameters
    ----------
    info0 : ndarray (p, p)
        The campaign's information [1/unit^2].
    candidates : list of ndarray (p, p) or None
        Each candidate's information (None: it failed; never chosen).
    idx : list of int
        The targets' indices.
    count : int
        How many to choose (at most the usable candidates).

    Returns
    -------
    list of dict
        In order: ``index`` (into ``candidates``), ``gain`` [nats] given the campaign
        and the points before it. A candidate may be chosen once.
    """
    info = np.array(info0, dtype=float)
    left = [k for k, f in enumerate(candidates) if f is not None]
    out = []
    for _ in range(min(int(count), len(left))):
        gains = [gain(info, candidates[k], idx) for k in left]
        best = int(np.nanargmax(np.where(np.isfinite(gains), gains, -np.inf)))
        k = left.pop(best)
        out.append({"index": k, "gain": float(gains[best])})
        info = info + candidates[k]
    return out


def scaled(info: np.ndarray, inflation: np.ndarray) -> np.ndarray:
    """``D^-1 F D^-1`` with ``D = diag(inflation)``: a run's information on the scale
    of the reported covariance, whose errors exceed the residuals' own by ``inflation``
    [-] (the fit's run bootstrap and the errors it adds)."""
    d = 1.0 / np.asarray(inflation, dtype=float)
    return info * np.outer(d, d)


def interval_after(value: float, ci: tuple[float, float], factor: float,
                   bounds: tuple[float, float]) -> tuple[float, float]:
    """``ci`` with each half-width about ``value`` times ``factor``, within ``bounds``."""
    lo, hi = ci
    return (max(value - (value - lo) * factor, bounds[0]),
            min(value + (hi - value) * factor, bounds[1]))
