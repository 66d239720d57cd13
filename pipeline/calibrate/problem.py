"""The calibration problem: the measured runs prepared for the fit, and the scaled residuals.

Data are loaded and decimated once, outside the residual function (:func:`prepare_run`);
:class:`Residuals` turns simulations into the fit's residual vector. The runs are
simulated by the evaluators (``pipeline.calibrate.evaluators``: a local process pool
or a Dask cluster), which build each run's simulator once per worker and reuse it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np
import pandas as pd

from pipeline.errors import ModelError, ParameterError


class Role(Enum):
    """What a set of the fit's runs is for."""

    FIT = "fit"  #: every fit run
    SCREEN = "screen"  #: the multi-start's subset
    PROFILE = "profile"  #: the profile likelihoods' subset
    NOISE = "noise"  #: a copy of the fit runs with a perturbed boundary p_s


class RunSet(NamedTuple):
    """Key of one set of the fit's runs: its role, and which one of a repeated role
    (the ``index``-th perturbed boundary)."""

    role: Role
    index: int = 0


FIT_SET, SCREEN_SET, PROFILE_SET = RunSet(Role.FIT), RunSet(Role.SCREEN), RunSet(Role.PROFILE)


@dataclass
class RunFitData:
    """One measured run prepared for the fit (picklable, no simulator inside).

    ``t`` [s] and ``measured`` (n_t, n_signals) [SI] are on the fit's (decimated) time
    base; ``valid`` marks samples whose every fitted signal the run has is finite;
    ``present`` marks the signals the run has at all (an optional channel, e.g. the
    force sensor, may be absent: its residuals are then zero for this run).
    """

    run_id: str
    meta: object
    t: np.ndarray
    signals: tuple[str, ...]
    measured: np.ndarray
    valid: np.ndarray
    valve_table: pd.DataFrame = field(repr=False)
    present: np.ndarray | None = None
    #: (n_valid, n_signals) 0/1: which residual samples of each signal count (the
    #: force channel only where the model represents it, force_checks.force_residual_mask)
    mask: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """Length of the run [s]."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


def prepare_run(
    run,
    signals: tuple[str, ...],
    decimate: int = 1,
    max_cycles: int | None = None,
    supply: bool = False,
) -> RunFitData:
    """Prepare a ``Run`` for the fit: its 1 kHz time base, residual mask every ``decimate``-th.

    The model ticks at the bench's 1 kHz (its controller and valve events live on that
    clock), so the simulation keeps the full time base; only every ``decimate``-th
    sample enters the residuals (``valid``). ``max_cycles`` cuts the run at the end of
    that cycle (a cheaper simulation for the global stage). ``supply`` keeps the
    measured supply pressure ``p_s`` [Pa abs] in the valve table, so that the replay
    follows it instead of the regulator model.
    """
    data = run.data
    if max_cycles:
        from pipeline.cycles import find_cycles

        cyc = find_cycles(data)
        if len(cyc) > max_cycles:
            t_cut = float(cyc["t_end"].iloc[max_cycles - 1])
            data = data[data["t"] <= t_cut]
    t = data["t"].to_numpy(dtype=float)
    measured = np.column_stack([data[s].to_numpy(dtype=float) for s in signals])
    present = np.isfinite(measured).any(axis=0)
    measured[:, ~present] = 0.0  # absent channel: no residual (Residuals.vector)
    valid = np.all(np.isfinite(measured), axis=1)
    keep = np.zeros(t.size, dtype=bool)
    keep[:: max(1, int(decimate))] = True
    valid &= keep
    valves = data[["t", "val1", "val2", "val3", *(["p_s"] if supply else [])]].copy()
    mask = None
    if "force" in signals and present[list(signals).index("force")]:
        from types import SimpleNamespace

        from pipeline.identify.end_stops import force_residual_mask

        try:
            counted = force_residual_mask(SimpleNamespace(data=data, meta=run.meta))
        except ParameterError:
            counted = None  # an operating point the model refuses: the run fails, named
        if counted is not None:
            mask = np.ones((int(valid.sum()), len(signals)))
            mask[:, list(signals).index("force")] = counted[valid]
    return RunFitData(
        run.meta.run_id, run.meta, t, tuple(signals), measured, valid, valves, present, mask
    )


def spread_subset(items: list[RunFitData], k: int) -> list[int]:
    """``k`` runs spread over the operating points (sorted by ps, pb, vt, every n-th)."""
    if k <= 0 or k >= len(items):
        return list(range(len(items)))
    order = sorted(
        range(len(items)),
        key=lambda i: (
            float(items[i].meta.supply_pressure_bar),
            float(items[i].meta.critical_pressure_bar),
            float(items[i].meta.tank_volume_l),
        ),
    )
    picks = np.linspace(0, len(order) - 1, k).round().astype(int)
    return sorted({order[i] for i in picks})


def valid_rows(sim: np.ndarray, item: RunFitData) -> np.ndarray:
    """The residual samples of a simulation: as the workers return them (only the valid
    rows), or picked from a full-length one."""
    return sim if sim.shape[0] == int(item.valid.sum()) else sim[item.valid]


class Residuals:
    """Scaled residuals ``weight * (simulated - measured) / scale`` over valid samples.

    ``scale`` starts as the sensor accuracy of each signal and may be raised by the model
    discrepancy (see ``FitConfig.discrepancy``).
    """

    def __init__(self, items, signals, sigma, weight):
        self.items = list(items)
        self.signals = list(signals)
        self.sigma = np.asarray(sigma, dtype=float)
        self.scale = self.sigma.copy()
        self.weight = np.asarray(weight, dtype=float)

    def layout(self, runs=None):
        """``(series, names, run_of_series)`` for the residual vector of ``runs``."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        series, names, run_of = [], [], []
        k = 0
        for j, r in enumerate(runs):
            item = self.items[r]
            nv = int(item.valid.sum())
            for s in self.signals:
                series.append(np.full(nv, k))
                names.append(f"{item.run_id}:{s}")
                run_of.append(j)
                k += 1
        return np.concatenate(series), names, np.array(run_of)

    def vector(self, sims, runs=None) -> np.ndarray:
        """Concatenated residuals (run-major, then signal); raises ModelError on a failure."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        parts = []
        for j, r in enumerate(runs):
            sim = sims[j]
            if isinstance(sim, str):
                raise ModelError(sim)
            item = self.items[r]
            d = (valid_rows(sim, item) - item.measured[item.valid]) * (self.weight / self.scale)
            if item.present is not None:
                d[:, ~item.present] = 0.0
            if item.mask is not None:
                d *= item.mask
            parts.append(d.T.ravel())
        return np.concatenate(parts)

    def gain_column(self, sims, runs, signal: str, gain: float, offset: float = 0.0) -> np.ndarray:
        """Exact Jacobian column of a sensor gain g of ``signal`` at the simulated ``sims``.

        The reading is p_amb + (1 + g) (p - p_amb) + o (``offset`` o [Pa]), so
        d(reading)/dg = (reading - p_amb - o) / (1 + g); scaled and laid out like
        :meth:`vector` [1/-].
        """
        return self._signal_column(
            sims, runs, signal,
            lambda sim, p_amb: (sim - p_amb - offset) / (1.0 + gain),
        )

    def offset_column(self, sims, runs, signal: str) -> np.ndarray:
        """Exact Jacobian column of a sensor zero offset o of ``signal`` [Pa]:
        d(reading)/do = 1 on every sample of that signal; scaled and laid out like
        :meth:`vector` [1/Pa]."""
        return self._signal_column(sims, runs, signal, lambda sim, p_amb: np.ones_like(sim))

    def _signal_column(self, sims, runs, signal: str, slope) -> np.ndarray:
        """A Jacobian column that moves one signal's readings only: ``slope(reading,
        p_amb)`` [signal unit per parameter unit] on that signal, 0 elsewhere."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        j = self.signals.index(signal)
        parts = []
        for k, r in enumerate(runs):
            item = self.items[r]
            sim = valid_rows(sims[k], item)
            d = np.zeros_like(sim)
            d[:, j] = slope(sim[:, j], float(item.meta.ambient_pressure_pa))
            parts.append((d * (self.weight / self.scale)).T.ravel())
        return np.concatenate(parts)

    def rms_by_signal(self, sims, runs=None) -> np.ndarray:
        """RMS of the raw residuals per signal over the given runs [signal units]."""
        runs = list(range(len(self.items))) if runs is None else list(runs)
        ss = np.zeros(len(self.signals))
        n = np.zeros(len(self.signals))
        for j, r in enumerate(runs):
            item = self.items[r]
            d = valid_rows(sims[j], item) - item.measured[item.valid]
            w = np.ones_like(d) if item.mask is None else item.mask
            if item.present is not None:
                w = w * item.present
            ss += np.sum(w * d * d, axis=0)
            n += np.sum(w, axis=0)
        return np.sqrt(ss / np.maximum(n, 1))
