"""Direct identification from the force sensor: what the bench's force channel tells alone.

Measured on the sample campaign (docs/calibration.md, "The force sensor"), the sensor
between the rod and the load reads:

- at an end stop, settled: the pneumatic force (p_a - p_amb) A_a - (p_b - p_amb) A_b
  (the stops act on the load side, so their reaction goes through the sensor);
- in free motion: the load's inertia M du/dt, M = load_mass_kg (the piston and rod's
  own mass m_p and the friction act on the cylinder side);
- no offset at zero force beyond its +-1.5 N accuracy.

So the settled stop samples give the pressure-sensor gains against an absolute force,
the free-motion samples the load's mass (a check of the metadata) and, with the
pressures, the piston mass. These are data analysis, not fit code: each function
takes a run (``pipeline.ingest.run.Run``: table in SI, absolute pressures) and returns
numbers, which the fit's parameters can be checked against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.identify.kinematics import (
    WINDOW,
    as_acceleration,
    as_rate,
    near_events,
    rate,
    sample_period,
    valve_switches,
    velocity_acceleration,
)

#: A settled stop: within this distance of the stop [m] (displacement noise ~2.4 um) ...
STOP_TOL = 2e-5
#: ... for this many samples on either side (20 ms: the impact has rung out).
STOP_HALF_WIDTH = 20
#: pneumatic force into the stop above which a settled stop sample enters the gains [N]
INTO_STOP_MARGIN_N = 50.0
#: A stop sample enters the gains only where each chamber's force (p - p_amb) A changes
#: by less than this rate [N/s], the slope of a straight line over ``RATE_WINDOW``
#: samples: a pressure sensor lagging the force sensor by tau reads tau dp/dt low, so
#: at most RATE_MAX_N_S tau per quasi-static sample, 1.5 N (the force sensor's
#: accuracy) at tau = 1.5 ms, and the filling and the emptying chamber's errors have
#: opposite signs. On the structural generator a lag of 1 / 2 / 5 ms leaves the gains
#: 0.003 / 0.005 / 0.013 % off (0.44 % over every stop sample at 1 ms). Tighter limits
#: leave too few samples at the extended stop, whose dwell is short (10 on one sample
#: run at 500 N/s, 66 at 1000).
RATE_MAX_N_S = 1000.0
#: Window of the rate's straight-line fit [samples at 1 kHz]: 101 ms, over which the
#: bench's pressure noise (~440 Pa, ~1.3 N on a chamber's area) leaves ~5 N/s of slope
#: noise, far below the limit.
RATE_WINDOW = 101
#: Free motion: at least this far from either stop over the whole filter window [m]
#: (40 times the displacement noise: no sample of the window touches a stop, whose
#: reaction would enter the smoothed balance).
STOP_CLEARANCE = 1e-4
#: Below this speed the seals may stick (Stribeck region, stall): not free motion [m/s].
V_MIN = 0.02
#: Samples this close to a valve switch are left out [samples]: the filter's half width
#: plus 10 ms. A Val1 switch in mid-stroke (tank at its setting) swings p_a within a
#: few ms; there the balance is only as good as the relative timing of the channels.
SWITCH_HALF_WIDTH = WINDOW // 2 + 10


@dataclass(frozen=True)
class Geometry:
    """Piston areas of a run [m^2] and its stroke [m] (from the run's metadata)."""

    area_a: float
    area_b: float
    area_r: float
    stroke: float

    @classmethod
    def of(cls, meta) -> Geometry:
        """Areas of the bore/rod in ``meta`` (``bore_mm``, ``rod_mm``, ``stroke_mm``)."""
        from pipeline.model import OperatingPoint

        op = OperatingPoint.from_meta(meta)
        return cls(op.area_a, op.area_b, op.area_r, float(meta.stroke_m))


def corrected_gauge(p_read: np.ndarray, p_amb: float, gain: float = 0.0) -> np.ndarray:
    """True gauge pressure from a reading with gain error ``gain`` [Pa].

    The model's sensor law (docs/model.md): reading - p_amb = (1 + g) (p - p_amb).
    """
    return (np.asarray(p_read, dtype=float) - p_amb) / (1.0 + gain)


def pneumatic_force(run, g_pa: float = 0.0, g_pb: float = 0.0, stop_offset_n: float = 0.0) -> np.ndarray:
    """Net pneumatic force on the piston, p_a A_a - p_b A_b - p_amb A_r [N].

    With A_a = A_b + A_r this is (p_a - p_amb) A_a - (p_b - p_amb) A_b: the model's
    ``F_pneu`` (physics.rhs), from the readings corrected by the gains ``g_pa, g_pb``,
    plus ``stop_offset_n`` [N], the readings' combined zero offset that the end stops
    measure (:func:`end_stop_gains`; it carries the force sensor's offset too, so that
    this force minus the force reading is offset-free).
    """
    geo = Geometry.of(run.meta)
    p_amb = float(run.meta.ambient_pressure_pa)
    d = run.data
    return (
        corrected_gauge(d["p_a"].to_numpy(), p_amb, g_pa) * geo.area_a
        - corrected_gauge(d["p_b"].to_numpy(), p_amb, g_pb) * geo.area_b
        + stop_offset_n
    )


def offset_force_n(geo: Geometry, g_pa: float, g_pb: float, o_pa: float, o_pb: float) -> float:
    """The pressure sensors' zero offsets ``o_pa``, ``o_pb`` [Pa] (the model's sensor law,
    reading - p_amb = (1 + g) (p - p_amb) + o) as the force to add to
    :func:`pneumatic_force` of gain-corrected readings [N]: -(A_a o_pa / (1 + g_pa) -
    A_b o_pb / (1 + g_pb)), what ``stop_offset_n`` is for the end stops' readings."""
    return -(geo.area_a * o_pa / (1.0 + g_pa) - geo.area_b * o_pb / (1.0 + g_pb))


def stop_masks(x: np.ndarray, stroke: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples settled at the retracted (x = 0) and at the extended (x = stroke) stop."""
    x = np.asarray(x, dtype=float)
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    w = 2 * STOP_HALF_WIDTH + 1
    ok = np.isfinite(x)
    xs = np.where(ok, x, np.nan)
    retracted = ok & (maximum_filter1d(np.nan_to_num(xs, nan=1.0), w) < STOP_TOL)
    extended = ok & (minimum_filter1d(np.nan_to_num(xs, nan=0.0), w) > stroke - STOP_TOL)
    return retracted, extended


def free_motion_mask(run, v: np.ndarray) -> np.ndarray:
    """Samples in free motion: clear of both stops and of valve switches over the filter
    window, moving faster than :data:`V_MIN`, every channel finite."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    d = run.data
    geo = Geometry.of(run.meta)
    x = d["x"].to_numpy(dtype=float)
    finite = np.isfinite(x) & np.isfinite(d["force"].to_numpy(dtype=float))
    finite &= np.isfinite(d["p_a"].to_numpy(dtype=float)) & np.isfinite(d["p_b"].to_numpy())
    half = WINDOW // 2
    lo = minimum_filter1d(np.nan_to_num(x, nan=0.0), 2 * half + 1)
    hi = maximum_filter1d(np.nan_to_num(x, nan=geo.stroke), 2 * half + 1)
    clear = (lo > STOP_CLEARANCE) & (hi < geo.stroke - STOP_CLEARANCE)
    calm = ~near_events(valve_switches(d), SWITCH_HALF_WIDTH)
    gappy = near_events(~finite, half)
    return clear & calm & ~gappy & (np.abs(v) > V_MIN)


def force_residual_mask(run) -> np.ndarray:
    """Samples where the fit compares the force channel: settled at a stop, or in free motion.

    These carry what the sensor measures and the model represents: at a stop the
    pneumatic force (the pressure gains against an absolute force), in free motion
    the load's inertia and, through the pressures, friction. Left out are the
    impacts at the stops (the bench's load rings for milliseconds, the model's stop
    is inelastic: tens to hundreds of N within a few samples), the valve-switch
    transients and the slow creep and stick phases of a stall, where a timing error
    of a millisecond is worth hundreds of N. On ps6_pb1.0_vt4 with the fitted
    parameters of the main branch these 6 % of the samples held 60 % of the force
    residual's sum of squares.
    """
    d = run.data
    t = d["t"].to_numpy(dtype=float)
    x = d["x"].to_numpy(dtype=float)
    v, _a = velocity_acceleration(t, np.nan_to_num(x))
    retracted, extended = stop_masks(x, Geometry.of(run.meta).stroke)
    settled = (retracted | extended) & ~near_events(valve_switches(d), SWITCH_HALF_WIDTH)
    return settled | free_motion_mask(run, v)


def quasi_static(force_n: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Samples where a chamber's force ``force_n`` [N] changes slower than
    :data:`RATE_MAX_N_S`: the slope of a straight line over :data:`RATE_WINDOW` samples
    (Savitzky-Golay, order 1), ``t`` the sample times [s]. NaN samples are not."""
    from scipy.signal import savgol_filter

    finite = np.isfinite(force_n)
    if finite.sum() <= RATE_WINDOW:
        return np.zeros(force_n.shape, dtype=bool)
    rate = savgol_filter(
        np.where(finite, force_n, 0.0), RATE_WINDOW, 1, deriv=1, delta=sample_period(t),
        mode="interp",
    )
    return finite & ~near_events(~finite, RATE_WINDOW // 2) & (np.abs(rate) < RATE_MAX_N_S)


def _stop_masks(run):
    """The settled stop samples of one run whose pneumatic force (readings as logged)
    pushes into the stop by more than :data:`INTO_STOP_MARGIN_N`, every channel finite:
    (p_a,read - p_amb) A_a, (p_b,read - p_amb) A_b, the force reading [N], that mask
    and the masks of the retracted and the extended stop (full-length arrays)."""
    d = run.data
    geo = Geometry.of(run.meta)
    p_amb = float(run.meta.ambient_pressure_pa)
    ret, ext = stop_masks(d["x"].to_numpy(dtype=float), geo.stroke)
    force = d["force"].to_numpy(dtype=float)
    if not np.isfinite(force).any():
        raise ValueError(f"{run.meta.run_id}: no force channel")
    pa = corrected_gauge(d["p_a"].to_numpy(), p_amb) * geo.area_a
    pb = corrected_gauge(d["p_b"].to_numpy(), p_amb) * geo.area_b
    f_read = pa - pb
    into = (ret & (f_read < -INTO_STOP_MARGIN_N)) | (ext & (f_read > INTO_STOP_MARGIN_N))
    return pa, pb, force, into & np.isfinite(force) & np.isfinite(pa) & np.isfinite(pb), ret, ext


def stop_samples(run) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The settled end-stop samples of one run that :func:`end_stop_gains` fits.

    Every settled stop sample whose pneumatic force (readings as logged) pushes into
    the stop by more than :data:`INTO_STOP_MARGIN_N`: pulled away by less than the
    break-away force, static friction holds the piston and shares the force (the
    model's stick state reads 0 there); the margin keeps the few-percent gains from
    deciding. Of those, the quasi-static ones only (:func:`quasi_static`, each
    chamber's force): while a chamber fills or empties at the stop, a pressure sensor
    that lags the force sensor by 1 ms reads up to ~10 kPa off, which a fit over all
    stop samples takes for a gain error (0.94 % for a true 0.5 %, tested).

    Returns
    -------
    tuple of ndarray
        (p_a,read - p_amb) A_a, (p_b,read - p_amb) A_b, the force reading [N], and the
        masks of those samples at the retracted and at the extended stop.

    Raises
    ------
    ValueError
        No force channel, or too few settled samples at both stops (the run named).
    """
    pa, pb, force, m, ret, ext = _stop_masks(run)
    t = run.data["t"].to_numpy(dtype=float)
    m = m & quasi_static(pa, t) & quasi_static(pb, t)
    if m.sum() < 10 or not ret[m].any() or not ext[m].any():
        raise ValueError(
            f"{run.meta.run_id}: too few settled, quasi-static samples at both end stops"
        )
    return pa[m], pb[m], force[m], ret[m], ext[m]


def lag_samples(run, gains: dict) -> tuple[np.ndarray, np.ndarray]:
    """What the force sensor reads beyond the pneumatic force at the settled stops, and
    the rate of that force, for :func:`pressure_lag`.

    Every settled stop sample pushing into the stop (:func:`stop_samples` without the
    quasi-static limit: the filling and emptying ones carry the lag). ``gains``: the
    pooled end-stop fit (``g_pa``, ``g_pb`` [-], ``stop_offset_n`` [N]).

    Returns
    -------
    (ndarray, ndarray)
        F_sensor - F_pneu [N] (F_pneu read with ``gains``, :func:`pneumatic_force`; through
        the rate's own filter, :func:`~pipeline.identify.kinematics.as_rate`), and
        dF_pneu/dt [N/s] (Savitzky-Golay, the kinematics' window), at those samples.
    """
    _pa, _pb, force, m, _ret, _ext = _stop_masks(run)
    t = run.data["t"].to_numpy(dtype=float)
    f_p = pneumatic_force(run, gains["g_pa"], gains["g_pb"], gains["stop_offset_n"])
    dfdt = rate(t, f_p)
    m = m & ~near_events(~np.isfinite(f_p) | ~np.isfinite(force), WINDOW // 2)
    return as_rate(t, force - f_p)[m], dfdt[m]


def pressure_lag(runs, gains: dict) -> dict | None:
    """The pressure sensors' lag behind the force sensor, from the settled end stops.

    At a settled stop the force sensor reads the pneumatic force. A pressure reading
    that lags by tau (first order) reads about tau dp/dt low, so there
    F_sensor - F_pneu = tau dF_pneu/dt + noise: tau by least squares through the
    origin over every run's stop samples (:func:`lag_samples`), one lag for both
    pressure sensors. tau < 0 means the force sensor lags the pressures. While a
    chamber fills or empties at a stop dF_pneu/dt reaches 1e5-1e6 N/s, so a lag of
    0.1 ms shows as 10-100 N. The friction map corrects the readings with it
    (:func:`friction_map.friction_balance`).

    Returns
    -------
    dict or None
        ``lag_s`` tau [s] and its standard uncertainty ``se_lag_s`` [s]: the least
        squares' error and the half 16-84 % spread of the runs' own lags, in quadrature
        (neighbouring samples are correlated, so the first alone is a lower bound);
        ``runs_p16_s``, ``runs_p84_s`` [s], ``n`` samples, ``n_runs``. None without a
        run whose stops give samples with a rate.
    """
    per_run, resid_all, rate_all = [], [], []
    for run in runs:
        try:
            resid, rate = lag_samples(run, gains)
        except ValueError:
            continue
        if resid.size < 10 or not np.any(rate):
            continue
        per_run.append(float(rate @ resid / (rate @ rate)))
        resid_all.append(resid)
        rate_all.append(rate)
    if not per_run:
        return None
    resid, rate = np.concatenate(resid_all), np.concatenate(rate_all)
    lag = float(rate @ resid / (rate @ rate))
    e = resid - lag * rate
    se_ls = float(np.sqrt(e @ e / max(resid.size - 1, 1) / (rate @ rate)))
    p16, p84 = (float(np.percentile(per_run, q)) for q in (16, 84))
    return {
        "lag_s": lag,
        "se_lag_s": float(np.hypot(se_ls, 0.5 * (p84 - p16))),
        "runs_p16_s": p16,
        "runs_p84_s": p84,
        "n": int(resid.size),
        "n_runs": len(per_run),
    }


def _stop_fit(pa, pb, force) -> tuple[dict, np.ndarray]:
    """F = c_a pa - c_b pb + F_0 by least squares: (gains, offset, their errors and the
    residual RMS; the residuals [N])."""
    # the intercept: the zero offsets of the pressure sensors (on their areas) and of
    # the force sensor, combined; without it they would be read as gain errors
    design = np.column_stack([pa, -pb, np.ones(pa.size)])
    coef, *_ = np.linalg.lstsq(design, force, rcond=None)
    resid = force - design @ coef
    dof = max(pa.size - 3, 1)
    cov = np.linalg.pinv(design.T @ design) * float(resid @ resid) / dof
    gains = 1.0 / coef[:2] - 1.0
    se = np.sqrt(np.diag(cov))[:2] / coef[:2] ** 2  # d(1/c - 1)/dc = -1/c^2
    return {
        "g_pa": float(gains[0]),
        "g_pb": float(gains[1]),
        "se_g_pa": float(se[0]),
        "se_g_pb": float(se[1]),
        "stop_offset_n": float(coef[2]),
        "se_stop_offset_n": float(np.sqrt(cov[2, 2])),
        "rms_n": float(np.sqrt(np.mean(resid**2))),
    }, resid


def end_stop_gains(run) -> dict:
    """Pressure-sensor gains g_pa, g_pb from the force at the settled end stops.

    Least squares over the samples of :func:`stop_samples` of
    F = (p_a,read - p_amb) A_a / (1 + g_pa) - (p_b,read - p_amb) A_b / (1 + g_pb) + F_0,
    F_0 the combined zero offset of the readings (the pressure sensors' offsets on their
    areas and the force sensor's; an offset left out would be read as a gain error):
    both stops together (at each stop the exhausting chamber still holds pressure, so
    both chambers enter; the two stops make the problem well conditioned). One run
    has one supply pressure; where its stop pressures barely vary, the gains and F_0
    are hard to tell apart, and :func:`pooled_end_stop_gains` (every run, several
    supply pressures) separates them.

    Returns
    -------
    dict
        ``g_pa``, ``g_pb`` [-], their standard errors ``se_g_pa``, ``se_g_pb`` [-],
        ``stop_offset_n`` F_0 and its standard error ``se_stop_offset_n`` [N]
        (least squares with the residual RMS; samples are autocorrelated, so these
        are lower bounds), ``rms_n`` residual RMS [N], ``mean_retracted_n``,
        ``mean_extended_n`` mean residual at each stop [N] (a force that the stop
        holds besides the pressures, e.g. seal friction, would show here),
        ``abs_force_n`` median |F| of the samples [N], ``n``.
    """
    pa, pb, force, ret, ext = stop_samples(run)
    fit, resid = _stop_fit(pa, pb, force)
    return {
        **fit,
        "mean_retracted_n": float(resid[ret].mean()),
        "mean_extended_n": float(resid[ext].mean()),
        "abs_force_n": float(np.median(np.abs(force))),
        "n": int(pa.size),
    }


def pooled_end_stop_gains(runs) -> dict | None:
    """:func:`end_stop_gains` over the stop samples of every run at once.

    The sensors are the campaign's, and runs at several supply pressures give the stop
    pressures the spread that separates the gains from the zero offset F_0. Runs
    without usable stops are left out; None if none is left.

    Returns
    -------
    dict or None
        ``g_pa``, ``g_pb``, ``se_g_pa``, ``se_g_pb`` [-], ``stop_offset_n``,
        ``se_stop_offset_n``, ``rms_n`` [N], ``n`` samples, ``n_runs``.
    """
    parts = []
    for run in runs:
        try:
            parts.append(stop_samples(run)[:3])
        except ValueError:
            continue
    if not parts:
        return None
    pa, pb, force = (np.concatenate([p[k] for p in parts]) for k in range(3))
    fit, _ = _stop_fit(pa, pb, force)
    return {
        **fit,
        "n": int(pa.size),
        "n_runs": len(parts),
    }


def motion_inertia(run, g_pa: float = 0.0, g_pb: float = 0.0, stop_offset_n: float = 0.0) -> dict:
    """The load's mass and the piston's from the free-motion samples.

    Two least-squares fits on the signals through the acceleration's own filter
    (:func:`pipeline.identify.kinematics.as_acceleration`):

    - load: F_sensor = M a + F_0, i.e. the sensor reads the load's inertia; M is
      compared with the metadata's ``load_mass_kg``, F_0 is the sensor's offset;
    - piston: F_pneu - F_sensor = m_p a + sgn(u) (c_d + k_d |u|) with a Coulomb
      level c_d and slope k_d per stroke direction d (friction near-linear in speed
      over 0.02-0.5 m/s) and one m_p, the mass between the pressures and the sensor.

    Parameters
    ----------
    run : Run
    g_pa, g_pb : float
        Pressure gains to correct the readings with [-] (e.g. :func:`end_stop_gains`).
    stop_offset_n : float
        The readings' combined zero offset [N] (:func:`end_stop_gains`).

    Returns
    -------
    dict
        ``load_mass_kg`` [kg], ``offset_n`` [N], ``rms_load_n`` [N], ``m_p_kg`` [kg],
        ``rms_piston_n`` [N], their standard errors ``se_m_p_kg``, ``se_load_mass_kg``
        [kg] (least squares, the residuals' variance times the filter window), ``n``
        samples.
    """
    d = run.data
    t = d["t"].to_numpy(dtype=float)
    x = d["x"].to_numpy(dtype=float)
    v, a = velocity_acceleration(t, np.nan_to_num(x))
    m = free_motion_mask(run, v)
    if m.sum() < 100:
        raise ValueError(f"{run.meta.run_id}: too few free-motion samples ({int(m.sum())})")
    f_s = as_acceleration(t, d["force"].to_numpy(dtype=float))
    f_p = as_acceleration(t, pneumatic_force(run, g_pa, g_pb, stop_offset_n))
    design = np.column_stack([a[m], np.ones(m.sum())])
    (mass, offset), *_ = np.linalg.lstsq(design, f_s[m], rcond=None)
    r_load = f_s[m] - design @ (mass, offset)
    ext = (v[m] > 0).astype(float)
    ret = 1.0 - ext
    speed = np.abs(v[m])
    sgn = np.sign(v[m])
    design_p = np.column_stack([a[m], sgn * ext, sgn * ext * speed, sgn * ret, sgn * ret * speed])
    coef, *_ = np.linalg.lstsq(design_p, (f_p - f_s)[m], rcond=None)
    r_p = (f_p - f_s)[m] - design_p @ coef
    # least-squares errors, inflated by the filter window: neighbouring smoothed
    # samples are not independent (WINDOW samples carry about one sample's information)
    var_p = float(r_p @ r_p) / max(r_p.size - design_p.shape[1], 1) * WINDOW
    var_l = float(r_load @ r_load) / max(r_load.size - 2, 1) * WINDOW
    se_m_p = float(np.sqrt(np.linalg.pinv(design_p.T @ design_p)[0, 0] * var_p))
    se_load = float(np.sqrt(np.linalg.pinv(design.T @ design)[0, 0] * var_l))
    return {
        "load_mass_kg": float(mass),
        "offset_n": float(offset),
        "rms_load_n": float(np.sqrt(np.mean(r_load**2))),
        "m_p_kg": float(coef[0]),
        "se_m_p_kg": se_m_p,
        "se_load_mass_kg": se_load,
        "rms_piston_n": float(np.sqrt(np.mean(r_p**2))),
        "n": int(m.sum()),
    }


def force_checks(runs) -> dict:
    """:func:`end_stop_gains` and :func:`motion_inertia` over a campaign.

    Per run, then the campaign's median and 16/84 % percentiles of each number; the
    inertia uses each run's own end-stop gains. Runs where a step fails are listed
    in ``failed`` with the reason and left out.

    Returns
    -------
    dict
        ``runs``: one dict per run (``run_id``, the numbers of both functions,
        ``load_mass_meta_kg``); ``summary``: name -> {``median``, ``p16``, ``p84``};
        ``failed``: list of messages; ``pooled``: :func:`pooled_end_stop_gains` of the
        runs (None without a run); ``pressure_lag``: :func:`pressure_lag` with those
        gains (None without them).
    """
    rows, failed = [], []
    for run in runs:
        try:
            gains = end_stop_gains(run)
            inertia = motion_inertia(run, gains["g_pa"], gains["g_pb"], gains["stop_offset_n"])
        except ValueError as exc:
            failed.append(str(exc))
            continue
        rows.append(
            {
                "run_id": run.meta.run_id,
                **{k: v for k, v in gains.items() if k != "n"},
                "n_stop": gains["n"],
                **{k: v for k, v in inertia.items() if k != "n"},
                "n_motion": inertia["n"],
                "load_mass_meta_kg": float(run.meta.load_mass_kg),
            }
        )
    summary = {}
    if rows:
        for key in ("g_pa", "g_pb", "stop_offset_n", "load_mass_kg", "offset_n", "m_p_kg",
                    "rms_n", "abs_force_n"):
            vals = np.array([r[key] for r in rows])
            summary[key] = {
                "median": float(np.median(vals)),
                "p16": float(np.percentile(vals, 16)),
                "p84": float(np.percentile(vals, 84)),
            }
    pooled = pooled_end_stop_gains(runs) if rows else None
    return {"runs": rows, "summary": summary, "failed": failed, "pooled": pooled,
            "pressure_lag": pressure_lag(runs, pooled) if pooled else None}
