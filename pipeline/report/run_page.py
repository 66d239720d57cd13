"""One section per run: operating point, measured vs simulated traces, metrics, data quality.

The traces are read, never computed: measured from ``eer ingest``'s run table, simulated
from the run tables ``eer validate`` stored (``sim/`` beside ``metrics.csv``). Each run
gets a static figure (PNG, for the PDF) and an interactive one (plotly, for the HTML).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.constants import P_STD
from pipeline.report import figures as fg
from pipeline.report import interactive as ia
from pipeline.report.campaign import anchor, records
from pipeline.report.inputs import ReportInputs
from pipeline.report.tables import MISSING, Table, num, num_u, text
from pipeline.report.traces import read_measured, read_simulated_file, sim_paths
from pipeline.schema import METRIC_SIGNALS, MODES, RUN_OK
from pipeline.sensors import PRESSURE, PRESSURE_COLUMNS

#: A pressure sample within this distance of the sensor's full scale counts as
#: saturated [Pa] (0.2 % of the 1 MPa range: well inside the 1 % accuracy, so a
#: reading there is the sensor's end stop rather than a real value).
SATURATION_MARGIN_PA = 2.0e3


def quality_notes(data: pd.DataFrame | None, meta: dict, runs_row: dict) -> list[str]:
    """Data-quality notes of a run: gaps, dropped samples, saturated sensors, warnings.

    Parameters
    ----------
    data : DataFrame or None
        Measured run table (pressures absolute [Pa]).
    meta : dict
        ``eer.run`` metadata, with the ``eer.ingest`` record under ``_ingest``.
    runs_row : dict
        The run's row of ``runs.csv`` (may be empty).
    """
    notes = []
    ingest = meta.get("_ingest") or {}
    gaps = ingest.get("gaps") or []
    for g in gaps[:12]:
        if isinstance(g, dict):
            notes.append(
                f"gap in {g.get('channel', '?')}: {num(g.get('t_start'), '.3f')} s to "
                f"{num(g.get('t_end'), '.3f')} s ({g.get('n_missing', '?')} samples)"
            )
        else:
            notes.append(f"gap: {g}")
    if len(gaps) > 12:
        notes.append(f"… and {len(gaps) - 12} more gaps")
    for w in ingest.get("warnings") or []:
        notes.append(f"warning: {w}")
    if not ingest:
        for key in ("gaps", "warnings"):
            val = runs_row.get(key)
            if isinstance(val, str) and val.strip() and val.strip() not in ("0", "[]"):
                notes.append(f"{key}: {val}")
    if data is not None:
        p_amb = float(meta.get("ambient_pressure_pa") or P_STD)
        for col in (*PRESSURE_COLUMNS, "x", "force", "q_supply", "q_tank"):
            if col not in data:
                continue
            values = data[col].to_numpy(float)
            n_nan = int(np.isnan(values).sum())
            if n_nan and not gaps:
                notes.append(f"{col}: {n_nan} missing samples")
            if col in PRESSURE_COLUMNS:
                top = p_amb + PRESSURE.high - SATURATION_MARGIN_PA
                n_sat = int((values >= top).sum())
                if n_sat:
                    notes.append(
                        f"{col}: {n_sat} samples at the sensor's full scale "
                        f"({PRESSURE.high / 1e5:g} bar g), saturated"
                    )
    return notes


def _metrics_table(rows: list[dict]) -> Table | None:
    if not rows:
        return None
    table = Table(
        [
            "mode",
            "split",
            *[f"{s} [%]" for s in METRIC_SIGNALS],
            *[f"cyc {s} [%]" for s in METRIC_SIGNALS],
            "t3 err [%]",
            "cycles sim/exp",
            "p_t end err [bar]",
            "η exp/sim [%]",
        ]
    )
    for r in sorted(rows, key=lambda r: MODES.index(r["mode"]) if r["mode"] in MODES else 9):
        table.add(
            [
                str(r["mode"]),
                str(r.get("split", MISSING)),
                *[num(r.get(f"nrmse_{s}"), ".2f", 100.0) for s in METRIC_SIGNALS],
                *[num(r.get(f"nrmse_cyc_{s}"), ".2f", 100.0) for s in METRIC_SIGNALS],
                num(r.get("t_3cycles_err_pct"), "+.2f"),
                f"{num(r.get('cycles_to_setting_sim'), '.0f')} / "
                f"{num(r.get('cycles_to_setting_exp'), '.0f')}",
                num(r.get("p_t_end_err_bar"), "+.3f"),
                f"{num(r.get('efficiency_exp'), '.1f', 100.0)} / "
                f"{num(r.get('efficiency_sim'), '.1f', 100.0)}",
            ]
        )
    return table


def run_section(
    inputs: ReportInputs,
    run_id: str,
    op_row: dict,
    meta: dict,
    split: str | None,
    sim_dir: Path,
    n_points: int | None = None,
) -> dict:
    """One run: operating point, traces vs simulation with residuals, metrics, data quality.

    Parameters
    ----------
    inputs : ReportInputs
        The stored results.
    run_id : str
        The run.
    op_row : dict
        Its operating point (see :func:`operating_points`).
    meta : dict
        Its ``eer.run`` metadata (with ``_ingest``).
    split : str or None
        ``fit``, ``holdout`` or None.
    sim_dir : Path
        Folder of the simulated traces stored by ``eer validate``.
    n_points : int, optional
        Points per trace of the interactive figure (default: every sample).
    """
    runs_row = (records(inputs.runs, run_id) or [{}])[0]
    notes: list[str] = []
    status = str(runs_row.get("status", RUN_OK) or RUN_OK)
    error = runs_row.get("error")
    path = inputs.runs_dir / f"{run_id}.parquet"
    measured = None
    if path.is_file():
        try:
            measured = read_measured(path, run_id)
        except (OSError, ValueError) as exc:
            notes.append(f"run table not readable: {path}: {exc}")
    elif status.lower() == RUN_OK and not isinstance(error, str):
        notes.append(f"no run table: {path} does not exist")
    if isinstance(error, str) and error.strip():
        notes.append(f"ingest: {error}")
    simulated = _stored_traces(sim_dir, run_id, notes) if measured is not None else {}
    fig_uri = plot = None
    if measured is not None:
        p_amb = measured.ambient_pressure_pa
        axes = fg.plot_run_traces(measured.data, simulated, p_amb)
        fig_uri = fg.png_data_uri(axes.flat[0].figure)
        fig = ia.run_figure(measured.data, simulated, p_amb, n_points=n_points)
        grids = {"measured": ia.time_grid(measured.data["t"])}
        grids.update({mode: ia.time_grid(sim["t"]) for mode, sim in simulated.items()})
        plot = ia.spec_json(ia.page_spec(fig, grids))
    er = (records(inputs.energy_runs, run_id) or [{}])[0]
    eff = num_u(er.get("efficiency"), er.get("efficiency_u"), ".1f", 100.0)
    facts = [
        ("supply", f"{num(op_row.get('supply_pressure_bar'), 'g')} bar"),
        ("critical", f"{num(op_row.get('critical_pressure_bar'), 'g')} bar"),
        ("tank", f"{num(op_row.get('tank_volume_l'), 'g')} L"),
        ("load", f"{num(op_row.get('load_mass_kg'), 'g')} kg"),
        ("recovery", text(bool(op_row.get("recovery", True)))),
        ("split", split or MISSING),
        ("date", str(meta.get("date") or runs_row.get("date") or MISSING)),
        ("cycles", num(er.get("n_cycles", runs_row.get("n_cycles")), ".0f")),
        ("η", eff + " %" if eff != MISSING else eff),
    ]
    if meta.get("notes"):
        facts.append(("notes", str(meta["notes"])))
    mrows = records(inputs.metrics, run_id)
    headline = ""
    replay = [r for r in mrows if r.get("mode") == "replay"]
    if replay:
        headline = "replay NRMSE " + ", ".join(
            f"{s} {num(replay[0].get(f'nrmse_{s}'), '.2f', 100.0)} %" for s in METRIC_SIGNALS
        )
    return {
        "run_id": run_id,
        "anchor": anchor(run_id),
        "failed": measured is None,
        "facts": facts,
        "fig_uri": fig_uri,
        "plot": plot,
        "metrics": _metrics_table(mrows),
        "quality": quality_notes(measured.data if measured else None, meta, runs_row),
        "notes": notes,
        "headline": headline,
        "source": str(
            runs_row.get("source") or (measured.ingest.get("source") if measured else "") or ""
        ),
    }


def _stored_traces(sim_dir: Path, run_id: str, notes: list[str]) -> dict[str, pd.DataFrame]:
    """The run's simulated tables stored by ``eer validate``, by mode; notes what is missing."""
    found = sim_paths(sim_dir, run_id)
    traces = {}
    for mode, p in found.items():
        try:
            traces[mode] = read_simulated_file(p)
        except (OSError, ValueError) as exc:
            notes.append(f"{mode} trace not readable: {p}: {exc}")
    missing = [m for m in MODES if m not in found]
    if missing and not found:
        notes.append(
            f"no simulated traces stored for this run in {sim_dir} (`eer validate` writes "
            "them there); measured signals only"
        )
    elif missing:
        notes.append(f"no stored {' or '.join(missing)} trace in {sim_dir}")
    return traces


def run_section_task(task: tuple) -> dict:
    """:func:`run_section` of one argument tuple (picklable, for ``pipeline.parallel``)."""
    return run_section(*task)
