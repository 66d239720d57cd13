"""Start-up time of the ``eer`` command: ``eer --help``, ``eer --version`` and every
``eer COMMAND --help``, each in a fresh process (``python -m pipeline``, which is ``eer``).

Each command line is run ``--repeat`` times (default 5); the median wall time is
printed beside two baselines measured in the same run: ``python -c pass`` (the
interpreter alone) and ``python -c "import pipeline"`` (the package's top level). The
ratios to ``python -c pass`` are what carries over between machines; the limit (0.5 s
by default, ``--limit``) is on the time itself, which is what a user waits.

The exit status is 1 when any command line takes ``--limit`` or longer, else 0.

Run: ``.venv/bin/python benchmarks/startup.py [--repeat 5] [--limit 0.5]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commands() -> list[str]:
    """The sub-commands of ``eer``, from its command table (imports no command module)."""
    sys.path.insert(0, str(ROOT))
    from pipeline.cli import COMMANDS

    return list(COMMANDS)


def _children_cpu() -> float:
    """CPU time [s] (user + system) of this process's finished children."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def median_times(argv: list[str], repeat: int, env: dict) -> tuple[float, float]:
    """Median wall time and median CPU time [s] of running ``argv`` ``repeat`` times
    (each must succeed). On a loaded machine the wall time grows with the load, the CPU
    time hardly: the two together tell a slow start from a busy machine."""
    wall, cpu = [], []
    for _ in range(repeat):
        c0, t0 = _children_cpu(), time.perf_counter()
        subprocess.run(argv, env=env, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        wall.append(time.perf_counter() - t0)
        cpu.append(_children_cpu() - c0)
    return statistics.median(wall), statistics.median(cpu)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per command line (median)")
    ap.add_argument("--limit", type=float, default=0.5, help="the most a start may take [s]")
    args = ap.parse_args(argv)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    py = [sys.executable]
    cases = [("python -c pass", [*py, "-c", "pass"], False)]
    cases.append(('python -c "import pipeline"', [*py, "-c", "import pipeline"], False))
    for line in [["--help"], ["--version"], *([c, "--help"] for c in commands())]:
        cases.append((f"eer {' '.join(line)}", [*py, "-m", "pipeline", *line], True))
    rows = [(name, *median_times(cmd, args.repeat, env), checked) for name, cmd, checked in cases]
    base_wall, base_cpu = rows[0][1], rows[0][2]
    width = max(len(r[0]) for r in rows)
    print(
        f"{'command line':<{width}}  wall [s]  x pass  cpu [s]  x pass"
        f"   (median of {args.repeat}; x pass: ratio to python -c pass)"
    )
    slow = []
    for name, wall, cpu, checked in rows:
        mark = ""
        if checked and wall >= args.limit:
            slow.append(name)
            mark = f"  >= {args.limit:g} s"
        print(
            f"{name:<{width}}  {wall:8.3f}  {wall / base_wall:6.1f}  {cpu:7.3f}  "
            f"{cpu / max(base_cpu, 1e-3):6.1f}{mark}"
        )
    if slow:
        print(f"{len(slow)} command line(s) take {args.limit:g} s or more: {', '.join(slow)}")
        return 1
    print(f"every command line starts in under {args.limit:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
