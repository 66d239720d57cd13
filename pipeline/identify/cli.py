"""``eer identify``: the direct identification of a campaign, from the logged data alone.

Reads the ingest's folder and writes ``identify.json`` (every measured quantity with
its standard uncertainty, the runs' 16-84 % spread, the runs it rests on and its unit,
pooled and per run; what could not be measured and why; the runs left out and why; the
run files' hashes) and ``friction_map.csv`` (its ``raw`` and ``end-stop`` rows), both
atomically. No model is fitted. Exit status 0 when written, 1 when no run could be read.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.options import DIR, OUT_DIR
from pipeline.paths import DEFAULT

#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"runs": DIR, "out": OUT_DIR}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer identify``."""
    parser.add_argument("--runs", default=DEFAULT.runs, type=Path,
                        help=f"ingest output folder (default {DEFAULT.runs})")
    parser.add_argument("--out", default=DEFAULT.identify, type=Path,
                        help=f"output folder (default {DEFAULT.identify})")
    parser.add_argument("--set", default="yu2021-table1", dest="param_set",
                        help="parameter set whose kappa, k_St and friction-law constants the "
                             "identification uses (default yu2021-table1)")


def identify_folder(runs_dir, out_dir, param_set="yu2021-table1", runs=None, quiet=True,
                    log=None) -> dict:
    """Identify the runs of ``runs_dir`` (or the given ``runs``) and write the outputs.

    Returns the document written (with ``files``)."""
    from pipeline.identify.friction_map import friction_map, write_friction_map
    from pipeline.identify.record import write_identify
    from pipeline.identify.run_identify import identify_campaign
    from pipeline.ingest.reader import load_runs
    from pipeline.model.params import ParameterSet
    from pipeline.progress import track
    from pipeline.schema import FRICTION_MAP_FILE

    runs = load_runs(runs_dir, quiet=quiet) if runs is None else runs
    base = ParameterSet.from_file_or_name(param_set)
    doc = identify_campaign(runs, base, progress=track(runs, "identifying", quiet=quiet))
    out = Path(out_dir)
    corr = doc.get("correction")
    fmap = friction_map(runs, {"raw": {}, "end-stop": corr} if corr else {"raw": {}})
    write_friction_map(out / FRICTION_MAP_FILE, fmap)
    path = write_identify(out, doc, runs_dir)
    if log is not None:
        for line in summary_lines(doc):
            log(line)
        log(f"wrote {path}")
    return doc


def summary_lines(doc: dict) -> list[str]:
    """One line per measured quantity, then what was not measured and the runs left out."""
    lines = []
    for name, q in doc.get("quantities", {}).items():
        lines.append(f"{name} = {q['value']:.6g} +- {q['stderr']:.3g} {q['unit']} "
                     f"(runs 16-84 %: {q['p16']:.4g} to {q['p84']:.4g}, {q['n_runs']} runs)")
    for name, why in doc.get("not_measured", {}).items():
        lines.append(f"not measured: {name}: {why}")
    for run_id, why in doc.get("excluded_runs", {}).items():
        lines.append(f"left out: {run_id}: {why}")
    law = (doc.get("friction") or {}).get("law")
    if law:
        lines.append(f"friction law against the map: chi-square {law['chi2']:.1f} on "
                     f"{law['dof']} degrees of freedom (p = {law['p_value']:.3g})")
    return lines


def run(args: argparse.Namespace) -> int:
    """Run the identification; return the exit status."""
    quiet = bool(getattr(args, "quiet", False))

    def log(line):
        print(f"eer identify: {line}", file=sys.stderr)

    identify_folder(args.runs, args.out, args.param_set, quiet=quiet,
                    log=None if quiet else log)
    return 0
