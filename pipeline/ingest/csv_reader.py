"""Reader of the logger's CSV export: ``<run_id>.csv`` + ``<run_id>.json`` sidecar.

Pressures in the CSV are gauge [bar], displacement [mm], force [N], flows
L/min ANR, valves 0/1 (bench-log-format.md). Rows with missing values are
dropped samples: kept as NaN and reported as gaps, never interpolated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson
import pandas as pd

from pipeline.errors import InputError
from pipeline.ingest import units
from pipeline.ingest.meta import MetaError, parse_meta
from pipeline.ingest.run import AssemblyError, Run, assemble

#: The export's header, in order.
CSV_COLUMNS = (
    "time_s",
    "p_a_bar",
    "p_b_bar",
    "p_t_bar",
    "p_s_bar",
    "x_mm",
    "force_n",
    "q_supply_lpm",
    "q_tank_lpm",
    "val1",
    "val2",
    "val3",
)
#: The export's sensor columns (everything but time and the valves).
SENSOR_COLUMNS = CSV_COLUMNS[1:9]


def sidecar_path(path: Path) -> Path:
    """The JSON sidecar of a CSV export."""
    return path.with_suffix(".json")


def read_sidecar(path: Path) -> dict:
    """Read the ``eer.run`` keys from the sidecar of ``path`` (a CSV file)."""
    side = sidecar_path(path)
    try:
        raw = side.read_bytes()
    except FileNotFoundError:
        raise InputError(path, f"its JSON sidecar {side.name} is missing") from None
    try:
        obj = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise InputError(side, f"sidecar is not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise InputError(side, "sidecar is not a JSON object of eer.run keys")
    return obj


def read_csv(path: str | Path) -> Run:
    """Read one CSV export (and its sidecar) into a :class:`Run` (SI, absolute).

    Raises
    ------
    InputError
        Empty file, missing column, unparsable value, times that go
        backwards, bad sidecar.
    """
    path = Path(path)
    obj = read_sidecar(path)
    rig = obj.pop("eer.rig", None) if isinstance(obj.get("eer.rig"), dict) else None
    try:
        meta, warnings = parse_meta(obj, rig)
    except MetaError as exc:
        raise InputError(sidecar_path(path), str(exc)) from None
    if path.stat().st_size == 0:
        raise InputError(path, "empty file (0 bytes)")
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise InputError(path, f"not a readable CSV ({str(exc).splitlines()[0]})") from None
    missing = [c for c in CSV_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(path, f"missing column(s) {', '.join(missing)}")
    if len(frame) < 2:
        raise InputError(path, f"has {len(frame)} data row(s); a run needs at least 2")
    num = {}
    for col in CSV_COLUMNS:
        text = frame[col].str.strip()
        values = pd.to_numeric(text.where(text != ""), errors="coerce")
        bad = values.isna() & (text != "") & (text.str.lower() != "nan")
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(path, f"row {i + 2}, column {col}: {text.iloc[i]!r} is not a number")
        num[col] = values.to_numpy(dtype=float)
    t = num["time_s"]
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise InputError(path, f"row {i + 2}: time_s is missing")
    back = np.flatnonzero(np.diff(t) < 0)
    if len(back):
        raise InputError(
            path,
            f"times go backwards at row {int(back[0]) + 3} "
            f"({t[back[0] + 1]} s after {t[back[0]]} s)",
        )
    nan_rows = np.isnan(np.column_stack([num[c] for c in SENSOR_COLUMNS])).any(axis=1)
    if nan_rows.any():
        warnings.append(
            f"{int(nan_rows.sum())} CSV row(s) with missing sensor values (kept as dropped samples)"
        )
    valves = np.column_stack([num[c] for c in ("val1", "val2", "val3")])
    bad_valve = ~np.isin(valves, (0.0, 1.0)) & ~np.isnan(valves)
    if bad_valve.any():
        i, k = (int(v[0]) for v in np.nonzero(bad_valve))
        raise InputError(path, f"row {i + 2}: val{k + 1} = {valves[i, k]:g} is not 0 or 1")
    # Valve states are logged on every row; rows without them carry the last known state.
    valves = pd.DataFrame(valves).ffill().bfill().to_numpy()
    t_ns = np.rint(t * 1e9).astype(np.int64)
    p_amb = meta.ambient_pressure_pa
    scale, offset = units.pressure_to_pa_abs("bar", "gauge", p_amb)
    q = units.flow_to_kg_s("L/min", "ANR")
    m = units.length_to_m("mm")
    ok = ~nan_rows
    channels = {
        "pressure": (
            t_ns[ok],
            {c: num[f"{c}_bar"][ok] * scale + offset for c in ("p_a", "p_b", "p_t", "p_s")},
        ),
        "displacement": (t_ns[ok], {"x": num["x_mm"][ok] * m}),
        "force": (t_ns[ok], {"force": num["force_n"][ok]}),
        "flow": (
            t_ns[ok],
            {"q_supply": num["q_supply_lpm"][ok] * q, "q_tank": num["q_tank_lpm"][ok] * q},
        ),
    }
    # The pressure clock must span the whole export, dropped rows included.
    clock = t_ns[ok]
    if len(clock) < 2:
        raise InputError(path, "fewer than 2 rows with all sensor values")
    change = np.concatenate(([True], (np.diff(valves, axis=0) != 0).any(axis=1)))
    try:
        # the states as numbers: a valve column without one value stays NaN and is refused
        return assemble(meta, clock, channels, (t_ns[change], valves[change]), str(path), warnings)
    except AssemblyError as exc:
        raise InputError(path, str(exc)) from None
