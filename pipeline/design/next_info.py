"""The information one candidate run would add: predict it, then differentiate its replay.

For an operating point (a ``map_runs`` task, :func:`candidate_information`):

1. predict mode at the fitted values, as ``eer design`` does
   (:func:`pipeline.design.evaluate.point_meta`, ``pipeline.validate.core.simulate_run``):
   the bench controller's valve schedule, the regulator's supply pressure, and the
   point's three-cycle time and air use (:func:`pipeline.design.evaluate.outcomes`);
2. the replay of that schedule (with the predicted ``p_s`` as the measured boundary
   when the fit replayed the measured one) differentiated by forward differences with
   respect to the rig fit's free parameters, with the fit's steps (backwards where a
   step would cross the upper bound); the sensor gains' and offsets' columns exactly
   (a gain g scales a reading about ambient: d(reading)/dg = (reading - p_amb - o) /
   (1 + g); an offset adds 1);
3. the rows scaled like the fit's residuals, ``weight / scale`` per signal, on every
   ``decimate``-th sample; each signal's block divided by the fit's autocorrelation
   time of that signal, and the sum by ``s2``:
   ``F = sum_signals J_s^T J_s / tau_s / s2`` [1/parameter unit^2], the fit's
   ``acf-ess`` information (pipeline/calibrate/uncertainty.py).

A force signal with a weight is left out: the fit compares it on a subset of the
samples (where the model represents the force) that depends on the data, so a
predicted run's share is not known; leaving it out under-states the information.
"""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd

from pipeline.errors import EERError

#: sensor gains and zero offsets and the reading each acts on (the model's outputs)
GAINS = {"g_pa": "p_a", "g_pb": "p_b", "g_pt": "p_t"}
OFFSETS = {"o_pa": "p_a", "o_pb": "p_b", "o_pt": "p_t"}
#: the offset parameter of each reading
OFFSETS_NAME = {sig: name for name, sig in OFFSETS.items()}


@functools.lru_cache(maxsize=4)
def _parameter_set(spec: str):
    from pipeline.model import ParameterSet

    return ParameterSet.from_file_or_name(spec)


def used_signals(model: dict) -> list[str]:
    """The residual signals of ``model`` that enter the information (weight > 0, no force)."""
    return [s for s, e in model["signals"].items() if float(e.get("weight", 1.0)) > 0
            and s != "force"]


def row_weights(model: dict, signals: list[str]) -> np.ndarray:
    """``weight / scale`` per signal [1/signal unit]."""
    return np.array([float(model["signals"][s].get("weight", 1.0))
                     / float(model["signals"][s]["scale"]) for s in signals])


def replay_jacobian(sim, names, values, steps, upper, signals, rows, held, p_amb) -> np.ndarray:
    """d(signal)/d(parameter) of a replay simulator on ``rows`` [signal unit / unit].

    Shape ``(n_rows, n_signals, n_names)``. ``held``: the base set's values (the
    offsets of the gain columns); ``p_amb`` the ambient pressure [Pa abs].
    """
    from pipeline.errors import ModelError

    v = np.asarray(values, dtype=float)
    base = sim.run(v, signals)[rows]
    if not np.all(np.isfinite(base)):
        raise ModelError("the replay of the predicted schedule failed at the fitted values")
    out = np.zeros((*base.shape, v.size))
    for i, n in enumerate(names):
        if n in GAINS and GAINS[n] in signals:
            j = signals.index(GAINS[n])
            off = OFFSETS_NAME[GAINS[n]]
            o = float(v[names.index(off)]) if off in names else float(held.get(off, 0.0))
            out[:, j, i] = (base[:, j] - p_amb - o) / (1.0 + v[i])
            continue
        if n in OFFSETS and OFFSETS[n] in signals:
            out[:, signals.index(OFFSETS[n]), i] = 1.0
            continue
        h = float(steps[i]) if v[i] + steps[i] <= upper[i] else -float(steps[i])
        w = v.copy()
        w[i] += h
        pert = sim.run(w, signals)[rows]
        if not np.all(np.isfinite(pert)):
            raise ModelError(f"the replay failed with {n} moved by {h:.3g}")
        out[:, :, i] = (pert - base) / h
    return out


def information(jac: np.ndarray, model: dict, signals: list[str]) -> np.ndarray:
    """``sum_s J_s^T J_s / tau_s / s2`` of a ``(rows, signals, names)`` Jacobian
    [1/unit^2], each signal's rows scaled by ``weight / scale``."""
    scaled = jac * row_weights(model, signals)[None, :, None]
    tau = model.get("tau") or {}
    s2 = float(model.get("s2") or 1.0)
    p = jac.shape[2]
    out = np.zeros((p, p))
    for j, s in enumerate(signals):
        block = scaled[:, j, :]
        out += block.T @ block / max(float(tau.get(s, 1.0)), 1.0)
    return out / s2


def candidate_information(task) -> dict:
    """Predict one candidate and form its information (a ``map_runs`` task).

    ``task`` = ``(point, base, params_spec, names, values, steps, upper, model,
    predict_solver, controller)``. Errors become data: ``status`` ``failed`` and the
    message.

    Returns
    -------
    dict
        ``status``, ``error``, ``info`` (p x p, or None), ``outcomes`` (the design's
        predicted columns: ``t_3cycles_s`` [s], ``air_nl_per_cycle`` [NL], ...).
    """
    from pipeline.design.evaluate import outcomes, point_id, point_meta
    from pipeline.ingest.run import Run
    from pipeline.model import Simulator
    from pipeline.validate.core import simulate_run

    point, base, params_spec, names, values, steps, upper, model, solver, controller = task
    rid = point_id(point)
    out = {"status": "ok", "error": "", "info": None, "outcomes": {}}
    try:
        meta = point_meta(point, base, rid)
        pset = _parameter_set(str(params_spec))
        pred = simulate_run(Run(data=pd.DataFrame(), meta=meta, source="eer next"), pset,
                            "predict", solver, controller)
        out["outcomes"] = outcomes(pred, meta)
        cols = ["t", "val1", "val2", "val3"] + (["p_s"] if model.get("supply") != "model" else [])
        sim = Simulator.for_run(meta, pred[cols], "replay", solver=model.get("solver") or None,
                                params=pset, names=names)
        signals = used_signals(model)
        rows = np.arange(0, sim.t.size, max(1, int(model.get("decimate") or 1)))
        jac = replay_jacobian(sim, list(names), values, steps, upper, signals, rows,
                              dict(pset.values()), float(meta.ambient_pressure_pa))
        out["info"] = information(jac, model, signals)
    except EERError as exc:
        out.update(status="failed", error=f"{rid}: {exc}")
    return out
