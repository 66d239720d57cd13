"""identify.json: written atomically with the hashes of the run files it read, read
back and checked against the runs of a fit.

The document (:func:`pipeline.identify.identification.identify`) gains ``files``:
run id -> ``{file, sha256}`` of the run tables in the runs folder. A fit refuses a
document made from other runs or from other files than its own (:func:`check_runs`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from pipeline.atomic import write_text
from pipeline.errors import InputError, ParameterError
from pipeline.formatting import json_safe
from pipeline.schema import IDENTIFY_FILE

#: run-file suffixes hashed, in order of preference (the ingest's tables first)
RUN_SUFFIXES = (".parquet", ".mcap", ".csv", ".tdms", ".lvm")


def run_file_hashes(runs_dir: str | Path) -> dict[str, dict]:
    """run id (the file's stem) -> ``{file, sha256}`` of the run files in ``runs_dir``
    (the first suffix of :data:`RUN_SUFFIXES` that the folder has)."""
    folder = Path(runs_dir)
    for suffix in RUN_SUFFIXES:
        files = sorted(folder.glob(f"*{suffix}"))
        if files:
            return {
                f.stem: {"file": f.name, "sha256": hashlib.sha256(f.read_bytes()).hexdigest()}
                for f in files
            }
    return {}


def write_identify(out_dir: str | Path, doc: dict, runs_dir: str | Path) -> Path:
    """Write ``out_dir/identify.json`` (atomic) with the run files' hashes; its path."""
    path = Path(out_dir) / IDENTIFY_FILE
    hashes = run_file_hashes(runs_dir)
    full = {**doc, "files": {k: hashes[k] for k in doc["run_ids"] if k in hashes}}
    write_text(path, json.dumps(json_safe(full), indent=1, allow_nan=False) + "\n")
    return path


def read_identify(folder: str | Path) -> dict:
    """The document of ``folder/identify.json``; InputError naming the file otherwise."""
    path = Path(folder) / IDENTIFY_FILE
    if not path.is_file():
        raise InputError(path, "not found (run `eer identify` first)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not an identify.json ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema", "").split("/")[0] != "eer-identify":
        raise InputError(path, "not an identify.json (no eer-identify schema tag)")
    return doc


def check_runs(doc: dict, path: str | Path, run_ids, runs_dir: str | Path) -> None:
    """Refuse ``doc`` unless it covers ``run_ids`` and their files are the ones it read.

    Raises
    ------
    ParameterError
        ``PATH: made from other runs ...`` or ``PATH: made from other files ...``: the
        command line paired an identification with another campaign (exit 2).
    """
    missing = sorted(set(run_ids) - set(doc.get("run_ids", [])))
    if missing:
        raise ParameterError(
            f"{path}: made from other runs: it lacks {', '.join(missing[:5])}"
            + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
            + " (run `eer identify` on the fit's runs)"
        )
    now = run_file_hashes(runs_dir)
    then = doc.get("files", {})
    changed = sorted(k for k in run_ids if k in now and k in then and now[k] != then[k])
    if changed:
        raise ParameterError(
            f"{path}: made from other files: {', '.join(now[k]['file'] for k in changed[:5])} "
            "changed since (run `eer identify` again)"
        )
