"""What a simulation simulates, apart from its parameters and its solver options.

An :class:`Experiment` is the operating point and how the rig is driven: the logged
valve events to replay (REPLAY) or the bench controller (PREDICT), the output time
grid, the measured supply boundary, the cycles to run. With a parameter set and a
:class:`~pipeline.model.options.SolverOptions` it makes a
:class:`~pipeline.model.simulator.Simulator` (``Simulator.of(experiment, params,
solver=...)``), as PyBaMM's ``Simulation(model, experiment, parameter_values, solver)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.errors import ModelError, ParameterError
from pipeline.model.control import ControllerSettings, ValveSchedule
from pipeline.model.operating import OperatingPoint


@dataclass(frozen=True, eq=False)
class Experiment:
    """The operating point and how the rig is driven [SI].

    Attributes
    ----------
    op : OperatingPoint
        Settings and geometry of the run.
    valves : ValveSchedule or None
        Replay these valve events (REPLAY); None runs the bench controller (PREDICT).
    t : ndarray or None
        Output (= controller tick) times [s], increasing; None: 1 kHz up to the
        schedule's end plus the tail (REPLAY) or to where the controlled run ends
        (PREDICT).
    cycles : int or None
        PREDICT: run exactly this many cycles instead of the bench's stop rules.
    controller : ControllerSettings or None
        Bench controller thresholds (None: the bench's).
    supply : ndarray or None
        REPLAY: the measured supply pressure p_s on ``t`` [Pa abs] as the supply
        line's boundary; NaN samples are filled by linear interpolation.
    """

    op: OperatingPoint
    valves: ValveSchedule | None = None
    t: np.ndarray | None = None
    cycles: int | None = None
    controller: ControllerSettings | None = None
    supply: np.ndarray | None = None

    @property
    def mode(self) -> str:
        """``"replay"`` (logged valve events) or ``"predict"`` (the bench controller)."""
        return "predict" if self.valves is None else "replay"

    @classmethod
    def for_run(
        cls,
        meta,
        table,
        mode: str,
        *,
        controller: ControllerSettings | Mapping[str, float] | None = None,
        t=None,
    ) -> Experiment:
        """The experiment of one recorded run in ``mode`` (``Simulator.for_run``'s).

        Parameters
        ----------
        meta : RunMeta
            The run's metadata (its operating point, :meth:`OperatingPoint.from_meta`).
        table : pandas.DataFrame or None
            REPLAY: the run table, or its columns ``t, val1, val2, val3`` (the logged
            valve events); with a ``p_s`` column [Pa abs] the logged supply pressure is
            the supply line's boundary, so ``t`` must then be the table's own time
            base. PREDICT: not used (may be None).
        mode : {"replay", "predict"}
            Replay the logged valves, or let the bench controller run.
        controller : ControllerSettings or mapping, optional
            PREDICT: controller thresholds, or overrides of the bench's by name.
            REPLAY ignores it.
        t : array_like, optional
            Output times [s]. Default: REPLAY the table's ``t`` column, PREDICT
            1 kHz up to where the controlled run ends.

        Raises
        ------
        ModelError
            Unknown ``mode``, or a REPLAY without the run table.
        ParameterError
            An unknown controller setting.
        """
        valves = supply = settings = None
        if mode == "replay":
            if table is None:
                raise ModelError("replay mode needs the run table's valve columns")
            valves = ValveSchedule.from_table(table)
            if "p_s" in table.columns:
                supply = table["p_s"].to_numpy(dtype=float)
            if t is None:
                t = table["t"].to_numpy(dtype=float)
        elif mode == "predict":
            if isinstance(controller, ControllerSettings):
                settings = controller
            elif controller:
                settings = controller_settings(controller)
        else:
            raise ModelError(f"mode {mode!r}: expected 'replay' or 'predict'")
        if t is not None:
            t = np.asarray(t, dtype=float)
        return cls(
            OperatingPoint.from_meta(meta), valves=valves, t=t, controller=settings, supply=supply
        )


def controller_settings(overrides: Mapping[str, float]) -> ControllerSettings:
    """The bench's controller settings with ``overrides`` by name; ``ParameterError``
    names an unknown one."""
    valid = ControllerSettings.__dataclass_fields__
    unknown = [k for k in overrides if k not in valid]
    if unknown:
        raise ParameterError(f"unknown controller settings {unknown}; valid: {', '.join(valid)}")
    return ControllerSettings(**overrides)
