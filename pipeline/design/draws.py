"""Parameter sets drawn from a fit's uncertainty, for the design's 95 % bands.

Each free parameter of ``params.json`` contributes a marginal:

* its profile interval ``ci95: [lo, hi]`` where the fit gives one (a split
  normal: one sigma below the value is ``(value - lo) / 1.96``, above it
  ``(hi - value) / 1.96``, so an asymmetric profile stays asymmetric);
* otherwise its ``stderr`` (a normal);
* neither (a fixed parameter, or ``stderr: null``): held at its value;
* a ``stderr`` larger than the value's magnitude without a ``ci95``: held too,
  and listed with the reason (``eer fit`` flags these ``rel_stderr``). A linearised
  standard error that large says the parameter is not identified on its own: the
  linear approximation does not hold over the interval, a normal draw would cross
  zero and be clipped to a bound, and the combination the data do fix (the sample
  fit's A_reg and p_band, correlated 0.999999) would be lost. A profile interval
  (``ci95``), where the fit gives one, is used instead.

The marginals are joined by the fit's correlation matrices (``correlation`` of the
rig parameters and ``fit.supply_stage.correlation`` of the regulator's; the two
stages are uncorrelated with each other): standard normals with that correlation are
drawn and mapped through each marginal. Draws are clipped to the parameter's bounds
(``min``/``max``), and seeded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.fit_record import fit_record
from pipeline.formatting import finite_or_none
from pipeline.model.options import LOOSE_METHODS

#: Solver tolerances of the draws' simulations (``--draw-rtol``, ``--draw-atol``). The
#: nominal point is simulated at ``eer validate``'s (rtol 1e-7, atol 1e-9), so that it
#: equals validate's predict mode; the draws only spread it. At rtol 1e-5 the step in
#: motion is Bogacki-Shampine 3(2), the Rosenbrock-W step at rest (``model.options.
#: LOOSE_METHODS``). Measured on 32
#: draws of data/fit/params.json at five operating points (ps5_pb0.5_vt2, ps6_pb1.0_vt4,
#: ps7_pb1.5_vt5, ps7_pb0.5_vt3, ps5_pb1.5_vt5): the counts equal those at rtol 1e-7,
#: t_3cycles_s is within one tick, and every other outcome agrees within 3.4e-5 relative,
#: against band half-widths of 1e-3 at the narrowest (1.5e-3 to 3e-3 median); a draw
#: costs 0.62 times a simulation at rtol 1e-7 (docs/design.md, "Cost").
DRAW_SOLVER = {"rtol": 1e-5, "atol": 1e-7, **LOOSE_METHODS}

#: two-sided 95 % quantile of the standard normal [-]
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Uncertainty:
    """The fit's uncertainty in the form the sampler needs.

    Attributes
    ----------
    names : tuple of str
        Parameters that vary.
    value : ndarray
        Fitted values [each parameter's unit].
    sigma_lo, sigma_hi : ndarray
        One sigma below and above the value [unit].
    lower, upper : ndarray
        Bounds (-inf/inf where none) [unit].
    corr : ndarray
        Correlation matrix, positive semi-definite [-].
    method : dict
        ``name -> "ci95"`` or ``"stderr"``: where the marginal came from.
    held : dict
        ``name -> reason`` for fitted parameters that are not drawn.
    """

    names: tuple
    value: np.ndarray
    sigma_lo: np.ndarray
    sigma_hi: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    corr: np.ndarray
    method: dict
    held: dict


def fit_uncertainty(record, pset=None) -> Uncertainty:
    """Read the marginals and the correlation of a params.json document.

    Parameters
    ----------
    record : FitRecord or dict
        The parameter file (:mod:`pipeline.fit_record`, or its JSON: ``parameters``,
        optional ``correlation``).
    pset : ParameterSet, optional
        The set loaded from it: its bounds apply where an entry gives none.
    """
    if isinstance(record, dict):
        record = fit_record(record)
    names, value, lo_s, hi_s, lower, upper, method, held = [], [], [], [], [], [], {}, {}
    for name, entry in record.parameters.items():
        if not entry.vary:
            continue
        v = entry.value
        if v is None:
            continue
        se = entry.stderr
        lo, hi = entry.ci95 or (None, None)
        s_lo = (v - lo) / Z95 if lo is not None and lo <= v else se
        s_hi = (hi - v) / Z95 if hi is not None and hi >= v else se
        if s_lo is None or s_hi is None or (s_lo <= 0 and s_hi <= 0):
            held[name] = "no stderr or ci95"
            continue
        if lo is None and hi is None and se > abs(v):
            held[name] = (
                f"stderr {se:.3g} exceeds the value {v:.3g} (no ci95): not identified on its own"
            )
            continue
        names.append(name)
        value.append(v)
        lo_s.append(max(s_lo, 0.0))
        hi_s.append(max(s_hi, 0.0))
        bmin, bmax = entry.min, entry.max
        if pset is not None and name in pset:
            bmin = finite_or_none(pset[name].min) if bmin is None else bmin
            bmax = finite_or_none(pset[name].max) if bmax is None else bmax
        lower.append(-np.inf if bmin is None else bmin)
        upper.append(np.inf if bmax is None else bmax)
        method[name] = "ci95" if (lo is not None or hi is not None) else "stderr"
    corr = np.eye(len(names))
    blocks = [record.doc.get("correlation"), (record.supply_stage or {}).get("correlation")]
    for c in blocks:
        if not isinstance(c, dict):
            continue
        matrix = c.get("matrix") or []
        pos = {n: i for i, n in enumerate(c.get("names") or [])}
        for i, a in enumerate(names):
            for j, b in enumerate(names):
                if i != j and a in pos and b in pos:
                    try:
                        r = finite_or_none(matrix[pos[a]][pos[b]])
                    except (IndexError, TypeError):
                        r = None
                    corr[i, j] = 0.0 if r is None else max(-1.0, min(1.0, r))
    return Uncertainty(
        names=tuple(names),
        value=np.array(value, dtype=float),
        sigma_lo=np.array(lo_s, dtype=float),
        sigma_hi=np.array(hi_s, dtype=float),
        lower=np.array(lower, dtype=float),
        upper=np.array(upper, dtype=float),
        corr=nearest_correlation(corr),
        method=method,
        held=held,
    )


def nearest_correlation(corr: np.ndarray) -> np.ndarray:
    """``corr`` made positive semi-definite (negative eigenvalues to zero), unit diagonal.

    A correlation matrix estimated from a Jacobian, rounded to JSON and symmetrised,
    can be a little indefinite; this is the usual eigenvalue clip (Higham's first step).
    """
    corr = 0.5 * (corr + corr.T)
    if corr.size == 0:
        return corr
    w, v = np.linalg.eigh(corr)
    fixed = (v * np.clip(w, 0.0, None)) @ v.T
    d = np.sqrt(np.clip(np.diag(fixed), 1e-300, None))
    fixed = fixed / np.outer(d, d)
    np.fill_diagonal(fixed, 1.0)
    return fixed


def draw_sets(unc: Uncertainty, n: int, seed: int = 0) -> list[dict[str, float]]:
    """``n`` parameter sets from the fit's uncertainty, correlations kept, clipped to bounds.

    Parameters
    ----------
    unc : Uncertainty
    n : int
        Number of sets (0: none).
    seed : int
        Seed of numpy's default generator (PCG64): the same seed gives the same sets.

    Returns
    -------
    list of dict
        ``{name: value}`` of the varied parameters [their units]; the others keep the
        fitted set's values.
    """
    if n <= 0 or not unc.names:
        return [{} for _ in range(max(n, 0))]
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal(np.zeros(len(unc.names)), unc.corr, size=n, method="eigh")
    x = unc.value + np.where(z < 0, z * unc.sigma_lo, z * unc.sigma_hi)
    x = np.clip(x, unc.lower, unc.upper)
    return [dict(zip(unc.names, map(float, row), strict=True)) for row in x]
