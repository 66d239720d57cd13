"""What ``eer fit`` writes beside params.json from the force channel, and its fit-log lines.

- ``friction_map.csv``: the measured friction map (:mod:`pipeline.calibrate.friction_map`)
  three times over, ``gains`` = ``raw`` (pressure readings as logged), ``end-stop`` (the
  gains measured at the end stops, :func:`force_checks.end_stop_gains`) and ``fit``
  (the fitted g_pa, g_pb); the piston mass m_p is the direct identification's for
  ``raw`` and ``end-stop``, the fitted one for ``fit``.
- ``force_checks.json``: the direct identification per run and its campaign summary
  (:func:`force_checks.force_checks`), with the fitted values beside it, and the stall
  holds (:mod:`pipeline.calibrate.stall_holds`) read with the end-stop and with the
  fitted gains (``stall_holds``: label -> ``holds`` rows and their ``bound``).

Both are data analysis of every run given (fit and held-out runs alike).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pipeline import sensors
from pipeline.atomic import write_text
from pipeline.calibrate.force_checks import Geometry, force_checks, offset_force_n
from pipeline.calibrate.friction_map import friction_map, write_friction_map
from pipeline.calibrate.stall_holds import bound, campaign_holds
from pipeline.schema import FORCE_CHECKS_FILE, FRICTION_MAP_FILE

#: Speeds at which the fit log compares the fitted curve with the map [m/s].
REPORT_SPEEDS = (0.05, 0.1, 0.2, 0.4)


def output_paths(params_path: str | Path) -> tuple[Path, Path]:
    """``friction_map.csv`` and ``force_checks.json`` beside ``params_path``."""
    p = Path(params_path)
    return p.with_name(FRICTION_MAP_FILE), p.with_name(FORCE_CHECKS_FILE)


def _half_spread(summary: dict, key: str) -> float:
    return 0.5 * (summary[key]["p84"] - summary[key]["p16"])


def measured(checks: dict) -> dict[str, float]:
    """The campaign's directly measured values by parameter name: ``g_pa``, ``g_pb`` [-]
    and ``stop_offset_n`` [N] from the pooled end-stop fit
    (:func:`force_checks.pooled_end_stop_gains`; the runs' medians where it is missing)
    and ``m_p`` [kg], the runs' median; ``lag_s`` [s], the pressure sensors' lag behind
    the force sensor (:func:`force_checks.pressure_lag`, 0 where it is missing)."""
    s, pooled = checks["summary"], checks.get("pooled")
    src = pooled or {k: s[k]["median"] for k in ("g_pa", "g_pb", "stop_offset_n")}
    lag = checks.get("pressure_lag") or {}
    return {
        "g_pa": float(src["g_pa"]),
        "g_pb": float(src["g_pb"]),
        "stop_offset_n": float(src["stop_offset_n"]),
        "m_p": float(s["m_p_kg"]["median"]),
        "lag_s": float(lag.get("lag_s", 0.0)),
    }


def corrections(checks: dict, doc: dict, geo: Geometry | None = None) -> dict[str, dict]:
    """The three pressure corrections of the map from the checks and a params.json ``doc``.

    The end-stop gains and zero offset ``stop_offset_n`` [N] are the pooled fit's
    (:func:`measured`). Their uncertainty: the half 16-84 % spread of the runs' own
    gains, the force sensor's accuracy relative to the median stop force (1.5 N of
    ~1.7 kN) and the pooled fit's standard error, in quadrature; of the fitted gains
    and m_p: their stderr in params.json. The fitted gains have no offset (the
    model's sensors have none) unless the fit has zero offsets ``o_pa``, ``o_pb``
    [Pa], which ``geo`` (the runs' areas) turns into its ``stop_offset_n``
    (:func:`force_checks.offset_force_n`). The end-stop correction also carries the pressure
    sensors' measured lag (``lag_s``, ``se_lag_s`` [s], :func:`force_checks.pressure_lag`);
    the raw and the fitted ones none (the model's sensors have no lag).
    """
    s = checks["summary"]
    rel_force = sensors.FORCE.accuracy / s["abs_force_n"]["median"]
    meas = measured(checks)
    se_pool = checks.get("pooled") or {}
    se_m_p = _half_spread(s, "m_p_kg")
    out = {
        "raw": {"m_p": meas["m_p"], "se_m_p": se_m_p},
        "end-stop": {
            **meas,
            "se_g_pa": math.hypot(_half_spread(s, "g_pa"), rel_force, se_pool.get("se_g_pa", 0.0)),
            "se_g_pb": math.hypot(_half_spread(s, "g_pb"), rel_force, se_pool.get("se_g_pb", 0.0)),
            "se_m_p": se_m_p,
            "se_lag_s": float((checks.get("pressure_lag") or {}).get("se_lag_s", 0.0)),
        },
    }
    par = doc.get("parameters", {})

    def value(name, default=0.0):
        return float(par.get(name, {}).get("value", default))

    def stderr(name):
        se = par.get(name, {}).get("stderr")
        return float(se) if se is not None and math.isfinite(se) else 0.0

    out["fit"] = {
        "g_pa": value("g_pa"),
        "g_pb": value("g_pb"),
        "se_g_pa": stderr("g_pa"),
        "se_g_pb": stderr("g_pb"),
        "m_p": value("m_p"),
        "se_m_p": stderr("m_p"),
    }
    if geo is not None:
        out["fit"]["stop_offset_n"] = offset_force_n(
            geo, value("g_pa"), value("g_pb"), value("o_pa"), value("o_pb")
        )
    return out


def hold_direct(cfg, runs, log=None, checks=None):
    """``cfg`` with ``fit.hold_direct`` applied: those parameters measured on ``runs``.

    The end-stop gains (the pooled fit) and m_p (the runs' median; :func:`measured`)
    replace the start set's values and leave the free list; without any force
    channel the configuration is returned unchanged (and the log says so). ``checks``:
    :func:`force_checks.force_checks` of ``runs`` if already made.
    """
    from dataclasses import replace

    if not cfg.hold_direct:
        return cfg
    checks = force_checks(runs) if checks is None else checks
    if not checks["runs"]:
        if log:
            log("fit.hold_direct: no run has a force channel; nothing held")
        return cfg
    meas = measured(checks)
    held = {n: meas[n] for n in cfg.hold_direct}
    if log:
        log(
            "held at the direct identification: "
            + ", ".join(f"{n} = {v:.4g}" for n, v in held.items())
        )
    return replace(cfg, free=[p for p in cfg.free if p.name not in held], held={**cfg.held, **held})


def bound_break_away(cfg, runs, log=None, checks=None):
    """``cfg`` with ``fit.stall_hold_bound`` applied: f_s bounded below by ``runs``' holds.

    The holds (:mod:`pipeline.calibrate.stall_holds`) are read with the end-stop gains
    (no fit involved); the strongest one's one-sided lower bound ``lower_n`` [N]
    becomes f_s's ``min`` and its ``held_n`` the start value (within the configured
    bounds). Without f_s free, a force channel or a hold, ``cfg`` is returned unchanged
    (and the log says why). ``checks``: :func:`force_checks.force_checks` of ``runs`` if
    already made.
    """
    from dataclasses import replace

    if not cfg.stall_hold_bound or "f_s" not in cfg.names:
        return cfg
    checks = force_checks(runs) if checks is None else checks
    b = bound(campaign_holds(runs, corrections(checks, {})["end-stop"])) if checks["runs"] else None
    if b is None:
        if log:
            log("fit.stall_hold_bound: no stall hold in the fit runs; f_s keeps its bounds")
        return cfg
    free = []
    for p in cfg.free:
        if p.name == "f_s" and b["lower_n"] > p.min:
            lo = min(b["lower_n"], p.max)
            # held_n >= lower_n: the start is the hold, or a configured start above it
            start = min(max(b["held_n"], p.value if p.value is not None else lo), p.max)
            p = replace(p, min=lo, value=start)
            if log:
                log(
                    f"fit.stall_hold_bound: f_s >= {lo:.1f} N, start {start:.1f} N (the bench "
                    f"held {b['held_n']:.1f} +- {b['sys_n']:.1f} N standing still, "
                    f"{b['run_id']} at {b['x_mm']:.1f} mm; end-stop gains)"
                )
        free.append(p)
    return replace(cfg, free=free)


def direct_measurements(cfg, runs, log=None):
    """``cfg`` with ``fit.hold_direct`` and ``fit.stall_hold_bound`` applied on ``runs``
    (the fit runs): what every caller of ``fit_campaign`` applies first, so that
    ``eer fit`` and the benchmarks fit the same problem. The force checks of ``runs``
    are made once, for both."""
    if not (cfg.hold_direct or cfg.stall_hold_bound):
        return cfg
    checks = force_checks(runs)
    return bound_break_away(hold_direct(cfg, runs, log, checks), runs, log, checks)


def comparison_lines(doc: dict, checks: dict, fmap) -> list[str]:
    """Fit-log lines: fitted against directly measured values, curve against map."""
    par = doc.get("parameters", {})
    s = checks["summary"]
    meas = measured(checks) if s else {}
    lines = []
    for name, key, unit, scale in (
        ("g_pa", "g_pa", "%", 100.0),
        ("g_pb", "g_pb", "%", 100.0),
        ("m_p", "m_p_kg", "kg", 1.0),
    ):
        if name in par and key in s:
            lines.append(
                f"{name}: fitted {scale * par[name]['value']:.3g} {unit}, measured "
                f"{scale * meas[name]:.3g} {unit} (runs 16-84 %: "
                f"{scale * s[key]['p16']:.3g} to {scale * s[key]['p84']:.3g})"
            )
    lag = checks.get("pressure_lag")
    if lag:
        lines.append(
            f"pressure sensors' lag behind the force sensor (settled end stops): "
            f"{1e3 * lag['lag_s']:.3f} +- {1e3 * lag['se_lag_s']:.3f} ms (runs 16-84 %: "
            f"{1e3 * lag['runs_p16_s']:.3f} to {1e3 * lag['runs_p84_s']:.3f}); the "
            "end-stop map is corrected for it"
        )
    if "load_mass_kg" in s:
        lines.append(
            f"load inertia from the force sensor: {s['load_mass_kg']['median']:.2f} kg "
            f"(runs 16-84 %: {s['load_mass_kg']['p16']:.2f}-{s['load_mass_kg']['p84']:.2f})"
        )
    curve = {round(r["v_m_s"], 6): r for r in doc.get("friction_curve", [])}
    for v in REPORT_SPEEDS:
        row = curve.get(round(v, 6))
        if row is None:
            continue
        band = f" [{row['lo_n']:.1f}, {row['hi_n']:.1f}]" if row.get("lo_n") is not None else ""
        meas = []
        for direction in ("extend", "retract"):
            sel = fmap[
                (fmap["gains"] == "end-stop")
                & (fmap["direction"] == direction)
                & np.isclose(fmap["v_m_s"], v)
            ]
            if len(sel):
                r = sel.iloc[0]
                meas.append(f"{direction} {r['force_n']:.1f} +- {r['sys_n']:.1f}")
        lines.append(
            f"friction at {v:g} m/s: fitted {row['force_n']:.1f} N{band}; measured "
            f"(end-stop gains) {', '.join(meas) or 'no samples'} N"
        )
    return lines


def write_force_outputs(runs, doc: dict, params_path: str | Path, log=None) -> None:
    """Write ``friction_map.csv`` and ``force_checks.json`` beside ``params_path``.

    Parameters
    ----------
    runs : list of Run
        The campaign's runs.
    doc : dict
        The params.json document just written (fitted gains, m_p, friction curve).
    params_path : str or Path
        Where params.json is.
    log : callable or None
        Takes one line of the fit log.
    """
    checks = force_checks(runs)
    map_path, checks_path = output_paths(params_path)
    for msg in checks["failed"] if log else ():
        log(f"force checks: {msg}")
    # no run with a force channel: empty outputs, and the log says why
    corr = corrections(checks, doc, Geometry.of(runs[0].meta)) if checks["runs"] else {}
    fmap = friction_map(runs if corr else [], corr)
    write_friction_map(map_path, fmap)
    par = doc.get("parameters", {})
    holds = {}
    for label, c in corr.items():
        if label != "raw":
            frame = campaign_holds(runs, c)
            holds[label] = {"holds": frame.to_dict("records"), "bound": bound(frame)}
    record = {
        **checks,
        "fitted": {n: par[n]["value"] for n in ("g_pa", "g_pb", "m_p") if n in par},
        "stall_holds": holds,
    }
    write_text(checks_path, json.dumps(record, indent=2, allow_nan=False) + "\n")
    for line in comparison_lines(doc, checks, fmap) if log else ():
        log(line)
    for label, h in holds.items():
        b = h["bound"]
        if log and b is not None:
            log(
                f"stall holds ({label} gains): {b['n_holds']} in {len(runs)} runs; the "
                f"seals held up to {b['held_n']:.1f} +- {b['sys_n']:.1f} N standing still "
                f"({b['run_id']} at {b['x_mm']:.1f} mm); fitted f_s "
                f"{par.get('f_s', {}).get('value', float('nan')):.1f} N"
            )
