"""``eer simulate``: simulate the EER rig for an operating point and write the run table.

    eer simulate [--params FILE|NAME] (--like RUN [--replay] | --ps BAR --pb BAR --vt L
                 [--load KG] [--conventional]) [--cycles N] --out FILE(.parquet|.mcap)

The output is a run table in the ingest's Parquet layout (``eer.run`` metadata
included), or with ``.mcap`` a file in the bench's format, with ``notes``
saying it is a simulation, so ``eer ingest`` and Foxglove read it like a
recorded run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.errors import InputError, ParameterError
from pipeline.options import FILE, OUT_FILE, TEXT

#: date written into simulated runs without --like (results stay deterministic)
SIM_DATE = "2000-01-01T00:00:00+00:00"


#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"params": TEXT, "like": FILE, "out": OUT_FILE}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer simulate``."""
    parser.add_argument(
        "--params",
        default="yu2021-table1",
        help="parameter file (JSON/YAML, e.g. eer fit's params.json) or a named set "
        "(yu2021-table1, yu2021-table1-iso6358, yu2021-table1-isothermal); default yu2021-table1",
    )
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--like",
        metavar="RUN",
        help="run file (MCAP, CSV or Parquet) whose operating point is used",
    )
    src.add_argument("--ps", type=float, metavar="BAR", help="supply pressure setting, gauge [bar]")
    parser.add_argument("--pb", type=float, metavar="BAR", help="critical pressure [bar]")
    parser.add_argument("--vt", type=float, metavar="L", help="tank volume [L]")
    parser.add_argument(
        "--load", type=float, default=30.0, metavar="KG", help="moving mass [kg] (default 30)"
    )
    parser.add_argument(
        "--conventional", action="store_true", help="recovery=false (conventional exhaust)"
    )
    parser.add_argument(
        "--replay",
        action="store_true",
        help="with --like: replay the run's logged valve events on its time grid instead of "
        "running the bench controller",
    )
    parser.add_argument(
        "--cycles",
        type=int,
        metavar="N",
        help="run exactly N cycles (default: the bench's stop rules)",
    )
    parser.add_argument(
        "--run-id", help="run_id written into the output (default from the settings)"
    )
    parser.add_argument("--out", required=True, metavar="FILE", help="output .parquet or .mcap")


def _read_like(path: str):
    from pipeline.ingest import load_table, read_run

    p = Path(path)
    if not p.exists():
        raise InputError(p, "run file not found")
    if p.suffix.lower() == ".parquet":
        return load_table(p)
    return read_run(p)


#: metadata key -> the option of ``eer simulate`` that sets it
OPTION_OF = {
    "supply_pressure_bar": "--ps",
    "critical_pressure_bar": "--pb",
    "tank_volume_l": "--vt",
    "load_mass_kg": "--load",
}


def _checked_meta(strings: dict, rig: dict, from_options: bool):
    """The output's ``RunMeta``; ``ParameterError`` naming the option (or the --like
    run's key) whose value is outside the range the bench-log contract allows."""
    from pipeline.ingest.meta import MetaError, parse_meta

    try:
        meta, _ = parse_meta(strings, rig)
    except MetaError as exc:
        key = next((k for k in OPTION_OF if f" {k} " in f" {exc} "), None)
        where = f"{OPTION_OF[key]} {float(strings[key]):g}: " if from_options and key else ""
        raise ParameterError(f"{where}{exc}") from None
    return meta


def run(args) -> int:
    """Run ``eer simulate``; returns the exit status."""
    from pipeline import __version__
    from pipeline.ingest import Run, write_table
    from pipeline.ingest.mcap_writer import write_run_mcap
    from pipeline.model import OperatingPoint, ParameterSet, ValveSchedule, simulate

    out = Path(args.out)
    if out.suffix.lower() not in (".parquet", ".mcap"):
        raise ParameterError(f"--out {out}: use a .parquet or .mcap file name")
    params = ParameterSet.from_file_or_name(args.params)
    valves = None
    t = None
    if args.like:
        like = _read_like(args.like)
        op = OperatingPoint.from_meta(like.meta)
        base = like.meta.to_strings()
        run_id = args.run_id or f"{like.meta.run_id}_sim"
        if args.replay:
            valves = ValveSchedule.from_table(like.data)
            t = like.data["t"].to_numpy()
        rig = like.meta.rig_strings()
        source = f"like {like.source}"
    else:
        if args.replay:
            raise ParameterError("--replay needs --like RUN")
        if args.pb is None or args.vt is None:
            raise ParameterError("--ps needs --pb and --vt")
        op = OperatingPoint(
            supply_pressure_bar=args.ps,
            critical_pressure_bar=args.pb,
            tank_volume_l=args.vt,
            load_mass_kg=args.load,
            recovery=not args.conventional,
        )
        run_id = args.run_id or f"sim_ps{args.ps:g}_pb{args.pb:.1f}_vt{args.vt:g}"
        base = {"date": SIM_DATE, "rig": "imust-eer-1 (model)"}
        rig = {k: repr(float(getattr(op, k))) for k in ("bore_mm", "rod_mm", "stroke_mm")}
        source = "settings"
    if args.cycles is not None and args.cycles < 1:
        raise ParameterError(f"--cycles {args.cycles}: must be 1 or more")
    mode = "replay of the logged valves" if valves is not None else "bench controller"
    strings = {
        **base,
        "run_id": run_id,
        "supply_pressure_bar": repr(float(op.supply_pressure_bar)),
        "critical_pressure_bar": repr(float(op.critical_pressure_bar)),
        "tank_volume_l": repr(float(op.tank_volume_l)),
        "load_mass_kg": repr(float(op.load_mass_kg)),
        "ambient_pressure_pa": repr(float(op.ambient_pressure_pa)),
        "ambient_temperature_k": repr(float(op.ambient_temperature_k)),
        "recovery": "true" if op.recovery else "false",
        "notes": f"SIMULATION by eer-pipeline {__version__} (pipeline.model), parameters "
        f"{params.name!r}, {mode}, operating point from {source}",
    }
    # the output must be a valid run file: its metadata ranges are checked before the
    # simulation (pipeline.ingest.meta holds them), naming the option that was given
    meta = _checked_meta(strings, rig, from_options=not args.like)
    data = simulate(op, params, valves=valves, cycles=args.cycles, t=t)
    if out.suffix.lower() == ".mcap":
        write_run_mcap(out, data, strings, rig_meta=rig)
    else:
        write_table(Run(data=data, meta=meta, source="simulation"), out)
    if not args.quiet:
        print(f"eer simulate: {run_id}: {data['t'].iloc[-1]:.3f} s, {len(data)} samples -> {out}")
    return 0
