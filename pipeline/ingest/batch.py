"""Batch ingest: every file read, checked and written on its own; failures isolated.

``ingest_file`` is a pure function of paths (it runs in a worker process or
on a Dask worker); ``ingest`` maps it over a batch and writes ``runs.csv``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.atomic import write_csv
from pipeline.cycles import find_cycles
from pipeline.errors import EERError, InputError
from pipeline.ingest.profile import Profile, load_profile
from pipeline.ingest.reader import read_run, run_files
from pipeline.ingest.store import write_table
from pipeline.parallel import map_runs
from pipeline.paths import DEFAULT
from pipeline.schema import RUN_FAILED, RUN_OK

#: A folder's own bench profile (read when no --profile is given).
FOLDER_PROFILE = "bench.yaml"
#: Columns of runs.csv (the first contract), then the ones we add.
RUNS_COLUMNS = (
    "run_id",
    "source",
    "supply_pressure_bar",
    "critical_pressure_bar",
    "tank_volume_l",
    "load_mass_kg",
    "recovery",
    "n_samples",
    "duration_s",
    "n_cycles",
    "gaps",
    "warnings",
    "status",
    "error",
    "gap_samples",
    "gap_details",
    "date",
    "rig",
    "profile",
)


@dataclass
class IngestResult:
    """What happened to one input file (a row of runs.csv)."""

    path: str
    row: dict = field(default_factory=dict)
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def _row(run, n_cycles: int) -> dict:
    m = run.meta
    return {
        "run_id": m.run_id,
        "source": run.source,
        "supply_pressure_bar": m.supply_pressure_bar,
        "critical_pressure_bar": m.critical_pressure_bar,
        "tank_volume_l": m.tank_volume_l,
        "load_mass_kg": m.load_mass_kg,
        "recovery": m.recovery,
        "n_samples": run.n_samples,
        "duration_s": round(run.duration_s, 6),
        "n_cycles": n_cycles,
        "gaps": len(run.gaps),
        "warnings": "; ".join(run.warnings),
        "status": RUN_OK,
        "error": "",
        "gap_samples": int(sum(g.n_missing for g in run.gaps)),
        "gap_details": "; ".join(map(str, run.gaps)),
        "date": m.date,
        "rig": m.rig,
        "profile": run.profile,
    }


def ingest_file(task: tuple) -> IngestResult:
    """Read one bench log and write ``<out>/<run_id>.parquet``.

    Parameters
    ----------
    task : (str, str, bool) or (str, str, bool, Profile or None)
        Input file, output folder, salvage flag and the bench profile, if any.

    Returns
    -------
    IngestResult
        The runs.csv row, or the error (``FILE: defect``) - never raises for bad input.
    """
    path, out_dir, salvage, *rest = task
    profile = rest[0] if rest else None
    try:
        run = read_run(path, salvage=salvage, profile=profile)
        cycles = find_cycles(run.data, stroke=run.meta.stroke_m)
        write_table(run, Path(out_dir) / f"{run.run_id}.parquet")
        return IngestResult(path, _row(run, len(cycles)))
    except InputError as exc:
        return IngestResult(path, error=str(exc))
    except EERError as exc:
        return IngestResult(path, error=f"{path}: {exc}")
    except Exception as exc:  # a defect we did not foresee must still not stop the batch
        return IngestResult(path, error=f"{path}: unexpected {type(exc).__name__}: {exc}")


def profiled_files(paths, profile=None) -> dict[Path, Profile | None]:
    """The run files of ``paths`` and the bench profile each is read through.

    ``profile`` (a Profile or its file) applies to every input; without it a
    folder holding a ``bench.yaml`` (:data:`FOLDER_PROFILE`) is read through that
    profile: the profile lives with the logs it describes, and is a dependency of
    whatever depends on the folder (DVC's ``raw_data``). A folder is searched for
    MCAP files and the profile's log endings (without a profile: MCAP and CSV).

    Raises
    ------
    ProfileError
        A profile that breaks the schema (before any file is read).
    """
    if profile is not None and not isinstance(profile, Profile):
        profile = load_profile(profile)
    out: dict[Path, Profile | None] = {}
    for p in map(Path, paths):
        prof = profile
        if prof is None and p.is_dir() and (p / FOLDER_PROFILE).is_file():
            prof = load_profile(p / FOLDER_PROFILE)
        for f in run_files([p], _log_suffixes(prof)):
            out.setdefault(f, prof)
    return out


def _log_suffixes(profile: Profile | None) -> tuple[str, ...]:
    """The endings of the logs a folder is searched for (with a profile: its formats')."""
    return (".mcap", *profile.suffixes()) if profile else (".mcap", ".csv")


def find_logs(paths, profile=None) -> dict[Path, Profile | None]:
    """:func:`profiled_files`, refusing a batch in which no bench log was found.

    Raises
    ------
    InputError
        No file given and no log in the folders given (naming the endings looked for).
    ProfileError
        A profile that breaks the schema.
    """
    if profile is not None and not isinstance(profile, Profile):
        profile = load_profile(profile)
    paths = [Path(p) for p in paths]
    found = profiled_files(paths, profile)
    if not found:
        looked = "/".join(s.lstrip(".") for s in _log_suffixes(profile))
        hint = "" if profile else "; TDMS and LVM logs are read through a bench profile (--profile)"
        where = ", ".join(map(str, paths)) or "(no path)"
        raise InputError(where, f"no bench log found (no {looked} file){hint}")
    return found


def _failed_row(res: IngestResult) -> dict:
    row = dict.fromkeys(RUNS_COLUMNS, "")
    row.update(run_id=Path(res.path).stem, source=res.path, status=RUN_FAILED, error=res.error)
    for k in ("n_samples", "n_cycles", "gaps", "gap_samples"):
        row[k] = np.nan
    return row


def ingest(
    paths,
    out_dir: str | Path = DEFAULT.runs,
    *,
    salvage: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
    client=None,
    profile=None,
) -> tuple[pd.DataFrame, list[IngestResult]]:
    """Ingest files and folders into ``out_dir``; write ``out_dir/runs.csv``.

    With a bench ``profile`` (a :class:`~pipeline.ingest.profile.Profile` or
    its file) the folders' TDMS, LVM and CSV logs are read through it; without
    one, a folder's own ``bench.yaml`` is its profile (:func:`profiled_files`).
    MCAP files are read as always. An invalid profile raises ProfileError
    before any file is read; no log at all (an empty folder) raises InputError
    before anything is written (:func:`find_logs`).

    Returns
    -------
    runs : pandas.DataFrame
        The runs.csv table (rows of earlier ingests into the same folder whose
        Parquet file is still there are kept).
    results : list of IngestResult
        One per input file, in input order.
    """
    inputs = find_logs(paths, profile)  # nothing found: an error before anything is written
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = list(inputs)
    # One input per run id: an MCAP and its CSV export share the stem; MCAP wins.
    by_stem: dict[str, Path] = {}
    skipped: list[IngestResult] = []
    for f in sorted(files, key=lambda f: (f.suffix.lower() != ".mcap", str(f))):
        if f.stem in by_stem:
            skipped.append(
                IngestResult(str(f), error=None, row={"duplicate_of": str(by_stem[f.stem])})
            )
        else:
            by_stem[f.stem] = f
    chosen = [f for f in files if by_stem.get(f.stem) == f]
    results = map_runs(
        ingest_file,
        [(str(f), str(out_dir), salvage, inputs[f]) for f in chosen],
        workers=workers,
        scheduler=scheduler,
        description="ingest",
        quiet=quiet,
        client=client,
    )
    rows, seen, clashed = [], {}, set()
    for res in results:
        if res.ok:
            rid = res.row["run_id"]
            if rid in seen:
                res.error = f"{res.path}: run_id {rid} was already read from {seen[rid]}"
                rows.append(_failed_row(res))
                clashed.add(rid)
                continue
            seen[rid] = res.path
            rows.append(res.row)
        else:
            rows.append(_failed_row(res))
            stale = out_dir / f"{Path(res.path).stem}.parquet"
            if Path(res.path).stem not in seen and stale.exists():
                stale.unlink()  # a failed file leaves no output, not even an old one
    # the refused file wrote the same <run_id>.parquet as the file that was kept (in a
    # worker, in whichever order they finished): write the kept file's table again
    for rid in sorted(clashed):
        kept = Path(seen[rid])
        ingest_file((str(kept), str(out_dir), salvage, inputs.get(kept)))
    runs = pd.DataFrame(rows, columns=list(RUNS_COLUMNS))
    runs_csv = out_dir / "runs.csv"
    if runs_csv.exists():
        try:
            old = pd.read_csv(runs_csv, dtype={"run_id": str})
            keep = old[
                ~old["run_id"].isin(runs["run_id"])
                & old["run_id"].map(lambda r: (out_dir / f"{r}.parquet").exists())
            ]
            runs = pd.concat([keep.reindex(columns=runs.columns), runs], ignore_index=True)
        except (pd.errors.ParserError, KeyError, pd.errors.EmptyDataError):
            pass
    runs = runs.sort_values("run_id", kind="stable").reset_index(drop=True)
    write_csv(runs_csv, runs)
    return runs, results + skipped
