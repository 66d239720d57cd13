"""Exit statuses and error lines of every ``eer`` command.

* A value out of its valid range, or two values that contradict each other, is a usage
  error: one line ``eer COMMAND: ...`` on stderr naming the value (and the valid range),
  no traceback, exit status 2, nothing written.
* argparse's own usage errors (missing or malformed options) also exit 2.
* A run that fails (``eer validate``) is exit status 1, the outputs still written.

Everything runs in-process through ``pipeline.cli.main`` (``python -m pipeline`` is
``sys.exit(main())``) and fails before any simulation.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

from pipeline.cli import main

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
RUN = RAW / "ps6_pb1.0_vt4.mcap"
CSV_LOG = RAW / "csv" / "ps5_pb0.5_vt2.csv"
PARAMS = ROOT / "tests" / "data" / "sample_fit.json"


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory) -> Path:
    """One real run through ``eer ingest`` (a valid --runs folder)."""
    out = tmp_path_factory.mktemp("cli_runs") / "runs"
    assert main(["ingest", "-q", "--workers", "1", "--out", str(out), str(RUN)]) == 0
    return out


def _sim(*values: str) -> list[str]:
    return ["simulate", *values, "--out", "{tmp}/x.parquet"]


VALIDATE = ["validate", "--runs", "{runs}", "--params", str(PARAMS), "--out", "{tmp}/m.csv"]
#: (argv with {runs} / {tmp} placeholders, text the error line must contain)
BAD_VALUES = {
    "ingest-workers": (["ingest", str(RUN), "--out", "{tmp}/o", "--workers", "0"], "--workers 0"),
    "profile-encoding": (
        ["profile", str(CSV_LOG), "--out", "{tmp}/b.yaml", "--encoding", "latin-99"],
        "--encoding 'latin-99'",
    ),
    "profile-decimal": (
        ["profile", str(CSV_LOG), "--out", "{tmp}/b.yaml", "--decimal", ";"],
        "--decimal ';': expected one of ., ,",
    ),
    "profile-delimiter-is-decimal": (
        ["profile", str(CSV_LOG), "--out", "{tmp}/b.yaml", "--decimal", ",", "--delimiter", ","],
        "--delimiter ',' and --decimal ',' are the same",
    ),
    "energy-out-is-runs": (["energy", "--runs", "{runs}", "--out", "{runs}"], "is the --runs"),
    "identify-out-is-runs": (["identify", "--runs", "{runs}", "--out", "{runs}"], "is the --runs"),
    "simulate-ps-above-range": (
        _sim("--ps", "60", "--pb", "1", "--vt", "4"),
        "--ps 60: eer.run supply_pressure_bar = '60.0' is outside [0, 10]",
    ),
    "simulate-pb-above-ps": (
        _sim("--ps", "6", "--pb", "7", "--vt", "4"),
        "critical_pressure_bar = 7 must be below supply_pressure_bar = 6",
    ),
    "simulate-pb-negative": (
        _sim("--ps", "6", "--pb", "-1", "--vt", "4"),
        "critical_pressure_bar = -1 must not be negative",
    ),
    "simulate-vt-zero": (_sim("--ps", "6", "--pb", "1", "--vt", "0"), "tank_volume_l = 0"),
    "simulate-load-above-range": (
        _sim("--ps", "6", "--pb", "1", "--vt", "4", "--load", "2e4"),
        "--load 20000: eer.run load_mass_kg = '20000.0' is outside [0, 10000]",
    ),
    "simulate-cycles-zero": (
        _sim("--ps", "6", "--pb", "1", "--vt", "4", "--cycles", "0"),
        "--cycles 0: must be 1 or more",
    ),
    "simulate-replay-without-like": (
        _sim("--ps", "6", "--pb", "1", "--vt", "4", "--replay"),
        "--replay needs --like",
    ),
    "fit-workers": (
        ["fit", "--runs", "{runs}", "--out", "{tmp}/p.json", "--workers", "0"],
        "--workers 0: must be 1 or more",
    ),
    "fit-holdout-unknown": (
        ["fit", "--runs", "{runs}", "--out", "{tmp}/p.json", "--holdout", "ps9_pb9.9_vt9"],
        "ps9_pb9.9_vt9 not in the campaign (known: ps6_pb1.0_vt4)",
    ),
    "validate-mode": (
        [*VALIDATE, "--modes", "replay,forecast"],
        "command line: validate.modes.1 = 'forecast': Input should be 'replay' or 'predict'",
    ),
    "validate-holdout-unknown": (
        [*VALIDATE, "--holdout", "ps9_pb9.9_vt9"],
        "ps9_pb9.9_vt9 not in the campaign",
    ),
    "design-samples": (
        [
            "design",
            "--runs",
            "{runs}",
            "--params",
            str(PARAMS),
            "--out",
            "{tmp}/d",
            "--samples",
            "-1",
        ],
        "--samples -1: must be 0 or more",
    ),
    "next-count": (
        ["next", "--runs", "{runs}", "--params", str(PARAMS), "--out", "{tmp}/n", "--count", "0"],
        "--count 0: must be 1 or more",
    ),
    "next-no-covariance": (
        ["next", "--runs", "{runs}", "--params", str(PARAMS), "--out", "{tmp}/n"],
        "sample_fit.json: no covariance",
    ),
    "report-workers": (
        ["report", "--runs", "{runs}", "--out", "{tmp}/r", "--workers", "-2"],
        "--workers -2: must be 1 or more",
    ),
    "report-out-is-runs": (["report", "--runs", "{runs}", "--out", "{runs}"], "is the --runs"),
    "run-workers": (["run", str(RUN), "--out", "{tmp}/o", "--workers", "0"], "--workers 0"),
}


def test_every_command_has_a_bad_value_case():
    from pipeline.cli import COMMANDS

    assert {argv[0] for argv, _ in BAD_VALUES.values()} == set(COMMANDS)


@pytest.mark.parametrize("case", sorted(BAD_VALUES))
def test_bad_value_is_one_line_exit_2_and_nothing_written(case, runs_dir, tmp_path, capsys):
    argv, message = BAD_VALUES[case]
    argv = [argv[0], "--quiet", *(a.format(runs=runs_dir, tmp=tmp_path) for a in argv[1:])]
    before = sorted(p.name for p in runs_dir.iterdir())
    capsys.readouterr()
    assert main(argv) == 2, capsys.readouterr().err
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"eer {argv[0]}: ") and message in lines[0], lines[0]
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written
    assert sorted(p.name for p in runs_dir.iterdir()) == before


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--ps", "6"], "the following arguments are required: --out"),
        (["simulate", "--ps", "six", "--out", "x.parquet"], "invalid float value: 'six'"),
        (["fit", "--workers", "two"], "invalid int value: 'two'"),
        (["validate", "--no-such-option"], "unrecognized arguments: --no-such-option"),
        (["report", "--runs"], "expected one argument"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_usage_error_of_argparse_is_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: eer") and message in err, err


def test_no_command_prints_help_and_is_exit_2(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_validate_is_exit_1_when_a_run_fails_and_still_writes_its_outputs(
    runs_dir, tmp_path, capsys
):
    """A run the model refuses (load 0 kg, which the ingest accepts) fails in validate:
    its rows say why, the metrics are written, and the exit status is 1."""
    from pipeline.ingest import load_table, write_table

    runs = tmp_path / "runs"
    runs.mkdir()
    good = load_table(runs_dir / "ps6_pb1.0_vt4.parquet")
    broken = replace(good, meta=replace(good.meta, run_id="no_load", load_mass_kg=0.0))
    write_table(broken, runs / "no_load.parquet")
    out = tmp_path / "val" / "metrics.csv"
    argv = ["validate", "-q", "--runs", str(runs), "--params", str(PARAMS), "--out", str(out)]
    assert main([*argv, "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err  # one line per mode
    for line, mode in zip(err, ("predict", "replay"), strict=True):
        assert line.startswith(f"eer validate: no_load ({mode}): "), line
        assert "load_mass_kg = 0 must be positive" in line, line
    frame = pd.read_csv(out)
    assert list(frame["run_id"]) == ["no_load", "no_load"]
    assert (frame["status"] != "ok").all()
    assert json.loads(out.with_suffix(".summary.json").read_text())
