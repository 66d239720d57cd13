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

from pipeline.calibrate.kinematics import (
    WINDOW,
    near_events,
    smooth,
    valve_switches,
    velocity_acceleration,
)

#: A settled stop: within this distance of the stop [m] (displacement noise ~2.4 um) ...
STOP_TOL = 2e-5
#: ... for this many samples on either side (20 ms: the impact has rung out).
STOP_HALF_WIDTH = 20
#: pneumatic force into the stop above which a settled stop sample enters the gains [N]
INTO_STOP_MARGIN_N = 50.0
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


def pneumatic_force(run, g_pa: float = 0.0, g_pb: float = 0.0) -> np.ndarray:
    """Net pneumatic force on the piston, p_a A_a - p_b A_b - p_amb A_r [N].

    With A_a = A_b + A_r this is (p_a - p_amb) A_a - (p_b - p_amb) A_b: the model's
    ``F_pneu`` (physics.rhs), from the readings corrected by the gains ``g_pa, g_pb``.
    """
    geo = Geometry.of(run.meta)
    p_amb = float(run.meta.ambient_pressure_pa)
    d = run.data
    return (
        corrected_gauge(d["p_a"].to_numpy(), p_amb, g_pa) * geo.area_a
        - corrected_gauge(d["p_b"].to_numpy(), p_amb, g_pb) * geo.area_b
    )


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


def end_stop_gains(run) -> dict:
    """Pressure-sensor gains g_pa, g_pb from the force at the settled end stops.

    Least squares over every settled stop sample whose pneumatic force pushes into the
    stop by more than :data:`INTO_STOP_MARGIN_N` of
    F = (p_a,read - p_amb) A_a / (1 + g_pa) - (p_b,read - p_amb) A_b / (1 + g_pb):
    both stops together (at each stop the exhausting chamber still holds pressure, so
    both chambers enter; the two stops make the problem well conditioned).

    Returns
    -------
    dict
        ``g_pa``, ``g_pb`` [-], their standard errors ``se_g_pa``, ``se_g_pb`` [-]
        (least squares with the residual RMS; samples are autocorrelated, so these
        are lower bounds), ``rms_n`` residual RMS [N], ``mean_retracted_n``,
        ``mean_extended_n`` mean residual at each stop [N] (a force that the stop
        holds besides the pressures, e.g. seal friction, would show here),
        ``abs_force_n`` median |F| of the samples [N], ``n``.
    """
    d = run.data
    geo = Geometry.of(run.meta)
    p_amb = float(run.meta.ambient_pressure_pa)
    ret, ext = stop_masks(d["x"].to_numpy(dtype=float), geo.stroke)
    force = d["force"].to_numpy(dtype=float)
    pa = corrected_gauge(d["p_a"].to_numpy(), p_amb) * geo.area_a
    pb = corrected_gauge(d["p_b"].to_numpy(), p_amb) * geo.area_b
    # only where the pressures push the piston into the stop: pulled away by less than
    # the break-away force, static friction holds it and shares the force (the model's
    # stick state reads 0 there); the margin keeps the few-percent gains from deciding
    f_read = pa - pb
    into = (ret & (f_read < -INTO_STOP_MARGIN_N)) | (ext & (f_read > INTO_STOP_MARGIN_N))
    m = into & np.isfinite(force) & np.isfinite(pa) & np.isfinite(pb)
    if not np.isfinite(force).any():
        raise ValueError(f"{run.meta.run_id}: no force channel")
    if m.sum() < 10 or not ret[m].any() or not ext[m].any():
        raise ValueError(f"{run.meta.run_id}: too few settled samples at both end stops")
    design = np.column_stack([pa[m], -pb[m]])
    coef, *_ = np.linalg.lstsq(design, force[m], rcond=None)
    resid = force[m] - design @ coef
    dof = max(int(m.sum()) - 2, 1)
    cov = np.linalg.inv(design.T @ design) * float(resid @ resid) / dof
    gains = 1.0 / coef - 1.0
    se = np.sqrt(np.diag(cov)) / coef**2  # d(1/c - 1)/dc = -1/c^2
    return {
        "g_pa": float(gains[0]),
        "g_pb": float(gains[1]),
        "se_g_pa": float(se[0]),
        "se_g_pb": float(se[1]),
        "rms_n": float(np.sqrt(np.mean(resid**2))),
        "mean_retracted_n": float(resid[ret[m]].mean()),
        "mean_extended_n": float(resid[ext[m]].mean()),
        "abs_force_n": float(np.median(np.abs(force[m]))),
        "n": int(m.sum()),
    }


def motion_inertia(run, g_pa: float = 0.0, g_pb: float = 0.0) -> dict:
    """The load's mass and the piston's from the free-motion samples.

    Two least-squares fits on the smoothed signals (:mod:`pipeline.calibrate.kinematics`):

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

    Returns
    -------
    dict
        ``load_mass_kg`` [kg], ``offset_n`` [N], ``rms_load_n`` [N], ``m_p_kg`` [kg],
        ``rms_piston_n`` [N], ``n`` samples.
    """
    d = run.data
    t = d["t"].to_numpy(dtype=float)
    x = d["x"].to_numpy(dtype=float)
    v, a = velocity_acceleration(t, np.nan_to_num(x))
    m = free_motion_mask(run, v)
    if m.sum() < 100:
        raise ValueError(f"{run.meta.run_id}: too few free-motion samples ({int(m.sum())})")
    f_s = smooth(np.nan_to_num(d["force"].to_numpy(dtype=float)))
    f_p = smooth(np.nan_to_num(pneumatic_force(run, g_pa, g_pb)))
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
    return {
        "load_mass_kg": float(mass),
        "offset_n": float(offset),
        "rms_load_n": float(np.sqrt(np.mean(r_load**2))),
        "m_p_kg": float(coef[0]),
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
        ``failed``: list of messages.
    """
    rows, failed = [], []
    for run in runs:
        try:
            gains = end_stop_gains(run)
            inertia = motion_inertia(run, gains["g_pa"], gains["g_pb"])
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
        for key in ("g_pa", "g_pb", "load_mass_kg", "offset_n", "m_p_kg", "rms_n", "abs_force_n"):
            vals = np.array([r[key] for r in rows])
            summary[key] = {
                "median": float(np.median(vals)),
                "p16": float(np.percentile(vals, 16)),
                "p84": float(np.percentile(vals, 84)),
            }
    return {"runs": rows, "summary": summary, "failed": failed}
