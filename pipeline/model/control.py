"""Valve control of the model: the bench controller's settings, or a replayed schedule."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pipeline.errors import ModelError
from pipeline.model.layout import K_NAMES


@dataclass(frozen=True)
class ControllerSettings:
    """Thresholds of the bench controller (raw_data/README.md) [SI].

    Attributes
    ----------
    idle_s : float
        Idle logging before the first extension [s].
    x_extended_m : float or None
        Position that counts as extended [m]; None (default): the declared stroke
        less ``end_margin_m`` (199.5 mm on the sample campaign's 200 mm cylinder).
    dwell_s : float
        Dwell at either end [s].
    wait_fraction : float
        After the dwell, wait for the driving chamber to reach this fraction
        of the supply setting (gauge) ...
    wait_timeout_s : float
        ... or this long since the end position was reached [s].
    val1_margin_pa : float
        Val1 opens on a retraction if p_s - p_t > p_b + this margin [Pa].
    lowpass_tau_s : float
        Time constant of the first-order low-pass on p_s and p_t [s].
    watchdog_start_s, watchdog_window_s, watchdog_min_travel_m : float
        Recovery watchdog: after ``watchdog_start_s`` of the stroke, fire when
        the piston moved less than ``watchdog_min_travel_m`` in the last
        ``watchdog_window_s`` [s, s, m] ...
    watchdog_max_stroke_s : float
        ... or when the stroke has lasted this long [s]. Latched.
    x_retracted_m : float or None
        Position that counts as retracted [m]; None (default): ``end_margin_m``.
    max_cycles : int
        Most cycles of a recovery run.
    conventional_cycles : int
        Cycles of a run with ``recovery=False``.
    extra_cycles : int
        Cycles run after the one in which the setting was reached.
    tail_s : float
        Logging after all valves went off [s].
    tick_s : float
        Controller and logging period [s].
    max_duration_s : float
        Safety limit of a predicted run [s].
    end_margin_m : float
        Distance from either end of the stroke that counts as arrived, where
        ``x_extended_m`` or ``x_retracted_m`` is None [m].
    """

    idle_s: float = 0.4
    x_extended_m: float | None = None
    dwell_s: float = 0.15
    wait_fraction: float = 0.9
    wait_timeout_s: float = 0.5
    val1_margin_pa: float = 5000.0
    lowpass_tau_s: float = 0.01
    watchdog_start_s: float = 0.6
    watchdog_window_s: float = 0.4
    watchdog_min_travel_m: float = 0.002
    watchdog_max_stroke_s: float = 2.2
    x_retracted_m: float | None = None
    max_cycles: int = 10
    conventional_cycles: int = 4
    extra_cycles: int = 1
    tail_s: float = 0.2
    tick_s: float = 0.001
    max_duration_s: float = 60.0
    end_margin_m: float = 0.0005

    def end_positions(self, stroke_m: float) -> tuple[float, float]:
        """The positions that count as extended and as retracted on a cylinder of
        stroke ``stroke_m`` [m].

        Raises
        ------
        ModelError
            The retracted position is not below the extended one.
        """
        x_ext = stroke_m - self.end_margin_m if self.x_extended_m is None else self.x_extended_m
        x_ret = self.end_margin_m if self.x_retracted_m is None else self.x_retracted_m
        if not 0.0 <= x_ret < x_ext <= stroke_m:
            raise ModelError(
                f"controller end positions {x_ret * 1e3:g} mm (retracted) and "
                f"{x_ext * 1e3:g} mm (extended) do not lie in order within the "
                f"{stroke_m * 1e3:g} mm stroke"
            )
        return float(x_ext), float(x_ret)

    def vector(self, stroke_m: float = 0.2) -> np.ndarray:
        """The kernel's controller vector (layout.K_NAMES) for a cylinder of stroke
        ``stroke_m`` [m] (default the sample campaign's 0.2 m)."""
        x_ext, x_ret = self.end_positions(stroke_m)
        values = {**asdict(self), "x_extended_m": x_ext, "x_retracted_m": x_ret}
        return np.array([values[name] for name in K_NAMES], dtype=np.float64)


@dataclass(frozen=True)
class ValveSchedule:
    """Logged valve events of a run, replayed by the model (REPLAY mode).

    Attributes
    ----------
    t : ndarray
        Event times [s], increasing; the first is the state at the start.
    states : ndarray
        (n_events, 3) float array, val1, val2, val3 after each event (1.0 energised).
    """

    t: np.ndarray
    states: np.ndarray

    @classmethod
    def from_table(cls, data) -> ValveSchedule:
        """Events of a run table (columns t, val1, val2, val3): the first row and every change."""
        try:
            t = np.asarray(data["t"], dtype=np.float64)
            v = np.column_stack(
                [
                    np.asarray(data[c], dtype=bool).astype(np.float64)
                    for c in ("val1", "val2", "val3")
                ]
            )
        except KeyError as exc:
            raise ModelError(f"valve schedule: run table lacks column {exc}") from exc
        if t.size == 0:
            raise ModelError("valve schedule: the run table is empty")
        if np.any(np.diff(t) <= 0):
            raise ModelError("valve schedule: times are not increasing")
        change = np.ones(t.size, dtype=bool)
        change[1:] = np.any(v[1:] != v[:-1], axis=1)
        return cls(t[change].copy(), np.ascontiguousarray(v[change]))

    @property
    def t_end(self) -> float:
        """Time of the last event [s]."""
        return float(self.t[-1])


def controller_commands(data, op, controller: ControllerSettings | None = None):
    """Run the bench controller on measured signals, e.g. a recorded run table.

    What the model's PREDICT mode does at every tick, applied to the bench's own
    measurements: on the sample campaign it reproduces the logged valve events
    (see tests/test_model.py and docs/model.md).

    Parameters
    ----------
    data : pandas.DataFrame
        Run table (columns t, x, p_a, p_b, p_s, p_t) [SI, absolute pressures];
        NaN samples hold the last valid value.
    op : OperatingPoint
        Settings of the run.
    controller : ControllerSettings, optional
        Thresholds (default: the bench's).

    Returns
    -------
    commands : ndarray
        (n, 3) bool, val1..val3 commanded after each sample.
    n_end : int
        Samples until the controller ended the run (all valves off plus the tail).
    """
    from pipeline.model.controller_kernel import run_controller
    from pipeline.model.kernel_args import Target

    k = (controller or ControllerSettings()).vector(op.stroke_m)
    cols = [
        np.ascontiguousarray(data[c].to_numpy(dtype=np.float64))
        for c in ("t", "x", "p_a", "p_b", "p_s", "p_t")
    ]
    target = Target(
        setting=float(op.supply_gauge_pa),
        p_crit=float(op.critical_pa),
        recovery=bool(op.recovery),
        n_cycles=0,
    )
    cmd, n_end = run_controller(*cols, float(op.ambient_pressure_pa), target, k)
    return cmd > 0.5, int(n_end)
