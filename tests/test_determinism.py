"""The same inputs give the same bytes in two separate processes whose hash seed, time
zone and locale differ.

A cheap deterministic chain, ``eer ingest`` of two runs (an MCAP file and a CSV export
with its JSON sidecar), ``eer energy`` (its tables; the figures would cost 20 s) and a
one-cycle ``eer simulate`` to Parquet and to MCAP, runs in two interpreters at once. One has
PYTHONHASHSEED 0, TZ UTC and the C.UTF-8 locale; the other PYTHONHASHSEED 4242, TZ
Asia/Kolkata (UTC+05:30, so no whole-hour offset hides a local-time bug) and the plain
C locale with Python's UTF-8 mode and locale coercion off, i.e. an ASCII locale (a
file opened without an explicit encoding breaks on the first non-ASCII character).
Both write into folders of the same name, so the outputs are compared byte for byte
(same machine, same libraries: bit identity is expected here, not across machines).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
INPUTS = (RAW / "ps5_pb1.5_vt2.mcap", RAW / "csv" / "ps6_pb1.0_vt4.csv")
ENVIRONMENTS = {
    "a": {"PYTHONHASHSEED": "0", "TZ": "UTC", "LC_ALL": "C.UTF-8"},
    "b": {
        "PYTHONHASHSEED": "4242",
        "TZ": "Asia/Kolkata",
        "LC_ALL": "C",
        "PYTHONUTF8": "0",
        "PYTHONCOERCECLOCALE": "0",
    },
}
CHAIN = """
import sys
from pipeline.cli import main
out, inputs = sys.argv[1], sys.argv[2:]
steps = [
    ["ingest", "-q", "--workers", "1", "--out", f"{out}/runs", *inputs],
    ["energy", "-q", "--runs", f"{out}/runs", "--out", f"{out}/energy", "--no-figures"],
    ["simulate", "-q", "--ps", "6", "--pb", "1", "--vt", "4", "--cycles", "1",
     "--out", f"{out}/sim.parquet"],
    ["simulate", "-q", "--ps", "5", "--pb", "0.5", "--vt", "2", "--cycles", "1",
     "--out", f"{out}/sim.mcap"],
]
for argv in steps:
    status = main(argv)
    if status:
        sys.exit(f"{argv[0]} exited {status}")
"""


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_two_processes_with_other_seed_time_zone_and_locale_write_the_same_bytes(tmp_path):
    procs = {}
    for name, extra in ENVIRONMENTS.items():
        env = {k: v for k, v in os.environ.items() if not k.startswith(("LC_", "LANG"))}
        env.update(
            extra, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
        )
        env.pop("EER_SCHEDULER", None)
        cwd = tmp_path / name
        cwd.mkdir()
        procs[name] = subprocess.Popen(
            [sys.executable, "-c", CHAIN, "out", *map(str, INPUTS)],
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    for name, proc in procs.items():
        _out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, (name, err[-3000:])
    a, b = (_files(tmp_path / name / "out") for name in ENVIRONMENTS)
    assert sorted(a) == sorted(b)
    # everything the chain writes is there: 2 runs, the energy tables, 2 simulations
    assert {"runs/runs.csv", "energy/energy_runs.csv", "energy/paper_tables.md"} <= set(a)
    assert {"sim.parquet", "sim.mcap"} <= set(a)
    assert sum(k.startswith("runs/") and k.endswith(".parquet") for k in a) == len(INPUTS)
    differ = sorted(k for k in a if a[k] != b[k])
    assert differ == [], differ
