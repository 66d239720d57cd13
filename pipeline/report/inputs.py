"""Load the stored results a report is made of, and say which ones are missing.

The report reads only what the other steps wrote (``runs.csv`` and the run
Parquet files of ``eer ingest``, the CSV files of ``eer energy``,
``params.json`` of ``eer fit``, ``metrics.csv`` and the simulated traces of
``eer validate``). A missing or unreadable input is not an error: it leaves the
field ``None`` and a note under the section it belongs to, which the report
prints where the content would have been.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pipeline.fit_record import FitRecordError, fit_record
from pipeline.paths import DEFAULT

#: The report's sections (anchors), in order; ``notes`` are keyed by these.
SECTIONS = ("summary", "parameters", "energy", "validation", "runs", "methods")

#: Columns a file must have to be used (others are optional, shown when present).
REQUIRED = {
    "runs.csv": ("run_id",),
    "energy_runs.csv": ("run_id", "efficiency"),
    "energy_cycles.csv": ("run_id", "cycle", "p_t_end_bar"),
    "paper_tables.csv": (),
    "metrics.csv": ("run_id", "mode"),
}


@dataclass
class ReportInputs:
    """Everything the report shows, as read from disk.

    Attributes
    ----------
    runs_dir, energy_dir : Path
        Folders of ``eer ingest`` and ``eer energy`` output.
    params_path, metrics_path : Path
        ``params.json`` of ``eer fit``, ``metrics.csv`` of ``eer validate``.
    runs : DataFrame or None
        ``runs.csv`` (one row per run, failed reads included).
    energy_runs, energy_cycles, paper_tables : DataFrame or None
        The energy step's tables.
    params : dict or None
        ``params.json`` as parsed JSON.
    metrics : DataFrame or None
        ``metrics.csv`` (one row per run and mode).
    notes : dict of str to list of str
        Per section, what is missing or could not be read.
    """

    runs_dir: Path
    energy_dir: Path
    params_path: Path
    metrics_path: Path
    runs: pd.DataFrame | None = None
    energy_runs: pd.DataFrame | None = None
    energy_cycles: pd.DataFrame | None = None
    paper_tables: pd.DataFrame | None = None
    params: dict | None = None
    metrics: pd.DataFrame | None = None
    #: identify.json of ``eer identify`` (None where missing)
    identify: dict | None = None
    notes: dict[str, list[str]] = field(default_factory=lambda: {s: [] for s in SECTIONS})

    def note(self, section: str, text: str) -> None:
        """Record ``text`` under ``section`` (once)."""
        if text not in self.notes[section]:
            self.notes[section].append(text)

    def run_ids(self) -> list[str]:
        """Return every run the report has a section for, sorted by operating point.

        Runs listed in ``runs.csv`` (read or failed), or else the run Parquet
        files found in ``runs_dir``, plus any run named only in ``metrics.csv``.
        """
        ids: list[str] = []
        if self.runs is not None:
            ids.extend(self.runs["run_id"].astype(str))
        else:
            ids.extend(p.stem for p in sorted(self.runs_dir.glob("*.parquet")))
        if self.metrics is not None:
            ids.extend(self.metrics["run_id"].astype(str))
        ids = list(dict.fromkeys(ids))
        return sorted(ids, key=self._sort_key)

    def _sort_key(self, run_id: str):
        for frame in (self.runs, self.energy_runs):
            if frame is None or "supply_pressure_bar" not in frame:
                continue
            row = frame[frame["run_id"].astype(str) == run_id]
            if len(row):
                r = row.iloc[0]
                return (
                    0,
                    float(r.get("supply_pressure_bar", 0.0)),
                    float(r.get("critical_pressure_bar", 0.0)),
                    float(r.get("tank_volume_l", 0.0)),
                    run_id,
                )
        return (1, 0.0, 0.0, 0.0, run_id)


def missing_notes(inputs: ReportInputs) -> list[str]:
    """Every note on an input that is missing or could not be read, in section order."""
    return [text for notes in inputs.notes.values() for text in notes]


def nothing_to_report(inputs: ReportInputs) -> bool:
    """True when none of the report's inputs could be read (no runs.csv and no run
    table, no energy table, no params.json, no metrics.csv): nothing to report."""
    tables = (inputs.runs, inputs.energy_runs, inputs.energy_cycles, inputs.paper_tables)
    read = any(t is not None for t in tables) or inputs.params is not None
    return not (read or inputs.metrics is not None or inputs.run_ids())


def _read_table(inputs: ReportInputs, path: Path, section: str, what: str) -> pd.DataFrame | None:
    """Read a CSV result or record why it is not there."""
    name = path.name
    if not path.is_file():
        inputs.note(section, f"{what} not available: {path} does not exist.")
        return None
    try:
        frame = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        inputs.note(section, f"{what} not usable: {path}: {exc}")
        return None
    missing = [c for c in REQUIRED.get(name, ()) if c not in frame.columns]
    if missing:
        inputs.note(section, f"{what} not usable: {path} lacks column(s) {', '.join(missing)}.")
        return None
    if "run_id" in frame:
        frame["run_id"] = frame["run_id"].astype(str)
    return frame


def _read_params(inputs: ReportInputs, path: Path) -> dict | None:
    if not path.is_file():
        inputs.note("parameters", f"No fitted parameters: {path} does not exist (run `eer fit`).")
        return None
    try:
        params = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        inputs.note("parameters", f"Fitted parameters not usable: {path}: {exc}")
        return None
    if not isinstance(params, dict) or not isinstance(params.get("parameters"), dict):
        inputs.note("parameters", f"Fitted parameters not usable: {path} has no 'parameters' map.")
        return None
    try:
        fit_record(params, str(path))  # the shapes the sections rely on
    except FitRecordError as exc:
        inputs.note("parameters", f"Fitted parameters not usable: {exc}")
        return None
    return params


def load_inputs(
    runs_dir: str | Path = DEFAULT.runs,
    energy_dir: str | Path = DEFAULT.energy,
    params_path: str | Path = DEFAULT.params,
    metrics_path: str | Path = DEFAULT.metrics_csv,
    identify_dir: str | Path | None = None,
) -> ReportInputs:
    """Read every stored result the report uses; never raises for a missing one.

    Parameters
    ----------
    runs_dir : str or Path
        Output folder of ``eer ingest`` (``runs.csv``, ``<run_id>.parquet``).
    energy_dir : str or Path
        Output folder of ``eer energy``.
    params_path : str or Path
        ``params.json`` of ``eer fit``.
    metrics_path : str or Path
        ``metrics.csv`` of ``eer validate``.
    identify_dir : str or Path or None
        Output folder of ``eer identify`` (``identify.json``); None: not read.

    Returns
    -------
    ReportInputs
        The tables (``None`` where missing) and the notes on what is missing.
    """
    inputs = ReportInputs(Path(runs_dir), Path(energy_dir), Path(params_path), Path(metrics_path))
    inputs.runs = _read_table(inputs, inputs.runs_dir / "runs.csv", "summary", "Run list")
    inputs.energy_runs = _read_table(
        inputs, inputs.energy_dir / "energy_runs.csv", "energy", "Per-run energy"
    )
    inputs.energy_cycles = _read_table(
        inputs, inputs.energy_dir / "energy_cycles.csv", "energy", "Per-cycle energy"
    )
    inputs.paper_tables = _read_table(
        inputs, inputs.energy_dir / "paper_tables.csv", "energy", "Comparison with the paper"
    )
    inputs.params = _read_params(inputs, inputs.params_path)
    inputs.metrics = _read_table(inputs, inputs.metrics_path, "validation", "Validation metrics")
    if identify_dir is not None:
        inputs.identify = _read_identify(inputs, Path(identify_dir))
    return inputs


def _read_identify(inputs: ReportInputs, folder: Path) -> dict | None:
    """identify.json of ``folder``, or None with a note."""
    from pipeline.errors import InputError
    from pipeline.identify.record import read_identify

    try:
        return read_identify(folder)
    except InputError as exc:
        inputs.note("parameters", f"Direct identification: {exc}")
        return None

