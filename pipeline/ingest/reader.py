"""``read_run`` and ``read_campaign``: any bench log by its file type."""

from __future__ import annotations

from pathlib import Path

from pipeline.errors import InputError
from pipeline.ingest.csv_reader import read_csv
from pipeline.ingest.mcap_reader import read_mcap
from pipeline.ingest.run import Run
from pipeline.ingest.store import load_table

#: File endings read as runs.
RUN_SUFFIXES = (".mcap", ".csv", ".parquet")
#: File endings that only a bench profile reads.
PROFILE_SUFFIXES = (".tdms", ".lvm")


def read_run(path: str | Path, salvage: bool = False, profile=None) -> Run:
    """Read one run: an MCAP file, a CSV export (+ JSON sidecar) or an ingested Parquet;
    with a bench profile also a TDMS, LVM or CSV log of another bench.

    Parameters
    ----------
    path : str or Path
    salvage : bool
        Keep what can be read of a truncated MCAP or TDMS file.
    profile : Profile, str or Path, optional
        Bench profile (``pipeline.ingest.profile``) through which logs other
        than MCAP and Parquet are read; CSV files are then read through it too.

    Returns
    -------
    Run
        ``.data`` (run table, SI, absolute pressures), ``.meta``, ``.gaps``, ``.warnings``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return read_mcap(path, salvage=salvage)
    if suffix == ".parquet":
        return load_table(path)
    if profile is not None:
        from pipeline.ingest.profile import Profile, load_profile
        from pipeline.ingest.profile_reader import read_profiled

        prof = profile if isinstance(profile, Profile) else load_profile(profile)
        return read_profiled(path, prof, salvage=salvage)
    if suffix == ".csv":
        return read_csv(path)
    if not path.exists():
        raise InputError(path, "no such file")
    if suffix in PROFILE_SUFFIXES:
        raise InputError(
            path,
            f"a {suffix} log of another bench needs a bench profile (--profile bench.yaml; "
            "`eer profile LOG` writes a first one)",
        )
    raise InputError(path, f"unknown file type {path.suffix!r} (expected .mcap, .csv or .parquet)")


def run_files(paths, suffixes: tuple[str, ...] = (".mcap", ".csv")) -> list[Path]:
    """Expand files and folders (not recursively) into run files, sorted by name.

    In a folder the files ending in ``suffixes`` are taken (JSON sidecars are
    not runs); an explicit file is always taken, whatever its ending.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files.extend(
                sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in suffixes)
            )
        else:
            files.append(p)
    return files


def read_campaign(folder: str | Path, salvage: bool = False) -> list[Run]:
    """Read every run of a campaign folder (MCAP, CSV or ingested Parquet files).

    A folder holding Parquet files of ``eer ingest`` is read as those; otherwise
    its MCAP and CSV files. A run whose id was already read (an MCAP file and
    its CSV export) is taken once, from the first file by name, MCAP first.

    Raises
    ------
    InputError
        The first file that cannot be read (use ``eer ingest`` for a batch that
        reports every bad file and goes on).
    """
    folder = Path(folder)
    files = run_files([folder], (".parquet",)) or run_files([folder])
    files.sort(key=lambda f: (f.suffix.lower() != ".mcap", f.name))
    runs, seen = [], set()
    for f in files:
        run = read_run(f, salvage=salvage)
        if run.run_id not in seen:
            seen.add(run.run_id)
            runs.append(run)
    return sorted(runs, key=lambda r: r.run_id)


def load_runs(folder: str | Path, quiet: bool = True) -> list[Run]:
    """Return the campaign's ``Run`` objects, sorted by run id.

    ``folder`` holds the ingest's Parquet files (``<run_id>.parquet``, preferred) or
    raw bench logs (MCAP / CSV + JSON, read with ``pipeline.read_campaign``).

    Raises
    ------
    InputError
        The folder is missing or holds no run.
    """
    from pipeline.progress import track

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "runs folder not found (run `eer ingest` first)")
    files = sorted(folder.glob("*.parquet"))
    if files:
        runs = [load_table(f) for f in track(files, "loading runs", quiet=quiet)]
    elif (folder / "runs.csv").is_file() and not (folder / "runs.json").is_file():
        # an ingest output whose every run failed: runs.csv is its table, not a CSV log
        raise InputError(
            folder, "no usable run: eer ingest read none (see the error column of runs.csv)"
        )
    else:
        runs = list(read_campaign(folder))
    if not runs:
        raise InputError(folder, "no run found (no .parquet, .mcap or .csv file)")
    return sorted(runs, key=lambda r: r.meta.run_id)
