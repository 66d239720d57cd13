"""The run object and the assembly of channels onto one time base.

Every reader (MCAP, the CSV export, and the profile readers of TDMS, LVM and other
CSV logs) hands its decoded channels to :func:`assemble`, which refuses a run whose
required signal has no valid sample, puts every channel on the 1 kHz pressure clock,
keeps dropped samples as NaN, reports them as gaps and flags sensors at the end of
their range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline import sensors
from pipeline.ingest.meta import RunMeta
from pipeline.schema import PRESSURE_COLUMNS, REQUIRED_SENSORS, VALVES
from pipeline.schema import RUN_COLUMNS as COLUMNS  # the run table (docs/contracts.md)

#: Sensor columns grouped by the channel that carries them.
CHANNEL_COLUMNS = {
    "pressure": PRESSURE_COLUMNS,
    "displacement": ("x",),
    "force": ("force",),
    "flow": ("q_supply", "q_tank"),
}
#: Fraction of the full scale above which a reading counts as the end of the range.
SATURATION_FRACTION = 0.995
#: A run's clock may hold this many ticks per sample plus MAX_GAP_TICKS (gaps); more
#: means a time off by orders of magnitude (``0.2e9`` for ``0.2``), refused.
MAX_TICKS_PER_SAMPLE = 100
MAX_GAP_TICKS = 10**6
#: A sample more than this fraction of a period off the clock is reported as jitter.
JITTER_FRACTION = 0.25


class AssemblyError(ValueError):
    """The channels cannot be put on one time base; the message says why."""


@dataclass(frozen=True)
class Gap:
    """Dropped samples of one channel.

    Attributes
    ----------
    channel : str
        ``pressure``, ``displacement``, ``force`` or ``flow``.
    t_start, t_end : float
        First and last missing sample [s from run start].
    n_missing : int
        Number of missing samples.
    """

    channel: str
    t_start: float
    t_end: float
    n_missing: int

    def __str__(self) -> str:
        return (
            f"{self.channel}: {self.n_missing} sample(s) missing "
            f"from {self.t_start:.3f} s to {self.t_end:.3f} s"
        )


@dataclass
class Run:
    """One bench run: table, metadata and what the reader noticed.

    Attributes
    ----------
    data : pandas.DataFrame
        The run table (columns :data:`COLUMNS`, SI, absolute pressures).
    meta : RunMeta
    source : str
        File it was read from.
    gaps : list of Gap
    warnings : list of str
        Data-quality notes (sensor at the end of its range, missing optional
        channel, jitter, salvaged truncated file, ...).
    profile : str
        Name of the bench profile the log was read through ('' for the bench's
        own MCAP and CSV files).
    """

    data: pd.DataFrame
    meta: RunMeta
    source: str
    gaps: list[Gap] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    profile: str = ""

    @property
    def run_id(self) -> str:
        return self.meta.run_id

    @property
    def n_samples(self) -> int:
        return len(self.data)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        t = self.data["t"].to_numpy()
        return float(t[-1] - t[0]) if len(t) else 0.0


def _missing_runs(present: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[i, j)`` where ``present`` is False."""
    missing = ~present
    if not missing.any():
        return []
    edges = np.diff(np.concatenate(([0], missing.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _grid_index(times_ns: np.ndarray, t0: int, period_ns: float) -> np.ndarray:
    return np.rint((times_ns - t0) / period_ns).astype(np.int64)


def assemble(
    meta: RunMeta,
    clock_ns: np.ndarray,
    channels: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]],
    valves: tuple[np.ndarray, np.ndarray],
    source: str,
    warnings: list[str] | None = None,
    bench_sensors: bool = True,
) -> Run:
    """Put decoded channels on the pressure clock and return the run.

    Parameters
    ----------
    meta : RunMeta
    clock_ns : ndarray of int64
        Acquisition times of the pressure channel [ns], non-decreasing.
    channels : dict
        Channel name (keys of :data:`CHANNEL_COLUMNS`) to ``(times_ns, {column:
        values})`` with values already in SI (absolute [Pa], [m], [N], [kg/s]).
        A missing optional channel is simply absent; so is a column a channel
        does not carry (its column is NaN and not counted as a gap).
    valves : (ndarray of int64, ndarray of bool, shape (n, 3))
        Valve event times [ns] and states (val1, val2, val3).
    source : str
    warnings : list of str, optional
        Notes gathered by the reader.
    bench_sensors : bool
        The log is the bench's own: its pressures and force are checked against
        the bench's sensor ranges (:func:`range_flags`). A log read through a
        bench profile is checked against the profile's spans by its reader.

    Returns
    -------
    Run
    """
    warnings = list(warnings or [])
    if len(clock_ns) < 2:
        raise AssemblyError("pressure channel has fewer than 2 samples")
    steps = np.diff(clock_ns)
    positive = steps[steps > 0]
    if len(positive) == 0:
        raise AssemblyError("pressure channel times do not advance")
    period = float(np.median(positive))
    t0 = int(clock_ns[0])
    n = int(_grid_index(clock_ns[-1:], t0, period)[0]) + 1
    if n > MAX_TICKS_PER_SAMPLE * len(clock_ns) + MAX_GAP_TICKS:
        i = int(np.argmax(steps))
        raise AssemblyError(
            f"pressure channel times jump by {steps[i] * 1e-9:.6g} s after sample {i} "
            f"({len(clock_ns)} samples would span {n} ticks of {period * 1e-6:g} ms)"
        )
    t = np.arange(n) * (period * 1e-9)
    table: dict[str, np.ndarray] = {"t": t}
    gaps: list[Gap] = []
    for name, columns in CHANNEL_COLUMNS.items():
        if name not in channels:
            for col in columns:
                table[col] = np.full(n, np.nan)
            continue
        times, values = channels[name]
        idx = _grid_index(times, t0, period)
        off = np.abs((times - t0) - idx * period) > JITTER_FRACTION * period
        if off.any():
            warnings.append(
                f"{name}: {int(off.sum())} sample(s) more than {JITTER_FRACTION:.0%} of a period "
                "off the pressure clock (snapped to the nearest tick)"
            )
        inside = (idx >= 0) & (idx < n)
        if not inside.all():
            warnings.append(
                f"{name}: {int((~inside).sum())} sample(s) outside the pressure "
                "clock's time span (dropped)"
            )
        idx = idx[inside]
        uniq, first = np.unique(idx, return_index=True)
        if len(uniq) < len(idx):
            warnings.append(f"{name}: {len(idx) - len(uniq)} duplicate sample time(s) (first kept)")
        present = np.zeros(n, dtype=bool)
        present[uniq] = True
        for col in columns:
            if col not in values:
                table[col] = np.full(n, np.nan)
                continue
            col_values = np.full(n, np.nan)
            col_values[uniq] = np.asarray(values[col], dtype=float)[inside][first]
            table[col] = col_values
            present &= ~np.isnan(col_values)
        for i, j in _missing_runs(present):
            gaps.append(Gap(name, float(t[i]), float(t[j - 1]), j - i))
    vt, vs = valves
    if len(vt) == 0:
        raise AssemblyError("valves channel has no events")
    _check_required(table, np.asarray(vs))
    pos = np.searchsorted(vt, t0 + np.arange(n) * period + 0.5 * period, side="right") - 1
    if pos[0] < 0:
        warnings.append(
            f"valves: first event {(vt[0] - t0) * 1e-9:.3f} s after the first sample; "
            "the state before it is taken from that event"
        )
    pos = np.clip(pos, 0, None)
    for k, col in enumerate(VALVES):
        table[col] = vs[pos, k].astype(bool)
    data = pd.DataFrame(table, columns=list(COLUMNS))
    warnings.extend(range_flags(data, meta, bench_sensors))
    return Run(data=data, meta=meta, source=source, gaps=gaps, warnings=warnings)


def _check_required(table: dict[str, np.ndarray], states: np.ndarray) -> None:
    """``AssemblyError`` naming every required signal (:data:`pipeline.schema.
    REQUIRED_SENSORS`, the valves) without one valid sample: a channel that is absent,
    empty or all NaN (valve states given as numbers may hold NaN where none was logged)."""
    dead = [c for c in REQUIRED_SENSORS if not np.isfinite(table[c]).any()]
    if states.dtype.kind == "f":
        dead += [v for k, v in enumerate(VALVES) if np.isnan(states[:, k]).all()]
    if dead:
        raise AssemblyError(
            f"required signal(s) {', '.join(dead)} have no valid sample (empty or all NaN); "
            f"a run needs {', '.join(REQUIRED_SENSORS)} and the valves"
        )


def range_flags(data: pd.DataFrame, meta: RunMeta, bench_sensors: bool = True) -> list[str]:
    """Flag sensors at (or beyond) the end of their measuring range.

    The displacement is compared with 0 to the stroke; with ``bench_sensors``
    (the bench's own log) the pressures, as gauge readings, with the bench's
    0 to 1 MPa sensors and the force with its ±3000 N (another bench's sensors
    are checked against its profile: ``profile.span_flags``).
    """
    flags = []
    t = data["t"].to_numpy()

    def flag(col: str, mask: np.ndarray, what: str) -> None:
        if mask.any():
            i = int(np.flatnonzero(mask)[0])
            flags.append(
                f"{col}: sensor {what} for {int(mask.sum())} sample(s), first at {t[i]:.3f} s"
            )

    fs = sensors.PRESSURE.high
    for col in sensors.PRESSURE_COLUMNS if bench_sensors else ():
        gauge = data[col].to_numpy() - meta.ambient_pressure_pa
        flag(
            col,
            gauge >= SATURATION_FRACTION * fs,
            f"at the end of its range (>= {SATURATION_FRACTION * fs / 1e6:.3f} MPa gauge)",
        )
        flag(col, gauge < -0.02 * fs, "below its range (< -0.02 MPa gauge)")
    x = data["x"].to_numpy()
    stroke = meta.stroke_m
    flag("x", (x < -1e-3) | (x > stroke + 1e-3), "outside the stroke (beyond 1 mm)")
    if bench_sensors:
        force = np.abs(data["force"].to_numpy())
        flag(
            "force",
            force >= SATURATION_FRACTION * sensors.FORCE.high,
            f"at the end of its range (>= {SATURATION_FRACTION * sensors.FORCE.high:.0f} N)",
        )
    return flags
