"""A path in the wrong place, for every ``eer`` command: one line
``eer COMMAND: PATH: what is wrong``, no traceback, nothing written, and the exit status
of docs/contracts.md (2 for a path of the wrong kind, 1 for a file that cannot be read).

The mistakes: a file where a folder is expected, a folder where a file is expected, a
file among the folders above an output, and a YAML/JSON input that is binary (a bench
log), not UTF-8 (Latin-1) or empty; an input without read permission and an output
folder without write permission. Every case is caught by the declared path options
(``PATHS`` of each command module, ``pipeline.options``) before the command imports
anything heavy; the commands run in-process (``pipeline.cli.main``).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipeline.cli import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "raw_data" / "ps5_pb0.5_vt2.mcap"
CSV_LOG = ROOT / "raw_data" / "csv" / "ps5_pb0.5_vt2.csv"

#: the mistakes, as placeholders in the command lines below
#: {file}: a file where a folder is expected; {dir}: a folder where a file is expected;
#: {binary}: a bench log given as a YAML/JSON file; {latin1}: YAML in Latin-1;
#: {empty}: an empty file; {t}: a fresh folder for outputs (nothing may appear in it)
WRONG_KIND, UNREADABLE = 2, 1

#: case -> (argv, exit status, the path the line must name)
CASES = {
    "ingest-out-is-a-file": (["ingest", str(RUN), "--out", "{file}"], WRONG_KIND, "{file}"),
    "ingest-profile-is-a-folder": (
        ["ingest", str(RUN), "--profile", "{dir}", "--out", "{t}/o"], WRONG_KIND, "{dir}"),
    "ingest-profile-is-binary": (
        ["ingest", str(RUN), "--profile", "{binary}", "--out", "{t}/o"], UNREADABLE, "{binary}"),
    "ingest-profile-is-latin1": (
        ["ingest", str(RUN), "--profile", "{latin1}", "--out", "{t}/o"], UNREADABLE, "{latin1}"),
    "ingest-out-below-a-file": (
        ["ingest", str(RUN), "--out", "{file}/runs"], WRONG_KIND, "{file}/runs"),
    "profile-log-is-a-folder": (["profile", "{dir}", "--out", "{t}/b.yaml"], WRONG_KIND, "{dir}"),
    "profile-log-is-empty": (["profile", "{empty}", "--out", "{t}/b.yaml"], UNREADABLE, "{empty}"),
    "profile-out-is-a-folder": (["profile", str(CSV_LOG), "--out", "{dir}"], WRONG_KIND, "{dir}"),
    "energy-runs-is-a-file": (["energy", "--runs", "{file}", "--out", "{t}/e"], WRONG_KIND, "{file}"),
    "energy-out-is-a-file": (["energy", "--runs", "{t}/r", "--out", "{file}"], WRONG_KIND, "{file}"),
    "next-params-is-binary": (
        ["next", "--params", "{binary}", "--out", "{t}/n"], UNREADABLE, "{binary}"),
    "next-runs-is-a-file": (
        ["next", "--runs", "{file}", "--out", "{t}/n"], WRONG_KIND, "{file}"),
    "next-out-is-a-file": (["next", "--out", "{file}"], WRONG_KIND, "{file}"),
    "identify-runs-is-a-file": (
        ["identify", "--runs", "{file}", "--out", "{t}/i"], WRONG_KIND, "{file}"),
    "identify-out-is-a-file": (
        ["identify", "--runs", "{t}/r", "--out", "{file}"], WRONG_KIND, "{file}"),
    "simulate-params-is-binary": (
        ["simulate", "--params", "{binary}", "--ps", "6", "--pb", "1", "--vt", "4",
         "--out", "{t}/x.parquet"], UNREADABLE, "{binary}"),
    "simulate-params-is-empty": (
        ["simulate", "--params", "{empty}", "--ps", "6", "--pb", "1", "--vt", "4",
         "--out", "{t}/x.parquet"], UNREADABLE, "{empty}"),
    "simulate-like-is-a-folder": (
        ["simulate", "--like", "{dir}", "--out", "{t}/x.parquet"], WRONG_KIND, "{dir}"),
    "simulate-out-is-a-folder": (
        ["simulate", "--ps", "6", "--pb", "1", "--vt", "4", "--out", "{dir}"], WRONG_KIND, "{dir}"),
    "simulate-out-below-a-file": (
        ["simulate", "--ps", "6", "--pb", "1", "--vt", "4", "--out", "{file}/x.parquet"],
        WRONG_KIND, "{file}/x.parquet"),
    "fit-runs-is-a-file": (["fit", "--runs", "{file}", "--out", "{t}/p.json"], WRONG_KIND, "{file}"),
    "fit-config-is-binary": (
        ["fit", "--runs", "{t}/r", "--config", "{binary}", "--out", "{t}/p.json"],
        UNREADABLE, "{binary}"),
    "fit-config-is-a-folder": (
        ["fit", "--runs", "{t}/r", "--config", "{dir}", "--out", "{t}/p.json"], WRONG_KIND, "{dir}"),
    "fit-out-is-a-folder": (["fit", "--runs", "{t}/r", "--out", "{dir}"], WRONG_KIND, "{dir}"),
    "validate-params-is-binary": (
        ["validate", "--runs", "{t}/r", "--params", "{binary}", "--out", "{t}/m.csv"],
        UNREADABLE, "{binary}"),
    "validate-params-is-latin1": (
        ["validate", "--runs", "{t}/r", "--params", "{latin1}", "--out", "{t}/m.csv"],
        UNREADABLE, "{latin1}"),
    "validate-config-is-empty": (
        ["validate", "--runs", "{t}/r", "--config", "{empty}", "--out", "{t}/m.csv"],
        UNREADABLE, "{empty}"),
    "validate-runs-is-a-file": (
        ["validate", "--runs", "{file}", "--out", "{t}/m.csv"], WRONG_KIND, "{file}"),
    "validate-out-is-a-folder": (["validate", "--runs", "{t}/r", "--out", "{dir}"], WRONG_KIND, "{dir}"),
    "validate-plots-is-a-file": (
        ["validate", "--runs", "{t}/r", "--out", "{t}/m.csv", "--plots", "{file}"],
        WRONG_KIND, "{file}"),
    "design-params-is-binary": (
        ["design", "--params", "{binary}", "--out", "{t}/d"], UNREADABLE, "{binary}"),
    "design-params-is-latin1": (
        ["design", "--params", "{latin1}", "--out", "{t}/d"], UNREADABLE, "{latin1}"),
    "design-out-is-a-file": (["design", "--runs", "{t}/r", "--out", "{file}"], WRONG_KIND, "{file}"),
    "design-reuse-is-a-file": (
        ["design", "--reuse", "{file}", "--out", "{t}/d"], WRONG_KIND, "{file}"),
    "design-config-is-a-folder": (
        ["design", "--config", "{dir}", "--out", "{t}/d"], WRONG_KIND, "{dir}"),
    "report-runs-is-a-file": (["report", "--runs", "{file}", "--out", "{t}/r"], WRONG_KIND, "{file}"),
    "report-params-is-binary": (
        ["report", "--runs", "{t}/r", "--params", "{binary}", "--out", "{t}/rep"],
        UNREADABLE, "{binary}"),
    "report-metrics-is-a-folder": (
        ["report", "--runs", "{t}/r", "--metrics", "{dir}", "--out", "{t}/rep"], WRONG_KIND, "{dir}"),
    "report-out-is-a-file": (["report", "--runs", "{t}/r", "--out", "{file}"], WRONG_KIND, "{file}"),
    "run-out-is-a-file": (["run", str(RUN), "--out", "{file}"], WRONG_KIND, "{file}"),
    "run-config-is-binary": (
        ["run", str(RUN), "--out", "{t}/o", "--config", "{binary}"], UNREADABLE, "{binary}"),
    "run-profile-is-a-folder": (
        ["run", str(RUN), "--out", "{t}/o", "--profile", "{dir}"], WRONG_KIND, "{dir}"),
    "run-config-is-latin1": (
        ["run", str(RUN), "--out", "{t}/o", "--config", "{latin1}"], UNREADABLE, "{latin1}"),
}


@pytest.fixture()
def places(tmp_path) -> dict[str, Path]:
    """The wrong things to give, in their own folder; ``t`` an empty output folder."""
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "afile").write_text("a file, not a folder\n")
    (bad / "adir").mkdir()
    (bad / "latin1.yaml").write_bytes("name: caf\xe9\n".encode("latin-1"))
    (bad / "empty.yaml").write_bytes(b"")
    out = tmp_path / "t"
    out.mkdir()
    return {
        "file": bad / "afile",
        "dir": bad / "adir",
        "binary": RUN,
        "latin1": bad / "latin1.yaml",
        "empty": bad / "empty.yaml",
        "t": out,
    }


def _fill(text: str, places: dict[str, Path]) -> str:
    return text.format(**{k: str(v) for k, v in places.items()})


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_every_command_has_each_kind_of_mistake():
    """Every command gets a path of the wrong kind; every command with a YAML/JSON or
    other input file also gets one it cannot read."""
    from importlib import import_module

    kinds = {argv[0]: set() for argv, _, _ in CASES.values()}
    for argv, status, _ in CASES.values():
        kinds[argv[0]].add(status)
    assert set(kinds) == set(COMMANDS)
    for name, (module, _help) in COMMANDS.items():
        assert WRONG_KIND in kinds[name], name
        declared = set(getattr(import_module(module), "PATHS", {}).values())
        if declared & {"text", "file"}:
            assert UNREADABLE in kinds[name], name


#: options that name a file or folder, by their ``dest``; each must be declared
PATH_DESTS = {
    "paths", "out", "profile", "log", "runs", "energy", "params", "metrics", "sim", "design",
    "config", "like", "reuse", "plots", "traces", "raw", "identify",
}


def test_every_path_option_is_declared():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        dests = {a.dest for a in p._actions} & PATH_DESTS
        declared = set(p.get_default("_paths") or {})
        assert dests <= declared, (name, sorted(dests - declared))


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_path_in_the_wrong_place_is_one_line(case, places, capsys):
    argv, status, where = CASES[case]
    argv = [_fill(a, places) for a in argv]
    where = _fill(where, places)
    assert main(argv) == status, capsys.readouterr().err
    line = _one_line(capsys)
    assert line.startswith(f"eer {argv[0]}: {where}: "), line
    assert list(places["t"].iterdir()) == []  # nothing written
    assert sorted(p.name for p in places["dir"].iterdir()) == []


def test_the_defects_are_said_in_words(places, capsys):
    """What each line says is wrong (beyond naming the path)."""
    said = {}
    for case in ("ingest-out-is-a-file", "simulate-like-is-a-folder", "validate-params-is-binary",
                 "validate-params-is-latin1", "simulate-params-is-empty",
                 "ingest-out-below-a-file"):
        argv, _, _ = CASES[case]
        main([_fill(a, places) for a in argv])
        said[case] = _one_line(capsys)
    assert said["ingest-out-is-a-file"].endswith(": is a file; --out must be a folder")
    assert said["simulate-like-is-a-folder"].endswith(": is a folder; --like must be a file")
    assert "is a binary file, not YAML or JSON text (--params)" in said["validate-params-is-binary"]
    assert "is not UTF-8 text (byte 0xe9 at offset 9)" in said["validate-params-is-latin1"]
    assert "is empty (--params takes a YAML or JSON file)" in said["simulate-params-is-empty"]
    assert f"{places['file']} is a file, not a folder (--out)" in said["ingest-out-below-a-file"]


def _deny(monkeypatch, denied: Path) -> None:
    """The operating system refuses access to ``denied``. The suite runs as root in its
    container, where chmod cannot take a permission away, so ``os.access`` answers as
    it would for another user."""
    real = os.access

    def access(path, mode, *args, **kwargs):
        if Path(path) == denied:
            return False
        return real(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)


def test_an_input_without_read_permission_is_exit_1(places, monkeypatch, capsys):
    secret = places["dir"] / "params.json"
    secret.write_text("{}\n")
    _deny(monkeypatch, secret)
    argv = ["validate", "--runs", f"{places['t']}/r", "--params", str(secret)]
    assert main([*argv, "--out", f"{places['t']}/m.csv"]) == UNREADABLE
    line = _one_line(capsys)
    assert line == f"eer validate: {secret}: cannot be read (permission denied; --params)"


def test_an_output_folder_without_write_permission_is_exit_1(places, monkeypatch, capsys):
    _deny(monkeypatch, places["dir"])
    out = places["dir"] / "runs"
    assert main(["ingest", str(RUN), "--out", str(out)]) == UNREADABLE
    line = _one_line(capsys)
    assert line == (
        f"eer ingest: {out}: cannot be written: no permission in {places['dir']} (--out)"
    )
    assert not out.exists()


def test_an_os_error_found_late_is_one_line_too(places, monkeypatch, capsys):
    """A file the checks could not foresee (removed, or its permission taken, while the
    command ran): the OSError is one line naming the file, exit status 1."""
    import pipeline.ingest.batch as batch

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(places["t"] / "runs.csv"))

    monkeypatch.setattr(batch, "find_logs", refuse)
    assert main(["ingest", str(RUN), "--out", str(places["t"])]) == UNREADABLE
    line = _one_line(capsys)
    assert line == f"eer ingest: {places['t'] / 'runs.csv'}: Permission denied"


def test_a_name_where_a_file_may_be_given_is_left_to_the_command(places, capsys):
    """``--params`` takes a named set as well as a file: a name is not a path to check."""
    argv = ["simulate", "--params", "no-such-set", "--ps", "6", "--pb", "1", "--vt", "4"]
    assert main([*argv, "--out", f"{places['t']}/x.parquet"]) == 2
    line = _one_line(capsys)
    assert line.startswith("eer simulate: ") and "no-such-set" in line, line


def test_the_mistakes_are_caught_before_numpy_loads(places):
    """The checks come before any heavy work: in a fresh process, a command given a path
    in the wrong place exits without having imported numpy (or pandas, numba)."""
    import json
    import subprocess
    import sys

    first = {}
    for _case, (argv, status, _) in sorted(CASES.items()):
        first.setdefault(argv[0], ([_fill(a, places) for a in argv], status))
    code = (
        "import json, sys\n"
        "from pipeline.cli import main\n"
        "out = {}\n"
        "for argv, status in json.loads(sys.argv[1]):\n"
        "    out[argv[0]] = main(argv)\n"
        "heavy = [m for m in ('numpy', 'pandas', 'numba', 'scipy') if m in sys.modules]\n"
        "print(json.dumps({'status': out, 'heavy': heavy}))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [sys.executable, "-c", code, json.dumps(list(first.values()))],
        capture_output=True, text=True, env=env, check=True,
    )
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["status"] == {name: status for name, (_, status) in first.items()}
    assert got["heavy"] == [], got
    assert "Traceback" not in done.stderr
