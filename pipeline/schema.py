"""The facts every step's files share: signals, run-table columns, factors, status values.

One definition each; ingest, model, validate, report, design and the workflow import
them from here (docs/contracts.md describes the files they name). This module holds
names only: no I/O, no dependency on any other part of the pipeline.
"""

from __future__ import annotations

# ---- the run table (ingest output, simulation output) -----------------------------------

#: Columns of the run table, in order.
RUN_COLUMNS = (
    "t",
    "p_a",
    "p_b",
    "p_t",
    "p_s",
    "x",
    "force",
    "q_supply",
    "q_tank",
    "val1",
    "val2",
    "val3",
)
#: SI unit of each run-table column (pressures absolute; ``bool`` for a valve state).
RUN_COLUMN_UNITS = {
    "t": "s",
    "p_a": "Pa",
    "p_b": "Pa",
    "p_t": "Pa",
    "p_s": "Pa",
    "x": "m",
    "force": "N",
    "q_supply": "kg/s",
    "q_tank": "kg/s",
    "val1": "bool",
    "val2": "bool",
    "val3": "bool",
}
#: Valve columns of the run table (val1 extend, val2 retract, val3 exhaust to the tank).
VALVES = ("val1", "val2", "val3")
#: Pressure columns of the run table [Pa absolute].
PRESSURE_COLUMNS = ("p_a", "p_b", "p_t", "p_s")
#: The simulator's output row: the run-table columns after ``t``.
OUTPUT_SIGNALS = RUN_COLUMNS[1:]
#: Signals a run may lack (the bench contract's force and flow meters; NaN when absent).
OPTIONAL_SIGNALS = ("force", "q_supply", "q_tank")
#: Sensor columns every run needs at least one valid sample of (the valves are required
#: too); a run whose required channel is empty or all NaN is refused
REQUIRED_SENSORS = tuple(s for s in OUTPUT_SIGNALS if s not in (*OPTIONAL_SIGNALS, *VALVES))

# ---- signals compared between experiment and simulation ---------------------------------

#: Signals scored by ``eer validate`` (metrics.csv ``nrmse_<signal>``, ``nrmse_cyc_<signal>``)
#: and summarised by the report and ``eer run``.
METRIC_SIGNALS = ("x", "p_a", "p_b", "p_t")
#: Signals the report draws measured against simulated (the scored ones and the supply).
TRACE_SIGNALS = (*METRIC_SIGNALS, "p_s")
#: Signals of a run's interactive figure and of the calibration's simulated traces.
RUN_SIGNALS = (*TRACE_SIGNALS, "force")

# ---- the campaign ---------------------------------------------------------------------------

#: Factors of the bench's factorial campaign (runs.csv / ``eer.run`` keys, bench units:
#: supply pressure [bar gauge], critical pressure [bar], tank volume [L]).
CAMPAIGN_FACTORS = ("supply_pressure_bar", "critical_pressure_bar", "tank_volume_l")
#: Factors a design may vary: the campaign's and the load mass [kg].
FACTORS = (*CAMPAIGN_FACTORS, "load_mass_kg")
#: Unit of each factor as the files state it.
FACTOR_UNITS = {
    "supply_pressure_bar": "bar",
    "critical_pressure_bar": "bar",
    "tank_volume_l": "L",
    "load_mass_kg": "kg",
}
#: Simulation modes of ``eer validate`` (metrics.csv ``mode``; ``sim/<run_id>.<mode>.parquet``).
MODES = ("replay", "predict")
#: Splits of a run (metrics.csv ``split``): fitted on, held out, or neither.
SPLIT_FIT = "fit"
SPLIT_HOLDOUT = "holdout"
SPLIT_UNSEEN = "unseen"

# ---- status values ---------------------------------------------------------------------------

#: ``status`` of a run's row in runs.csv, energy_runs.csv, metrics.csv, design.csv.
RUN_OK = "ok"
RUN_FAILED = "failed"
#: ``fit.status`` of params.json: a converged fit.
FIT_STATUS_OK = "success"
#: ``fit.status`` of a fit stopped by ``local.max_nfev`` with ``local.accept_nfev_limit:
#: true``: written, marked, ``success`` false; ``eer validate`` accepts it with a warning.
FIT_STATUS_NFEV = "stopped-at-nfev-limit"

# ---- files eer fit writes beside params.json --------------------------------------------

#: The measured friction map (pipeline.identify.friction_map; docs/contracts.md).
FRICTION_MAP_FILE = "friction_map.csv"
#: the direct identification of ``eer identify`` (pipeline/identify)
IDENTIFY_FILE = "identify.json"
