"""The fitted parameters against what the bench measures without the model.

A fit that reproduces every signal can still be wrong in its parameters: the
pressure-sensor gains, friction, flow areas and heat transfer compensate each other
(docs/calibration.md, "How far the parameters can be trusted"). Two quantities of
the fit are also measured directly, with no model inside, from the force sensor:

1. **The pressure-sensor gains** ``g_pa``, ``g_pb``: at the settled end stops the
   force sensor reads the pneumatic force itself (:func:`force_checks.pooled_end_stop_gains`,
   with an intercept for the readings' zero offset; its uncertainty the run-to-run
   spread, the force sensor's accuracy and the pooled fit's error:
   :func:`force_outputs.checks_correction`). :func:`gain_check` compares
   each fitted gain with it.
2. **The friction force against piston speed**: the friction map read with those
   end-stop gains and offset (:mod:`friction_map`). :func:`map_check` compares the fitted
   friction curve (:mod:`friction_curve`, its band from the fit's intervals and
   correlations) with every bin of the map.

A fitted value that lies further from the measurement than the combined uncertainty
allows (``|z|`` above the threshold) is ``identified: false`` in ``trust``, with the
reason in words. A gain's ``ci95`` is widened to cover the measured value's interval
(``ci_method`` ``+end-stop``); the friction law's parameters that the curve depends on
materially at the contradicted speeds (:data:`MATERIAL_SHARE`) are flagged (which
values would reproduce the map is the fit's question, not this check's), and the
``friction_curve`` band of params.json is widened to cover the map wherever it was
contradicted, and wherever a single bin lies outside the combined 95 % interval even
when the family of bins does not contradict the curve (:func:`widen_curve`): the band
is a claim about the rig's friction, which must not exclude what the bench measured.

The map's uncertainty per bin is its systematic ``sys_n`` (the gains' and m_p's
uncertainty) and the statistical uncertainty of a median over its runs,
1.2533 (p84 - p16) / 2 / sqrt(n_runs) [N], in quadrature. Two tests, either of
which contradicts the curve: (a) per bin and direction, at Bonferroni's threshold for
their number (two-sided 5 % over the family, so that a consistent fit is not flagged
by chance); (b) the mean offset over the bins at 1.96, with the curve's band and the
gains' systematic taken as fully correlated between bins (their mean half width, an
upper bound of the mean's uncertainty) and the bins' statistical errors as
independent: a curve off by the same amount at every speed fails (b) long before any
single bin fails (a). Where (b) fails, every bin off in the mean's direction by more
than its own standard uncertainty (z beyond 1) counts as contradicted. The checks are recorded in ``fit.trust.end_stop_gains`` and
``fit.trust.friction_map`` of params.json (docs/contracts.md).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

from pipeline.calibrate.friction_curve import (
    FRICTION_PARAMETERS,
    covariance_from_stderr,
    friction_curve,
    friction_gradient,
)

#: Two-sided 95 % normal quantile [-].
Z_95 = 1.959963984540054
#: The pressure gains the end stops measure.
GAINS = ("g_pa", "g_pb")
#: A friction parameter is flagged by a contradicted bin when its own term of the
#: curve's uncertainty there, |dF/dtheta| sigma_theta, is at least this share of the
#: band's standard uncertainty [-].
MATERIAL_SHARE = 0.1
#: Efficiency of the median against the mean for normal data: se(median) = 1.2533 s/sqrt(n).
MEDIAN_SE_FACTOR = math.sqrt(math.pi / 2.0)


def end_stop_reference(runs) -> dict | None:
    """The end-stop gains of ``runs`` with their uncertainties, and the friction map read
    with them; None without a run whose force channel gives both stops.

    Returns
    -------
    dict or None
        ``gains``: ``g_pa``, ``g_pb``, ``se_g_pa``, ``se_g_pb`` [-], ``stop_offset_n``
        [N], ``m_p``, ``se_m_p`` [kg] (:func:`force_outputs.checks_correction`); ``map``: the friction map
        (:func:`friction_map.friction_map`, ``gains`` = ``end-stop``); ``n_runs``.
    """
    from pipeline.calibrate.force_outputs import checks_correction
    from pipeline.identify.end_stops import force_checks
    from pipeline.identify.friction_map import friction_map

    checks = force_checks(runs)
    if not checks["runs"]:
        return None
    gains = checks_correction(checks)
    return {
        "gains": gains,
        "map": friction_map(runs, {"end-stop": gains}),
        "n_runs": len(checks["runs"]),
    }


def gain_check(trust, names, values, stderr, gains: dict) -> dict:
    """Each free pressure gain against its end-stop measurement (``trust`` in place).

    Parameters
    ----------
    trust : trust.Trust
    names, values, stderr : sequence
        The fit's free parameters, their values and standard errors [their units].
    gains : dict
        ``g_pa``, ``g_pb``, ``se_g_pa``, ``se_g_pb`` [-] (:func:`end_stop_reference`).

    Returns
    -------
    dict
        Per checked gain: ``fitted``, ``se_fitted``, ``measured``, ``se_measured`` [-],
        ``z``, ``contradicted``; and ``z_crit``.
    """
    names = list(names)
    out = {"z_crit": Z_95, "gains": {}}
    for g in GAINS:
        if g not in names or gains.get(f"se_{g}") is None:
            continue
        i = names.index(g)
        v, se_v = float(values[i]), float(stderr[i])
        m, se_m = float(gains[g]), float(gains[f"se_{g}"])
        se = math.hypot(se_v if math.isfinite(se_v) else 0.0, se_m)
        z = (v - m) / se if se > 0 else math.inf
        bad = bool(abs(z) > Z_95)
        out["gains"][g] = {
            "fitted": v, "se_fitted": se_v, "measured": m, "se_measured": se_m,
            "z": float(z), "contradicted": bad,
        }
        if not bad:
            continue
        trust.contradict(
            g,
            f"the force sensor at the settled end stops measures {100 * m:.3g} +- "
            f"{100 * se_m:.2g} % (no model inside), {abs(z):.1f} standard uncertainties "
            f"from the fitted {100 * v:.3g} %: the fit trades this gain against other "
            f"parameters (friction: 1 % of a 6 bar reading is ~19 N on the piston); "
            f"interval widened to cover the measurement",
            cover=(m - Z_95 * se_m, m + Z_95 * se_m),
            method="+end-stop",
        )
    return out


def curve_sigma(names, stderr, ci95) -> np.ndarray:
    """Per free parameter the larger of ``stderr`` and the half width of its ``ci95``
    over 1.96 [parameter units]: a derived quantity's band carries the widening of the
    intervals (subset spread, weight sensitivity, direct checks) as well as the
    standard error."""
    sigma = np.asarray(stderr, dtype=float).copy()
    for i, name in enumerate(names):
        lo, hi = ci95[name]
        half = 0.5 * (hi - lo) / Z_95
        if np.isfinite(half) and half > sigma[i]:
            sigma[i] = half
    return sigma


def _map_stat(row) -> float:
    """Statistical standard uncertainty of a map bin's median over its runs [N]."""
    return MEDIAN_SE_FACTOR * 0.5 * (row["p84_n"] - row["p16_n"]) / math.sqrt(max(row["n_runs"], 1))


def map_check(trust, names, law: dict, sigma, correlation, fmap) -> dict | None:
    """The fitted friction curve against the measured map, bin by bin (``trust`` in place).

    Parameters
    ----------
    trust : trust.Trust
    names : sequence of str
        The fit's free parameters (rows of ``sigma`` and ``correlation``).
    law : dict
        Every parameter of the friction law (:data:`friction_curve.FRICTION_PARAMETERS`)
        at the fit [N, N s/m, m/s, -].
    sigma : sequence of float
        Standard uncertainty per free parameter (:func:`curve_sigma`).
    correlation : ndarray
        The fit's correlation matrix of ``names``.
    fmap : DataFrame
        The friction map (:func:`end_stop_reference`'s ``map``).

    Returns
    -------
    dict or None
        ``gains`` (the map's correction), ``z_crit``, ``rows`` (per bin: ``direction``,
        ``v_m_s`` (the bin's median speed), ``v_lo_m_s``, ``v_hi_m_s`` (its edges)
        [m/s], ``measured_n``, ``se_measured_n``,
        ``fitted_n``, ``se_fitted_n`` [N], ``z``, ``contradicted``), ``contradicted``,
        ``max_offset_n`` (fitted minus measured where |z| is largest) [N] and
        ``flagged`` (parameters set ``identified: false``); None without a map bin.
    """
    names = list(names)
    sel = fmap[fmap["gains"] == "end-stop"] if "gains" in fmap.columns else fmap
    sel = sel[np.isfinite(sel["force_n"])]
    if sel.empty or not any(n in FRICTION_PARAMETERS for n in names):
        return None
    cov = covariance_from_stderr(sigma, correlation)
    speeds = sel["v_median_m_s"].to_numpy(dtype=float)
    curve = friction_curve(law, names, cov, speeds=speeds)
    z_crit = float(norm.ppf(1.0 - 0.025 / len(sel)))
    stat = np.array([_map_stat(b) for _, b in sel.iterrows()])
    rows = []
    for (_, b), c, st in zip(sel.iterrows(), curve, stat, strict=True):
        se_fit = 0.0 if c["lo_n"] is None else (c["hi_n"] - c["lo_n"]) / (2 * Z_95)
        se_m = math.hypot(float(b["sys_n"]), st)  # the module docstring's uncertainty
        se = math.hypot(se_fit, se_m)
        z = (c["force_n"] - b["force_n"]) / se if se > 0 else math.inf
        rows.append({
            "direction": str(b["direction"]), "v_m_s": float(b["v_median_m_s"]),
            "v_lo_m_s": float(b["v_lo_m_s"]), "v_hi_m_s": float(b["v_hi_m_s"]),
            "measured_n": float(b["force_n"]), "se_measured_n": se_m,
            "fitted_n": float(c["force_n"]), "se_fitted_n": se_fit,
            "z": float(z), "contradicted": bool(abs(z) > z_crit),
        })
    worst = max(rows, key=lambda r: abs(r["z"]))
    d = np.array([r["fitted_n"] - r["measured_n"] for r in rows])
    # the mean offset over the bins: the curve's and the gains' errors taken as fully
    # correlated between bins (they do not average out: an upper bound of the variance),
    # the bins' statistical errors as independent
    se_mean = math.sqrt(
        np.mean([r["se_fitted_n"] for r in rows]) ** 2
        + np.mean(sel["sys_n"].to_numpy(dtype=float)) ** 2
        + float(np.mean(stat**2)) / len(rows)
    )
    z_mean = float(d.mean() / se_mean) if se_mean > 0 else math.inf
    offset_bad = abs(z_mean) > Z_95
    if offset_bad:  # a bin off in the mean's direction by more than its own standard
        for r in rows:  # uncertainty is part of the contradiction
            r["contradicted"] = r["contradicted"] or bool(r["z"] * np.sign(z_mean) > 1.0)
    record = {
        "gains": "end-stop", "z_crit": z_crit, "rows": rows,
        "mean_offset_n": float(d.mean()), "se_mean_offset_n": se_mean, "z_mean": z_mean,
        "contradicted": offset_bad or any(r["contradicted"] for r in rows),
        "max_offset_n": worst["fitted_n"] - worst["measured_n"],
        "flagged": [],
    }
    if not record["contradicted"]:
        return record
    bad = [r for r in rows if r["contradicted"]]
    offsets = np.array([r["fitted_n"] - r["measured_n"] for r in bad])
    v_bad = sorted({round(r["v_m_s"], 3) for r in bad})
    for i, name in enumerate(names):
        if name not in FRICTION_PARAMETERS or name not in trust.identified:
            continue
        # material: its own share of the curve's uncertainty at a contradicted speed,
        # |dF/dtheta| sigma_theta, is at least MATERIAL_SHARE of the band's sigma there
        share = [
            abs(friction_gradient(r["v_m_s"], law).get(name, 0.0)) * float(sigma[i])
            >= MATERIAL_SHARE * r["se_fitted_n"]
            for r in bad
        ]
        if not any(share):
            continue  # the curve hardly depends on it at the contradicted speeds
        record["flagged"].append(name)
        trust.contradict(
            name,
            f"the fitted friction curve is {offsets.min():+.1f} to {offsets.max():+.1f} N "
            f"off the friction measured without the model (end-stop gains) in "
            f"{len(bad)} of {len(rows)} speed bins ({v_bad[0]:g}-{v_bad[-1]:g} m/s; mean "
            f"offset {d.mean():+.1f} +- {se_mean:.1f} N, z = {z_mean:.1f}; per bin |z| up "
            f"to {max(abs(r['z']) for r in bad):.1f} against {z_crit:.2f}): "
            f"the friction law's parameters compensate for others; friction_curve's "
            f"band is widened to cover the map there"
        )
    return record


def widen_curve(rows: list[dict], record: dict | None) -> list[dict]:
    """``friction_curve`` rows with their band widened to cover the measured map where
    :func:`map_check` found it contradicted, or where a bin on its own lies further from
    the curve than 1.96 combined standard uncertainties (each row gets ``map_widened``).

    At a curve speed within such a bin's edges, ``lo_n`` and ``hi_n`` [N]
    extend to the bin's measured force -+ 1.96 of its standard uncertainty (both
    directions where both were contradicted).
    """
    out = [dict(r, map_widened=False) for r in rows]
    if not record:
        return out
    # a bin that is part of the contradiction, or that on its own lies outside the
    # combined 95 % interval (the band claims a friction the measurement excludes)
    bad = [r for r in record["rows"] if r["contradicted"] or abs(r["z"]) > Z_95]
    for row in out:
        v = row["v_m_s"]
        near = [b for b in bad if b["v_lo_m_s"] <= v < b["v_hi_m_s"]]
        if not near or row["lo_n"] is None:
            continue
        lo = min(b["measured_n"] - Z_95 * b["se_measured_n"] for b in near)
        hi = max(b["measured_n"] + Z_95 * b["se_measured_n"] for b in near)
        row["lo_n"], row["hi_n"] = min(row["lo_n"], lo), max(row["hi_n"], hi)
        row["map_widened"] = True
    return out
