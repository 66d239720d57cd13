"""The pipeline's steps as data: one table of their command lines, inputs, outputs,
parameter sections and worker use.

:data:`TABLE` is the single source of these facts. ``eer run`` calls each step's
command line in-process (:func:`step_argv`); ``dvc.yaml`` is rendered from the same
table (``pipeline.workflow.dvc``; a test checks that the committed file equals the
rendering); ``eer``'s sub-commands of the steps (``pipeline.cli.COMMANDS``) take their
module and help from it; and every path comes from a ``pipeline.paths.Layout``, whose
default is the stage CLIs' defaults.

Each finished step leaves a stamp (``data/.eer-run/<step>.json``) with the hashes
of its inputs, its ``params.yaml`` section, the package's code and its outputs, so
that the next ``eer run`` skips what is finished and redoes what is not (an
interrupted step has no stamp, a changed input or output has a stale one).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from pipeline.atomic import write_text
from pipeline.paths import Layout

#: Schema tag of the stamps.
STAMP_SCHEMA = "eer-run-stamp/1"

Paths = Callable[[Layout], list[Path]]


def _none(lay: Layout) -> list[Path]:
    return []


@dataclass(frozen=True)
class Step:
    """One step of the pipeline.

    Parameters
    ----------
    name : str
        The step's name (``eer run --steps``, the DVC stage).
    module : str
        The module of its ``eer`` sub-command (``add_arguments``, ``run``).
    help : str
        The sub-command's one-line help.
    argv : callable
        Layout -> the ``eer`` arguments of the step (what ``dvc.yaml`` runs).
    inputs : callable
        Layout -> files and folders the step reads (its DVC ``deps`` besides
        ``pipeline/``; their hashes decide whether it must run again).
    outputs : callable
        Layout -> files and folders it writes (its DVC ``outs`` and ``metrics``).
    needs : callable
        Layout -> inputs without which it cannot run at all (an earlier step failed).
    params : str or None
        Its section of ``params.yaml`` (DVC ``params``); None: none.
    workers : bool
        It accepts ``--workers N`` and ``--scheduler ADDR`` (it maps over runs).
    metrics : callable
        Layout -> the outputs that DVC keeps as uncached metrics (among ``outputs``).
    """

    name: str
    module: str
    help: str
    argv: Callable[[Layout], list[str]]
    inputs: Paths
    outputs: Paths
    needs: Paths = _none
    params: str | None = None
    workers: bool = False
    metrics: Paths = _none


def _config(lay: Layout) -> list[str]:
    return ["--config", str(lay.config)] if lay.config is not None else []


def _fit_outputs(lay: Layout) -> list[Path]:
    from pipeline.calibrate.force_outputs import output_paths as force_output_paths

    return [lay.params, *force_output_paths(lay.params)]


#: The steps of ``eer run``, in order; ``summary`` writes metrics.json and the run
#: status table.
TABLE: tuple[Step, ...] = (
    Step(
        "ingest",
        "pipeline.ingest.cli",
        "read bench logs (MCAP, CSV, TDMS, LVM) into run tables and runs.csv",
        argv=lambda lay: [
            "ingest",
            str(lay.raw),
            "--out",
            str(lay.runs),
            *(["--profile", str(lay.profile)] if lay.profile is not None else []),
        ],
        inputs=lambda lay: [lay.raw, *([lay.profile] if lay.profile is not None else [])],
        outputs=lambda lay: [lay.runs],
        needs=lambda lay: [lay.raw],
        workers=True,
    ),
    Step(
        "energy",
        "pipeline.energy.cli",
        "recovered energy and efficiency per cycle and run",
        argv=lambda lay: ["energy", "--runs", str(lay.runs), "--out", str(lay.energy)],
        inputs=lambda lay: [lay.runs],
        outputs=lambda lay: [lay.energy],
        needs=lambda lay: [lay.runs_csv],
    ),
    Step(
        "identify",
        "pipeline.identify.cli",
        "measure gains, masses, lag, friction and h_t from the data alone (no fit)",
        argv=lambda lay: ["identify", "--runs", str(lay.runs), "--out", str(lay.identify)],
        inputs=lambda lay: [lay.runs],
        outputs=lambda lay: [lay.identify],
        needs=lambda lay: [lay.runs_csv],
    ),
    Step(
        "fit",
        "pipeline.calibrate.cli",
        "calibrate the model on a campaign (lmfit)",
        argv=lambda lay: [
            "fit", "--runs", str(lay.runs), "--identify", str(lay.identify), *_config(lay),
            "--out", str(lay.params),
        ],
        inputs=lambda lay: [lay.runs, lay.identify],
        outputs=_fit_outputs,
        needs=lambda lay: [lay.runs_csv],
        params="fit",
        workers=True,
    ),
    Step(
        "validate",
        "pipeline.validate.cli",
        "validation metrics of a parameter set",
        argv=lambda lay: [
            "validate",
            "--runs",
            str(lay.runs),
            "--params",
            str(lay.params),
            *_config(lay),
            "--out",
            str(lay.metrics_csv),
        ],
        inputs=lambda lay: [lay.runs, lay.params],
        outputs=lambda lay: [lay.validate],
        needs=lambda lay: [lay.runs_csv, lay.params],
        params="validate",
        workers=True,
    ),
    Step(
        "report",
        "pipeline.report.cli",
        "HTML and PDF validation report",
        argv=lambda lay: [
            "report",
            "--runs",
            str(lay.runs),
            "--energy",
            str(lay.energy),
            "--params",
            str(lay.params),
            "--metrics",
            str(lay.metrics_csv),
            "--identify",
            str(lay.identify),
            "--out",
            str(lay.reports),
        ],
        inputs=lambda lay: [lay.runs, lay.energy, lay.identify, lay.params, lay.validate],

        outputs=lambda lay: [lay.reports / "index.html", lay.reports / "report.pdf"],
        workers=True,
    ),
    Step(
        "summary",
        "pipeline.workflow.run",
        "the whole pipeline: ingest, energy, fit, validate, report",
        argv=lambda lay: ["run", "--steps", "summary", "--out", str(lay.root)],
        inputs=lambda lay: [lay.runs, lay.energy, lay.params, lay.validate],
        outputs=lambda lay: [lay.metrics_json, lay.status_csv],
        metrics=lambda lay: [lay.metrics_json],
    ),
)

#: Steps of ``eer run`` in order.
STEPS: tuple[str, ...] = tuple(s.name for s in TABLE)
#: Section of params.yaml each step reads (steps without one are not listed).
PARAM_SECTIONS: dict[str, str] = {s.name: s.params for s in TABLE if s.params}
#: Steps that accept ``--workers`` and ``--scheduler``.
WORKER_STEPS: tuple[str, ...] = tuple(s.name for s in TABLE if s.workers)
_BY_NAME = {s.name: s for s in TABLE}


def by_name(name: str) -> Step:
    """The :class:`Step` called ``name``; ValueError naming the steps for another name."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown step {name!r} (steps: {', '.join(STEPS)})") from None


def step_argv(name: str, lay: Layout) -> list[str]:
    """The ``eer`` arguments of step ``name`` for layout ``lay`` (what dvc.yaml runs)."""
    return by_name(name).argv(lay)


def step_inputs(name: str, lay: Layout) -> list[Path]:
    """Files and folders step ``name`` reads (its DVC ``deps`` besides ``pipeline/``)."""
    return by_name(name).inputs(lay)


def step_outputs(name: str, lay: Layout) -> list[Path]:
    """Files and folders step ``name`` writes (its DVC ``outs`` and ``metrics``)."""
    return by_name(name).outputs(lay)


def step_needs(name: str, lay: Layout) -> list[Path]:
    """Inputs without which step ``name`` cannot run at all (an earlier step failed)."""
    return by_name(name).needs(lay)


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
    pkg = Path(__file__).resolve().parents[1]  # pipeline/, not pipeline/workflow/
    h = hashlib.md5()
    for f in _files(pkg):
        if f.suffix in (".py", ".yaml", ".yml", ".json", ".j2", ".html", ".css", ".js"):
            h.update(f.relative_to(pkg).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def params_section(config: Path | None, section: str | None) -> object:
    """The ``section`` of ``config`` (None when absent or not asked for)."""
    if section is None or config is None or not Path(config).exists():
        return None
    import yaml  # here: the step table is read by every `eer --help`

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
