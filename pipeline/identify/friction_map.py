"""The friction force measured from the bench data, against piston speed: no fit inside.

Force balance of the piston (the model's Eq. 9, docs/model.md), solved for friction:

    F_f = p_a A_a - p_b A_b - p_amb A_r - F_sensor - m_p du/dt

with F_sensor the force sensor (the rod force on the load, which carries the load's
M du/dt: :mod:`pipeline.identify.end_stops`) and m_p the piston and rod mass. Every
term goes through the same Savitzky-Golay filter (:mod:`pipeline.identify.kinematics`:
31 samples, cubic), which is linear, so the smoothed terms obey the same balance.

Samples used: free motion only (:func:`force_checks.free_motion_mask`): no sample of
the filter window within 0.1 mm of a stop (the stop's reaction and the impact would
enter the smoothed balance), at least 25 ms from a valve switch (the filter's half
width plus 10 ms: a Val1 switch in mid-stroke swings p_a within a few ms), faster than 0.02 m/s (below it the seals may stick:
the balance then holds a static friction of any value up to break-away).

The friction *magnitude* sgn(u) F_f (positive = opposing the motion) is binned by
speed per stroke direction. Pressure gains matter: friction is the small difference
of two forces of ~1.5 kN, so a 1 % gain error of a 5 bar reading moves it by ~16 N.
:func:`friction_map` computes the map with the raw readings or with given gains
(from the end stops, :func:`force_checks.end_stop_gains`, or from the fit) and puts
a systematic band ``sys_n`` on every bin from the uncertainty of what it used.

Columns of the map (:data:`MAP_COLUMNS`):

=================  ===========================================================
``gains``          which pressure correction: ``raw``, ``end-stop``, ``fit``
``direction``      ``extend`` (u > 0) or ``retract`` (u < 0)
``v_m_s``          bin centre, speed |u| [m/s]
``v_lo_m_s``       lower bin edge [m/s]
``v_hi_m_s``       upper bin edge [m/s]
``v_median_m_s``   median speed of the samples in the bin [m/s]
``force_n``        median friction magnitude [N]
``p16_n``          16th percentile of the friction magnitude [N]
``p84_n``          84th percentile [N]
``sys_n``          systematic standard uncertainty of the bin's median [N]
``n``              samples in the bin (1 kHz; neighbours are correlated)
``n_runs``         runs contributing
=================  ===========================================================
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline import sensors
from pipeline.atomic import write_csv
from pipeline.identify.end_stops import Geometry, corrected_gauge, free_motion_mask
from pipeline.identify.kinematics import rate, smooth, velocity_acceleration

#: Speed bins [m/s]: 0.05 wide, centred on 0.05, 0.10, ..., 0.50 (so 0.05, 0.1, 0.2
#: and 0.4 m/s are bin centres), plus 0.02-0.025 at the low end.
BIN_EDGES = np.round(np.concatenate(([0.02], np.arange(0.025, 0.526, 0.05))), 6)
#: Fewer samples than this (20 ms of data) make no bin.
MIN_SAMPLES = 20

MAP_COLUMNS = (
    "gains",
    "direction",
    "v_m_s",
    "v_lo_m_s",
    "v_hi_m_s",
    "v_median_m_s",
    "force_n",
    "p16_n",
    "p84_n",
    "sys_n",
    "n",
    "n_runs",
)


def friction_balance(
    run,
    g_pa: float = 0.0,
    g_pb: float = 0.0,
    m_p: float = 0.0,
    se_g_pa: float | None = None,
    se_g_pb: float | None = None,
    se_m_p: float = 0.0,
    stop_offset_n: float = 0.0,
    lag_s: float = 0.0,
    se_lag_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The piston's balance solved for friction at every sample of one run.

    Parameters as :func:`friction_samples`. A pressure lag ``lag_s`` > 0 adds
    lag_s dF_pneu/dt to the pneumatic force (a first-order lag reads tau dp/dt low);
    ``lag_s`` < 0 (the force sensor lags) adds |lag_s| dF_sensor/dt to the force
    reading. Rates by :func:`kinematics.rate`.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        Piston velocity u [m/s] (Savitzky-Golay), the signed friction force F_f [N]
        (the module docstring's balance, every term through the same filter) and its
        systematic standard uncertainty [N]: the pressure terms (gain uncertainty, or
        the sensor accuracy of uncorrected readings; the two sensors independent), the
        force sensor's accuracy, se_m_p |du/dt| and se_lag_s times the lagging force's
        rate, in quadrature.
    """
    d = run.data
    geo = Geometry.of(run.meta)
    p_amb = float(run.meta.ambient_pressure_pa)
    t = d["t"].to_numpy(dtype=float)
    v, a = velocity_acceleration(t, np.nan_to_num(d["x"].to_numpy(dtype=float)))
    pa_raw = np.nan_to_num(corrected_gauge(d["p_a"].to_numpy(), p_amb, g_pa))
    pb_raw = np.nan_to_num(corrected_gauge(d["p_b"].to_numpy(), p_amb, g_pb))
    f_raw = np.nan_to_num(d["force"].to_numpy(dtype=float))
    pa, pb, f_sensor = smooth(pa_raw), smooth(pb_raw), smooth(f_raw)
    f_fric = pa * geo.area_a - pb * geo.area_b + stop_offset_n - f_sensor - m_p * a
    u_lag = 0.0
    if lag_s or se_lag_s:
        lagging = pa_raw * geo.area_a - pb_raw * geo.area_b if lag_s >= 0 else f_raw
        dfdt = rate(t, lagging)
        f_fric += lag_s * dfdt  # p + tau dp/dt, or F_sensor + |tau| dF/dt subtracted
        u_lag = se_lag_s * np.abs(dfdt)
    if se_g_pa is None or se_g_pb is None:
        u_pa = np.full_like(pa, sensors.PRESSURE.accuracy * geo.area_a)
        u_pb = np.full_like(pb, sensors.PRESSURE.accuracy * geo.area_b)
    else:
        u_pa = np.abs(pa) * geo.area_a * se_g_pa
        u_pb = np.abs(pb) * geo.area_b * se_g_pb
    sys_n = np.sqrt(
        u_pa**2 + u_pb**2 + sensors.FORCE.accuracy**2 + (se_m_p * a) ** 2 + u_lag**2
    )
    return v, f_fric, sys_n


def friction_samples(
    run,
    g_pa: float = 0.0,
    g_pb: float = 0.0,
    m_p: float = 0.0,
    se_g_pa: float | None = None,
    se_g_pb: float | None = None,
    se_m_p: float = 0.0,
    stop_offset_n: float = 0.0,
    lag_s: float = 0.0,
    se_lag_s: float = 0.0,
) -> pd.DataFrame:
    """Friction magnitude at every free-motion sample of one run.

    Parameters
    ----------
    run : Run
        A bench run (SI table, absolute pressures).
    g_pa, g_pb : float
        Gain errors to correct the p_a, p_b readings with [-] (0: raw readings).
    m_p : float
        Piston and rod mass [kg].
    se_g_pa, se_g_pb : float or None
        Standard uncertainty of the gains [-]; None: the readings are uncorrected, and
        the pressure-sensor accuracy (10 kPa absolute, each sensor) applies instead.
    se_m_p : float
        Standard uncertainty of ``m_p`` [kg].
    stop_offset_n : float
        The readings' combined zero offset measured at the end stops [N]
        (:func:`force_checks.end_stop_gains`), added to the pneumatic force.
    lag_s, se_lag_s : float
        The pressure sensors' lag behind the force sensor and its standard uncertainty
        [s] (:func:`force_checks.pressure_lag`; < 0: the force sensor lags), corrected
        for (:func:`friction_balance`).

    Returns
    -------
    DataFrame
        ``run_id``, ``direction``, ``speed_m_s`` |u| [m/s], ``force_n`` sgn(u) F_f [N],
        ``sys_n`` the systematic standard uncertainty of that sample's F_f [N]: the
        pressure terms (accuracy or gain uncertainty, the two sensors independent), the
        force sensor's accuracy (1.5 N) and se_m_p |du/dt|, in quadrature.
    """
    v, f_fric, sys_n = friction_balance(
        run, g_pa, g_pb, m_p, se_g_pa, se_g_pb, se_m_p, stop_offset_n, lag_s, se_lag_s
    )
    keep = free_motion_mask(run, v)
    sgn = np.sign(v[keep])
    return pd.DataFrame(
        {
            "run_id": run.meta.run_id,
            "direction": np.where(sgn > 0, "extend", "retract"),
            "speed_m_s": np.abs(v[keep]),
            "force_n": sgn * f_fric[keep],
            "sys_n": sys_n[keep],
        }
    )


def bin_samples(samples: pd.DataFrame, edges: np.ndarray = BIN_EDGES) -> pd.DataFrame:
    """Bin :func:`friction_samples` rows by speed and direction (``gains`` column left out).

    A bin's ``sys_n`` is the median of its samples' (a systematic error does not
    average out over samples).
    """
    rows = []
    edges = np.asarray(edges, dtype=float)
    for direction in ("extend", "retract"):
        part = samples[samples["direction"] == direction]
        speed = part["speed_m_s"].to_numpy()
        idx = np.digitize(speed, edges) - 1
        for k in range(len(edges) - 1):
            sel = idx == k
            if sel.sum() < MIN_SAMPLES:
                continue
            f = part["force_n"].to_numpy()[sel]
            rows.append(
                {
                    "direction": direction,
                    "v_m_s": round(0.5 * (edges[k] + edges[k + 1]), 6),
                    "v_lo_m_s": float(edges[k]),
                    "v_hi_m_s": float(edges[k + 1]),
                    "v_median_m_s": float(np.median(speed[sel])),
                    "force_n": float(np.median(f)),
                    "p16_n": float(np.percentile(f, 16)),
                    "p84_n": float(np.percentile(f, 84)),
                    "sys_n": float(np.median(part["sys_n"].to_numpy()[sel])),
                    "n": int(sel.sum()),
                    "n_runs": int(pd.unique(part["run_id"].to_numpy()[sel]).size),
                }
            )
    return pd.DataFrame(rows, columns=[c for c in MAP_COLUMNS if c != "gains"])


def friction_map(runs, corrections: dict[str, dict] | None = None) -> pd.DataFrame:
    """The binned friction map of a campaign, once per pressure correction.

    Parameters
    ----------
    runs : list of Run
    corrections : dict or None
        Label -> correction, each a dict with ``g_pa``, ``g_pb`` [-] and their standard
        uncertainties ``se_g_pa``, ``se_g_pb`` [-], ``m_p`` [kg] and ``se_m_p`` [kg],
        optionally ``stop_offset_n`` [N] (the end stops' zero offset; default 0) and
        ``lag_s``, ``se_lag_s`` [s] (the pressure sensors' lag; default 0);
        a label whose ``se_g_*`` are None means raw readings (sensor accuracy as the
        systematic). None gives ``{"raw": {}}``.

    Returns
    -------
    DataFrame
        :data:`MAP_COLUMNS` (the module docstring gives units), sorted by ``gains``
        (in the order given), ``direction``, ``v_m_s``.
    """
    corrections = {"raw": {}} if corrections is None else corrections
    parts = []
    for label, c in corrections.items():
        samples = pd.concat(
            [
                friction_samples(
                    run,
                    float(c.get("g_pa", 0.0)),
                    float(c.get("g_pb", 0.0)),
                    float(c.get("m_p", 0.0)),
                    c.get("se_g_pa"),
                    c.get("se_g_pb"),
                    float(c.get("se_m_p", 0.0)),
                    float(c.get("stop_offset_n", 0.0)),
                    float(c.get("lag_s", 0.0)),
                    float(c.get("se_lag_s", 0.0)),
                )
                for run in runs
            ],
            ignore_index=True,
        )
        binned = bin_samples(samples)
        binned.insert(0, "gains", label)
        parts.append(binned)
    if not parts:
        return pd.DataFrame(columns=list(MAP_COLUMNS))
    return pd.concat(parts, ignore_index=True)[list(MAP_COLUMNS)]


def write_friction_map(path, frame: pd.DataFrame) -> None:
    """Write the map as CSV (atomic: a temporary file renamed into place)."""
    write_csv(path, frame, index=False, float_format="%.6g")
