"""The pipeline's steps as data: their command lines, inputs, parameters and outputs.

``eer run`` and ``dvc.yaml`` run the *same* command lines: ``step_argv`` gives the
``eer <step> ...`` arguments of each step for an output layout, ``eer run`` calls
them in-process through the CLI, and ``dvc.yaml``'s ``cmd`` entries are the same
strings for the default layout (a test checks that they agree).

Each finished step leaves a stamp (``data/.eer-run/<step>.json``) with the hashes
of its inputs, its ``params.yaml`` section, the package's code and its outputs, so
that the next ``eer run`` skips what is finished and redoes what is not (an
interrupted step has no stamp, a changed input or output has a stale one).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import yaml

from pipeline.atomic import write_text

#: Steps of ``eer run`` in order; ``summary`` writes metrics.json and the run status table.
STEPS = ("ingest", "energy", "fit", "validate", "report", "summary")
#: Section of params.yaml each step reads (None: none).
PARAM_SECTIONS = {"fit": "fit", "validate": "validate"}
#: Schema tag of the stamps.
STAMP_SCHEMA = "eer-run-stamp/1"


@dataclass(frozen=True)
class Layout:
    """Where a pipeline run reads and writes.

    Parameters
    ----------
    raw : Path
        Folder (or file) of bench logs.
    root : Path
        Output root: ``root/data/...`` and ``root/reports/``.
    config : Path or None
        The ``params.yaml`` the fit and validation read (None: packaged defaults).
    profile : Path or None
        Bench profile through which ingest reads another bench's TDMS, LVM or
        CSV logs (None: the bench's own MCAP files and CSV exports).
    """

    raw: Path = Path("raw_data")
    root: Path = Path(".")
    config: Path | None = Path("params.yaml")
    profile: Path | None = None

    @property
    def data(self) -> Path:
        return self.root / "data"

    @property
    def runs(self) -> Path:
        return self.data / "runs"

    @property
    def runs_csv(self) -> Path:
        return self.runs / "runs.csv"

    @property
    def energy(self) -> Path:
        return self.data / "energy"

    @property
    def params(self) -> Path:
        return self.data / "fit" / "params.json"

    @property
    def validate(self) -> Path:
        return self.data / "validate"

    @property
    def metrics_csv(self) -> Path:
        return self.validate / "metrics.csv"

    @property
    def reports(self) -> Path:
        return self.root / "reports"

    @property
    def metrics_json(self) -> Path:
        return self.data / "metrics.json"

    @property
    def status_csv(self) -> Path:
        return self.data / "runs.csv"

    @property
    def state(self) -> Path:
        return self.data / ".eer-run"


def step_argv(step: str, lay: Layout) -> list[str]:
    """The ``eer`` arguments of ``step`` for layout ``lay`` (what dvc.yaml runs)."""
    cfg = ["--config", str(lay.config)] if lay.config is not None else []
    if step == "ingest":
        prof = ["--profile", str(lay.profile)] if lay.profile is not None else []
        return ["ingest", str(lay.raw), "--out", str(lay.runs), *prof]
    if step == "energy":
        return ["energy", "--runs", str(lay.runs), "--out", str(lay.energy)]
    if step == "fit":
        return ["fit", "--runs", str(lay.runs), *cfg, "--out", str(lay.params)]
    if step == "validate":
        return [
            "validate",
            "--runs",
            str(lay.runs),
            "--params",
            str(lay.params),
            *cfg,
            "--out",
            str(lay.metrics_csv),
        ]
    if step == "report":
        return [
            "report",
            "--runs",
            str(lay.runs),
            "--energy",
            str(lay.energy),
            "--params",
            str(lay.params),
            "--metrics",
            str(lay.metrics_csv),
            "--out",
            str(lay.reports),
        ]
    if step == "summary":
        return ["run", "--steps", "summary", "--out", str(lay.root)]
    raise ValueError(f"unknown step {step!r} (steps: {', '.join(STEPS)})")


def step_inputs(step: str, lay: Layout) -> list[Path]:
    """Files and folders ``step`` reads (its DVC ``deps`` besides ``pipeline/``)."""
    return {
        "ingest": [lay.raw, *([lay.profile] if lay.profile is not None else [])],
        "energy": [lay.runs],
        "fit": [lay.runs],
        "validate": [lay.runs, lay.params],
        "report": [lay.runs, lay.energy, lay.params, lay.validate],
        "summary": [lay.runs_csv, lay.energy, lay.params, lay.validate],
    }[step]


def step_outputs(step: str, lay: Layout) -> list[Path]:
    """Files and folders ``step`` writes (its DVC ``outs``)."""
    from pipeline.calibrate.force_outputs import output_paths as force_output_paths

    return {
        "ingest": [lay.runs],
        "energy": [lay.energy],
        "fit": [lay.params, *force_output_paths(lay.params)],
        "validate": [lay.validate],
        "report": [lay.reports / "index.html", lay.reports / "report.pdf"],
        "summary": [lay.metrics_json, lay.status_csv],
    }[step]


def step_needs(step: str, lay: Layout) -> list[Path]:
    """Inputs without which ``step`` cannot run at all (an earlier step failed)."""
    return {
        "ingest": [lay.raw],
        "energy": [lay.runs_csv],
        "fit": [lay.runs_csv],
        "validate": [lay.runs_csv, lay.params],
        "report": [],
        "summary": [],
    }[step]


# --- hashing ---------------------------------------------------------------------------


def _files(path: Path) -> Iterable[Path]:
    """Files under ``path`` (itself if a file), sorted, without hidden or temporary names."""
    if path.is_file():
        yield path
        return
    if not path.is_dir():
        return
    for f in sorted(path.rglob("*")):
        rel = f.relative_to(path).parts
        if f.is_file() and not any(p.startswith(".") or p == "__pycache__" for p in rel):
            yield f


def hash_paths(paths: Iterable[Path]) -> str:
    """MD5 over the names and contents of every file under ``paths`` ("" when none exists)."""
    h = hashlib.md5()
    found = False
    for i, root in enumerate(paths):
        root = Path(root)
        for f in _files(root):
            found = True
            rel = f.relative_to(root).as_posix() if root.is_dir() else f.name
            h.update(f"{i}/{rel}\0".encode())  # relative: a moved project stays up to date
            with f.open("rb") as fh:
                for block in iter(lambda fh=fh: fh.read(1 << 20), b""):
                    h.update(block)
            h.update(b"\0")
    return h.hexdigest() if found else ""


def code_hash() -> str:
    """Hash of the installed ``pipeline`` package's source (code, templates, defaults)."""
    pkg = Path(__file__).resolve().parent
    h = hashlib.md5()
    for f in _files(pkg):
        if f.suffix in (".py", ".yaml", ".yml", ".json", ".j2", ".html", ".css", ".js"):
            h.update(f.relative_to(pkg).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def params_section(config: Path | None, section: str | None) -> object:
    """The ``section`` of ``config`` (None when absent or not asked for)."""
    if section is None or config is None or not Path(config).exists():
        return None
    data = yaml.safe_load(Path(config).read_text("utf-8")) or {}
    return data.get(section) if isinstance(data, dict) else None


def fingerprint(step: str, lay: Layout, code: str) -> dict:
    """What decides whether ``step`` must run again: inputs, params section, code."""
    params = params_section(lay.config, PARAM_SECTIONS.get(step))
    return {
        "inputs": hash_paths(step_inputs(step, lay)),
        "params": hashlib.md5(json.dumps(params, sort_keys=True).encode()).hexdigest(),
        "code": code,
    }


# --- stamps ----------------------------------------------------------------------------


def stamp_path(step: str, lay: Layout) -> Path:
    return lay.state / f"{step}.json"


def write_stamp(step: str, lay: Layout, fp: dict, status: int) -> None:
    """Record that ``step`` finished with inputs ``fp`` and exit ``status``."""
    doc = {
        "schema": STAMP_SCHEMA,
        "step": step,
        **fp,
        "outputs": hash_paths(step_outputs(step, lay)),
        "status": int(status),
    }
    write_text(stamp_path(step, lay), json.dumps(doc, indent=2, sort_keys=True) + "\n")


def read_stamp(step: str, lay: Layout) -> dict | None:
    try:
        return json.loads(stamp_path(step, lay).read_text("utf-8"))
    except (OSError, ValueError):
        return None


def up_to_date(step: str, lay: Layout, fp: dict) -> bool:
    """True when ``step`` finished before with the same inputs and its outputs are untouched."""
    stamp = read_stamp(step, lay)
    if not stamp or stamp.get("schema") != STAMP_SCHEMA:
        return False
    if any(stamp.get(k) != fp[k] for k in ("inputs", "params", "code")):
        return False
    outs = step_outputs(step, lay)
    return all(p.exists() for p in outs) and stamp.get("outputs") == hash_paths(outs)


def clear_stamp(step: str, lay: Layout) -> None:
    stamp_path(step, lay).unlink(missing_ok=True)


def remove_outputs(step: str, lay: Layout) -> None:
    """Delete the outputs of ``step`` before it runs again (as DVC does), so a step that
    now fails cannot leave an earlier run's result for the next steps to use."""
    for path in step_outputs(step, lay):
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def remove_temporaries(lay: Layout) -> list[Path]:
    """Delete temporary files an earlier, killed run left (``.<name>.*.tmp``); return them."""
    gone = []
    for folder in (lay.data, lay.reports):
        if folder.is_dir():
            for f in folder.rglob(".*.tmp"):
                if f.is_file():
                    f.unlink(missing_ok=True)
                    gone.append(f)
    return gone
