"""Energy balance of one run, cycle by cycle: nominal values from the measured table.

Reads the run table (``docs/contracts.md``) and its cycles, returns per cycle
the tank pressure at the cycle's end, the cumulative ``E_rec``, ``E_stored``,
``E_W`` and efficiency, and the sums the uncertainty propagation needs.
No I/O, no printing: defects are returned as notes.

Choices (see ``docs/energy.md``):

- The tank pressure at an instant is the mean of the valid samples in the
  ``TANK_WINDOW_S`` before it (the tank is closed there: the piston rests
  retracted, the check valve is shut). ``p_t0`` is the mean over the idle
  time before cycle 1.
- ``E_W`` integrates the supply air power from the start of cycle 1 over the
  valid samples only (left rectangle rule on the 1 kHz clock). Samples lost
  to a logger gap are not interpolated into ``E_W``; their time is reported
  (``E_W_missing_s``) and their energy is estimated separately
  (``E_W_gap_J``, power interpolated across the gap) for the uncertainty.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline.energy import formulas as f

#: width of the averaging window for the tank pressure at a cycle's end [s]
TANK_WINDOW_S = 0.02
#: if that window has no valid sample, look this far back (the controller's dwell) [s]
TANK_FALLBACK_S = 0.15
#: minimum piston position for a Val1 release to count as "setting reached mid-stroke" [m]
SETTING_RELEASE_MIN_X_M = 0.005

#: channels the energies need, and what each is needed for
ENERGY_CHANNELS = {
    "p_t": "E_rec and E_stored",
    "p_s": "E_W and efficiency",
    "q_supply": "E_W and efficiency",
    "q_tank": "E_eq12 (Eq. 12 as printed) and the tank mass check",
}


@dataclass
class Balance:
    """Nominal energy balance of one run.

    Attributes
    ----------
    cycles : DataFrame
        The cycle table with the balance's columns (a property, built on first
        use): one row per cycle, the columns of ``found`` then ``columns``.
    found : DataFrame
        The cycle table the balance was computed for (``find_cycles``), as given.
    columns : dict of str to ndarray
        What the balance adds to it, one value per cycle: ``p_t_end`` [Pa abs]
        (window mean), ``n_p_t_end`` (samples averaged), ``E_rec_J``,
        ``E_stored_J``, ``E_W_J`` (cumulative at the cycle's end) [J],
        ``efficiency`` [-], ``m_tank_kg`` (mass into the tank by its flow meter,
        cumulative) [kg], ``dE_W_J`` (this cycle alone) [J], ``E_W_missing_s``
        [s], ``E_W_gap_J`` [J], and the sensitivity sums ``s_ps``, ``s_pamb``
        [J/Pa], ``a2`` [J^2 s^2/kg^2], ``b2`` [J^2/Pa^2] of each cycle's ``dE_W_J``.
    p_t0 : float
        Tank pressure at the run's start, absolute [Pa].
    n_p_t0 : int
        Samples averaged for ``p_t0``.
    notes : list of str
        What is missing or doubtful, one sentence each.
    """

    found: pd.DataFrame
    columns: dict[str, np.ndarray]
    p_t0: float
    n_p_t0: int
    notes: list[str] = field(default_factory=list)

    @functools.cached_property
    def cycles(self) -> pd.DataFrame:
        """One row per cycle: the columns of ``found`` (their dtypes and order), then
        :attr:`columns` (which replace any of ``found``'s of the same name).

        Built on first use: a table costs more than the balance itself, and
        callers that need a few of its columns read :attr:`columns`.
        """
        kept = {c: self.found[c].array for c in self.found.columns if c not in self.columns}
        return pd.DataFrame({**kept, **self.columns})


def channel(data: pd.DataFrame, name: str) -> np.ndarray:
    """Column ``name`` as a float array, all NaN when the table lacks it."""
    if name in data.columns:
        return data[name].to_numpy(dtype=float)
    return np.full(len(data), np.nan)


def window_mean(t, y, t_end, window=TANK_WINDOW_S, fallback=TANK_FALLBACK_S):
    """Mean of the valid samples of ``y`` in ``(t_end - window, t_end]``.

    If none is valid there, the last ``window``-worth of valid samples within
    ``fallback`` before ``t_end`` is used.

    Parameters
    ----------
    t : ndarray
        Sample times [s].
    y : ndarray
        Signal, NaN where missing [any unit].
    t_end : float
        End of the window [s].
    window, fallback : float
        Window width and fall-back search width [s].

    Returns
    -------
    mean : float
        NaN when no valid sample is found [unit of y].
    n : int
        Number of samples averaged.
    """
    tol = 1e-9
    sel = (t > t_end - window - tol) & (t <= t_end + tol) & np.isfinite(y)
    if not sel.any():
        near = np.flatnonzero((t > t_end - fallback - tol) & (t <= t_end + tol) & np.isfinite(y))
        n_want = max(1, round(window / np.median(np.diff(t)))) if t.size > 1 else 1
        if near.size == 0:
            return float("nan"), 0
        sel = near[-n_want:]
    vals = y[sel]
    return float(np.mean(vals)), int(vals.size)


def start_pressure(t, p_t, t_first):
    """Tank pressure at the run's start: mean of the valid samples before ``t_first``.

    Parameters
    ----------
    t : ndarray
        Sample times [s].
    p_t : ndarray
        Tank pressure, absolute [Pa].
    t_first : float
        Start of cycle 1 [s].

    Returns
    -------
    mean : float
        Absolute [Pa]; NaN when nothing valid precedes ``t_first``.
    n : int
        Samples averaged.
    """
    sel = (t < t_first) & np.isfinite(p_t)
    if not sel.any():
        return window_mean(t, p_t, t_first)
    return float(np.mean(p_t[sel])), int(sel.sum())


def setting_cycle(data: pd.DataFrame, cycles: pd.DataFrame) -> float:
    """First cycle whose recovery retraction released Val1 before the piston was home.

    That release is the controller's "tank reached its setting" (or its stall
    watchdog): the paper's "number of working cycles" to reach the setting.

    Returns
    -------
    float
        Cycle number, NaN when no such release happened.
    """
    if not {"val1", "val2", "x", "t"} <= set(data.columns) or cycles.empty:
        return float("nan")
    t = data["t"].to_numpy(dtype=float)
    v1 = data["val1"].to_numpy(dtype=bool)
    v2 = data["val2"].to_numpy(dtype=bool)
    x = data["x"].to_numpy(dtype=float)
    off = np.flatnonzero(v1[:-1] & ~v1[1:]) + 1  # first sample with val1 off again
    t_off, retracting = t[off], ~v2[off]
    starts, ends = cycles["t_start"].to_numpy(), cycles["t_end"].to_numpy()
    for k, number in enumerate(cycles["cycle"].to_numpy()):
        inside = off[(t_off > starts[k]) & (t_off <= ends[k]) & retracting]
        if inside.size and np.nanmax(x[inside]) > SETTING_RELEASE_MIN_X_M:
            return float(number)
    return float("nan")


def run_balance(
    data: pd.DataFrame, cycles: pd.DataFrame, *, p_amb, t_amb, v_t, sensitivities: bool = True
) -> Balance:
    """Nominal energy balance of a run, per cycle, cumulative from the start of cycle 1.

    Parameters
    ----------
    data : DataFrame
        Run table (``t`` [s], ``p_t``, ``p_s`` [Pa abs], ``q_supply`` [kg/s], ...).
    cycles : DataFrame
        ``pipeline.cycles.find_cycles(data)``.
    p_amb : float
        Ambient pressure, absolute [Pa].
    t_amb : float
        Ambient temperature [K].
    v_t : float
        Tank volume [m^3].
    sensitivities : bool
        Compute the sums only the uncertainty propagation needs (``s_ps``,
        ``s_pamb``, ``a2``, ``b2``); when ``False`` those columns are NaN and
        every other one is unchanged.

    Returns
    -------
    Balance
    """
    notes: list[str] = []
    t = channel(data, "t")
    n = len(cycles)
    cols = {c: np.full(n, np.nan) for c in SUPPLY_COLUMNS}
    cols["n_p_t_end"] = np.zeros(n, dtype=int)
    cols["m_tank_kg"] = np.full(n, np.nan)
    if n == 0:
        empty = _assemble(cols, np.full(0, np.nan), float("nan"), v_t, p_amb)
        return Balance(cycles.copy(deep=False), empty, float("nan"), 0, ["no cycles found"])

    y = {name: channel(data, name) for name in ENERGY_CHANNELS}
    present = {}
    for name, need in ENERGY_CHANNELS.items():
        present[name] = bool(np.isfinite(y[name]).any())
        if not present[name]:
            why = "no such column" if name not in data.columns else "no valid sample"
            notes.append(f"channel {name} missing ({why}): {need} are NaN")

    # tank side: E_rec, E_stored
    p_t = y["p_t"]
    t_start = cycles["t_start"].to_numpy(dtype=float)
    t_end = cycles["t_end"].to_numpy(dtype=float)
    p_end = np.full(n, np.nan)
    p_t0, n0 = float("nan"), 0
    if present["p_t"]:
        p_t0, n0 = start_pressure(t, p_t, t_start[0])
        if not np.isfinite(p_t0):
            notes.append("no valid tank pressure before cycle 1: p_t0 and E_rec are NaN")
        for i, te in enumerate(t_end):
            p_end[i], cols["n_p_t_end"][i] = window_mean(t, p_t, te)
            if not np.isfinite(p_end[i]):
                notes.append(f"cycle {i + 1}: no valid tank pressure near its end")

    # tank flow meter: mass recovered (for Eq. 12 as printed)
    dt = f.sample_durations(t)
    m_tank = np.full(n, np.nan)
    if present["q_tank"]:
        dm, _ = f.window_integral(t, y["q_tank"], t_start, t_end, dt=dt)
        m_tank = np.cumsum(dm)
    cols["m_tank_kg"] = m_tank

    # supply side: E_W
    if present["p_s"] and present["q_supply"]:
        cols.update(
            _supply_sums(
                t, dt, t_start, t_end, y["q_supply"], y["p_s"], p_amb, t_amb, sensitivities
            )
        )
        missing = float(np.nansum(cols["E_W_missing_s"]))
        if missing > 0:
            notes.append(
                f"supply flow/pressure missing for {missing:.3f} s inside the cycles: E_W counts "
                f"valid samples only (about {float(np.nansum(cols['E_W_gap_J'])):.1f} J not "
                "counted, added to E_W_u)"
            )
    energies = _assemble(cols, p_end, p_t0, v_t, p_amb)
    return Balance(cycles.copy(deep=False), energies, p_t0, n0, notes)


#: per-cycle results of the supply side (NaN when the channels are missing)
SUPPLY_COLUMNS = ("dE_W_J", "E_W_missing_s", "E_W_gap_J", "s_ps", "s_pamb", "a2", "b2")


def _assemble(cols, p_end, p_t0, v_t, p_amb) -> dict[str, np.ndarray]:
    """The columns the balance adds to the cycle table (:attr:`Balance.columns`), in order."""
    e_rec = f.recovered_energy(p_end, p_t0, v_t, p_amb)
    e_st = f.stored_energy(p_end, p_t0, v_t, p_amb)
    e_w = np.cumsum(cols["dE_W_J"])  # NaN from a lost cycle on: not silently restarted
    return {
        "p_t_end": p_end,
        "n_p_t_end": cols["n_p_t_end"],
        "E_rec_J": e_rec,
        "E_stored_J": e_st,
        "E_W_J": e_w,
        "efficiency": f.efficiency(e_rec, e_w),
        "m_tank_kg": cols["m_tank_kg"],
        **{c: cols[c] for c in SUPPLY_COLUMNS},
    }


def _supply_sums(t, dt, t_start, t_end, q, p_s, p_amb, t_amb, sensitivities=True) -> dict:
    """Each cycle's ``dE_W_J``, gap figures and sensitivity sums (:data:`SUPPLY_COLUMNS`).

    ``dt`` is ``formulas.sample_durations(t)`` [s]; without ``sensitivities``
    the sensitivity sums are NaN.
    """
    rt = f.R_AIR * t_amb
    power = f.air_power(q, p_s, p_amb, t_amb)
    valid = np.isfinite(power)

    def integral(y):
        return f.window_integral(t, np.where(valid, y, np.nan), t_start, t_end, dt=dt)[0]

    d_ew, missing = f.window_integral(t, power, t_start, t_end, dt=dt)
    duration, _ = f.window_integral(t, np.ones_like(t), t_start, t_end, dt=dt)
    lost = missing >= duration - 1e-12  # a cycle without one valid sample stays NaN
    # estimate of the air power inside gaps, for the uncertainty only
    if valid.all():  # no gap: nothing to estimate (the integral of no sample)
        gap_j = np.zeros(len(t_start))
    else:
        fill = np.interp(t, t[valid], power[valid]) if valid.any() else np.full_like(t, np.nan)
        gap_j, _ = f.window_integral(t, np.where(valid, np.nan, fill), t_start, t_end, dt=dt)
    sums = {"dE_W_J": d_ew, "E_W_missing_s": missing, "E_W_gap_J": gap_j}
    if sensitivities:
        with np.errstate(divide="ignore", invalid="ignore"):
            sums.update(
                s_ps=rt * integral(q / p_s),
                s_pamb=rt * integral(q * (1.0 / p_s - 1.0 / p_amb)),
                a2=rt**2 * integral(np.log(p_s / p_amb) ** 2 * dt),
                b2=rt**2 * integral((q / p_s) ** 2 * dt),
            )
    else:
        sums.update(dict.fromkeys(("s_ps", "s_pamb", "a2", "b2"), np.full(len(t_start), np.nan)))
    return {col: np.where(lost, np.nan, val) for col, val in sums.items()}
