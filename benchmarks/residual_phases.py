"""Replay residuals by phase and signal, for one or more parameter sets side by side.

Each run of the chosen split is replayed exactly as ``eer validate``'s replay mode
does (:func:`pipeline.validate.core.simulate_run`: the logged valve events and the
logged supply pressure, the ``validate:`` section's solver), the simulation read on
the measured time base as the metrics read it (held at its last value). Every sample
is put in one phase by :func:`pipeline.validate.phases.classify` (rules in that
module: valve-switch transient, end-stop settling, stall, extension, recovery
stroke, retraction, idle/other), from the logged signals only, so every parameter
set is scored on the same samples.

Per phase and signal (x [mm], p_a, p_b, p_t [kPa], force [N] where logged), pooled
over the runs: the RMS residual (simulated - measured), its mean (the bias), the
phase's share of the signal's total sum of squared residuals, and the number of
samples. The markdown table goes to stdout and, with the date, the commit and the
parameter files (their ``fit.status`` and chi-square), to ``--out``.

Run::

    PYTHONPATH=$PWD nice -n 10 .venv/bin/python benchmarks/residual_phases.py \\
        --runs data/runs --params before=old/params.json --params after=data/fit/params.json \\
        --split holdout --workers 2

``--split``: the runs the (first) parameter file lists under ``runs.holdout`` or
``runs.fit``, or ``all``; a file without run lists (a hand-made set such as
``tests/data/sample_fit.json``) takes the campaign's default holdout. Where the
files' splits differ, the runs common to all of them are scored (and the table
says so).
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "residual-phases.md"
#: signal -> (table heading, factor from SI to the table's unit)
SIGNALS = {
    "x": ("x [mm]", 1e3),
    "p_a": ("p_a [kPa]", 1e-3),
    "p_b": ("p_b [kPa]", 1e-3),
    "p_t": ("p_t [kPa]", 1e-3),
    "force": ("force [N]", 1.0),
}


def parse_params(items: list[str]) -> dict[str, Path]:
    """``LABEL=FILE`` options to an ordered label -> path mapping (bad input: ValueError)."""
    out: dict[str, Path] = {}
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label.strip() or not path.strip():
            raise ValueError(
                f"--params {item!r}: expected LABEL=FILE, e.g. after=data/fit/params.json"
            )
        if label.strip() in out:
            raise ValueError(f"--params: label {label.strip()!r} given twice")
        out[label.strip()] = Path(path.strip())
    return out


def split_runs(record, metas, split: str) -> list[str]:
    """Run ids of ``split`` by one fit record (default holdout where it lists none)."""
    from pipeline.campaign import select_holdout

    known = [m.run_id for m in metas]
    if split == "all":
        return known
    holdout = list(record.runs_holdout)
    fit = list(record.runs_fit)
    if not holdout and not fit:
        holdout = select_holdout(metas, "default")
        fit = [r for r in known if r not in holdout]
    wanted = set(holdout if split == "holdout" else fit)
    return [r for r in known if r in wanted]


def phase_sums(task) -> dict:
    """Per phase and signal ``[n, sum r, sum r^2]`` of one run's replay (table units).

    ``task`` = ``(run, label, params_path, solver, controller, supply)``; an error of the
    model becomes ``{"error": message}``, never an exception.
    """
    from pipeline.errors import EERError
    from pipeline.model import ParameterSet
    from pipeline.validate.core import simulate_run
    from pipeline.validate.metrics import on_time_base
    from pipeline.validate.phases import classify

    run, label, params_path, solver, controller, supply = task
    d = run.data
    out = {"run_id": run.run_id, "label": label}
    try:
        params = ParameterSet.from_file_or_name(str(params_path))
        sim = simulate_run(run, params, "replay", solver, controller, supply)
    except EERError as exc:
        return {**out, "error": f"{run.run_id}: {exc}"}
    t = d["t"].to_numpy(dtype=float)
    masks = classify(
        t,
        d["x"].to_numpy(dtype=float),
        d["val1"].to_numpy(),
        d["val2"].to_numpy(),
        d["val3"].to_numpy(),
        float(run.meta.stroke_m),
    )
    t_sim = sim["t"].to_numpy(dtype=float)
    sums: dict = {}
    for s, (_, k) in SIGNALS.items():
        if s not in d or s not in sim or not np.isfinite(d[s].to_numpy(dtype=float)).any():
            continue
        y = on_time_base(t, t_sim, sim[s].to_numpy(dtype=float), hold=True)
        r = k * (y - d[s].to_numpy(dtype=float))
        ok = np.isfinite(r)
        sums[s] = {
            ph: [int((m & ok).sum()), float(r[m & ok].sum()), float((r[m & ok] ** 2).sum())]
            for ph, m in masks.items()
        }
    out["phase_samples"] = {ph: int(m.sum()) for ph, m in masks.items()}
    out["sums"] = sums
    return out


def pooled(results: list[dict], label: str) -> dict:
    """Sums of one label's runs: ``{signal: {phase: [n, sum r, sum r^2]}}``."""
    total: dict = {}
    for res in results:
        if res["label"] != label or "error" in res:
            continue
        for s, by_phase in res["sums"].items():
            acc = total.setdefault(s, {})
            for ph, v in by_phase.items():
                acc[ph] = [a + b for a, b in zip(acc.get(ph, [0, 0.0, 0.0]), v, strict=True)]
    return total


def _cell(v: float, fmt: str) -> str:
    return "-" if v is None or not np.isfinite(v) else format(v, fmt)


def signal_table(signal: str, sums: dict[str, dict], labels: list[str]) -> list[str]:
    """Markdown rows of one signal: per phase RMS, bias and share of SS per label."""
    from pipeline.validate.phases import PHASES, TITLES

    head = ["phase", "n"]
    head += [f"RMS {lab}" for lab in labels] + [f"bias {lab}" for lab in labels]
    head += [f"SS share {lab}" for lab in labels]
    lines = [f"#### {SIGNALS[signal][0]}", "", "| " + " | ".join(head) + " |"]
    lines.append("|" + "|".join(["---"] + ["--:"] * (len(head) - 1)) + "|")
    first = sums[labels[0]].get(signal, {})
    for ph in (*PHASES, "all"):
        rms, bias, share = [], [], []
        for lab in labels:
            by = sums[lab].get(signal, {})
            tot_ss = sum(v[2] for v in by.values())
            n, s1, s2 = (
                [sum(v[i] for v in by.values()) for i in range(3)]
                if ph == "all"
                else by.get(ph, [0, 0, 0])
            )
            rms.append(np.sqrt(s2 / n) if n else np.nan)
            bias.append(s1 / n if n else np.nan)
            share.append(100.0 * s2 / tot_ss if tot_ss > 0 else np.nan)
        n0 = sum(v[0] for v in first.values()) if ph == "all" else first.get(ph, [0])[0]
        if not n0:
            continue
        name = "**all**" if ph == "all" else TITLES[ph]
        cells = [name, str(n0)] + [_cell(v, ".4g") for v in rms] + [_cell(v, "+.3g") for v in bias]
        cells += [_cell(v, ".1f") + " %" for v in share]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def phase_overview(results: list[dict], label: str) -> list[str]:
    """Markdown table of the samples per phase (the same for every label)."""
    from pipeline.validate.phases import PHASES, TITLES

    counts = {ph: 0 for ph in PHASES}
    runs_with = {ph: 0 for ph in PHASES}
    for res in results:
        if res["label"] != label or "error" in res:
            continue
        for ph, n in res["phase_samples"].items():
            counts[ph] += n
            runs_with[ph] += n > 0
    total = sum(counts.values()) or 1
    lines = ["| phase | samples | share of samples | runs with it |", "|---|--:|--:|--:|"]
    for ph in PHASES:
        share = 100.0 * counts[ph] / total
        lines.append(f"| {TITLES[ph]} | {counts[ph]} | {share:.1f} % | {runs_with[ph]} |")
    return [*lines, ""]


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def header(records: dict, paths: dict, run_ids: list[str], split: str, note: str) -> list[str]:
    """Title, date, commit, runs and the parameter files' fit status."""
    date = datetime.datetime.now(datetime.UTC).date().isoformat()
    lines = [
        "# Replay residuals by phase",
        "",
        f"Measured {date} at commit {_git_commit()} by `benchmarks/residual_phases.py`: "
        f"replay (logged valves, logged p_s), {split} runs ({len(run_ids)}): "
        + ", ".join(run_ids)
        + ". Residual = simulated - measured, pooled over the runs; phases by "
        "`pipeline/validate/phases.py` from the logged signals.",
        "",
    ]
    if note:
        lines += [note, ""]
    lines += [
        "| set | params file | sha256 | fit.status | chi-square | nfev |",
        "|---|---|---|---|--:|--:|",
    ]
    for lab, rec in records.items():
        chi = rec.stats.get("chisqr")
        chi_s = _cell(float(chi), ".2f") if chi is not None else "-"
        nfev = rec.stats.get("nfev", "-")
        digest = hashlib.sha256(Path(paths[lab]).read_bytes()).hexdigest()[:12]
        lines.append(
            f"| {lab} | `{paths[lab]}` | {digest} | {rec.status or '-'} | {chi_s} | {nfev} |"
        )
    return [*lines, ""]


def build_tasks(args, paths: dict):
    """Fit records, the chosen runs, a note on differing splits and the replay tasks."""
    from pipeline.config import cli_config_and_overrides
    from pipeline.fit_record import load_fit_record
    from pipeline.ingest.reader import load_runs
    from pipeline.validate.config import validate_section

    config, _ = cli_config_and_overrides(args, str(ROOT / "params.yaml"))
    _, cfg = validate_section(config, {})
    records = {lab: load_fit_record(p) for lab, p in paths.items()}
    runs = load_runs(args.runs)
    metas = [r.meta for r in runs]
    chosen = [split_runs(rec, metas, args.split) for rec in records.values()]
    common = [r for r in chosen[0] if all(r in c for c in chosen[1:])]
    note = ""
    if any(c != chosen[0] for c in chosen[1:]):
        note = f"The files' {args.split} runs differ; the {len(common)} common to all are scored."
    by_id = {r.run_id: r for r in runs}
    tasks = [
        (by_id[rid], lab, p, cfg.solver.kwargs(), cfg.controller, cfg.supply)
        for rid in common
        for lab, p in paths.items()
    ]
    return records, common, note, tasks


def main(argv: list[str] | None = None) -> int:
    """Replay, tabulate, write ``--out``; exit 0, 1 when a replay failed, 2 on bad input."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(ROOT / "data" / "runs"), help="folder of ingested runs")
    ap.add_argument(
        "--params", action="append", default=[], metavar="LABEL=FILE", help="params.json of eer fit"
    )
    ap.add_argument("--split", choices=("holdout", "fit", "all"), default="holdout")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="markdown file to write")
    ap.add_argument("--workers", type=int, default=2, help="worker processes")
    ap.add_argument("--config", default=None, help="params.yaml with a validate: section")
    args = ap.parse_args(argv)
    from pipeline.atomic import write_text
    from pipeline.errors import EERError
    from pipeline.parallel import map_runs

    try:
        paths = parse_params(
            args.params or [f"sample={ROOT / 'tests' / 'data' / 'sample_fit.json'}"]
        )
        records, run_ids, note, tasks = build_tasks(args, paths)
    except (ValueError, EERError) as exc:
        print(f"residual_phases: {exc}", file=sys.stderr)
        return 2
    if not run_ids:
        print(f"residual_phases: no {args.split} run in {args.runs}", file=sys.stderr)
        return 2
    results = map_runs(phase_sums, tasks, workers=args.workers, description="replaying")
    failed = [r["error"] for r in results if "error" in r]
    labels = list(paths)
    sums = {lab: pooled(results, lab) for lab in labels}
    lines = header(records, paths, run_ids, args.split, note)
    lines += phase_overview(results, labels[0])
    for s in SIGNALS:
        if s in sums[labels[0]]:
            lines += signal_table(s, sums, labels)
    lines += [f"Replay failed: {e}" for e in failed] + ([""] if failed else [])
    text = "\n".join(lines)
    print(text)
    write_text(args.out, text)
    for e in failed:
        print(f"residual_phases: {e}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
