"""``dvc.yaml`` rendered from the step table: ``python -m pipeline.workflow.dvc > dvc.yaml``.

Every stage is a step of :data:`pipeline.workflow.steps.TABLE` for the default layout
(``pipeline.paths.DEFAULT``): its ``cmd`` is the step's ``eer`` command line, its
``deps`` are ``pipeline/`` and the step's inputs, its ``params`` its section of
``params.yaml``, its ``outs`` and ``metrics`` the step's outputs. ``tests/test_dvc.py``
checks that the committed ``dvc.yaml`` is exactly this rendering, so the file cannot
drift from what ``eer run`` does.
"""

from __future__ import annotations

import shlex
import sys
import textwrap

from pipeline.paths import DEFAULT, Layout
from pipeline.workflow.steps import TABLE, Step

#: The comment at the top of dvc.yaml.
HEADER = """\
# Generated from the step table (pipeline/workflow/steps.py) by
# `python -m pipeline.workflow.dvc > dvc.yaml`; tests/test_dvc.py checks that this file
# is that rendering. Each `cmd` is the same `eer <step>` command line that `eer run`
# calls. `eer` must be on PATH: `make run` / `.venv/bin/activate`.
# Every stage depends on the whole `pipeline/` package; the parameters of a stage are
# its section of params.yaml. A fresh clone needs no remote: `dvc repro` runs it all.
# Logs of another bench (TDMS, LVM, CSV) are read through a bench profile
# (docs/ingest.md): raw_data/bench.yaml, when present, is the profile of raw_data's logs,
# and as part of the raw_data dependency a changed profile re-runs ingest.
# The summary stage's data/metrics.json: headline efficiency, mean NRMSE per signal and
# mode, fit statistics, every failed run with its step and reason (docs/scaling.md).
"""

#: The matplotlib figures (PNG) DVC shows as plots; its vega templates need a network.
PLOTS = (
    "data/energy/fig11_energy_efficiency.png",
    "data/energy/fig11_all_volumes.png",
    "data/energy/tank_pressure_vs_cycle.png",
)
#: Width beyond which a ``cmd`` is folded over lines (YAML ``>-``) [characters].
WIDTH = 88


def stage_cmd(step: Step, lay: Layout = DEFAULT) -> str:
    """The stage's ``cmd``: ``eer`` and the step's arguments, shell-quoted."""
    return "eer " + shlex.join(step.argv(lay))


def _cmd_lines(cmd: str) -> list[str]:
    if len("    cmd: " + cmd) <= WIDTH:
        return [f"    cmd: {cmd}"]
    # folded scalar: its lines are joined with single spaces, so wrap at spaces only
    parts = textwrap.wrap(cmd, WIDTH - 6, break_long_words=False, break_on_hyphens=False)
    return ["    cmd: >-", *(f"      {p}" for p in parts)]


def _stage(step: Step, lay: Layout) -> list[str]:
    metrics = [str(p) for p in step.metrics(lay)]
    outs = [str(p) for p in step.outputs(lay) if str(p) not in metrics]
    lines = [f"  {step.name}:", *_cmd_lines(stage_cmd(step, lay)), "    deps:"]
    lines += [f"      - {d}" for d in ("pipeline", *map(str, step.inputs(lay)))]
    if step.params:
        lines += ["    params:", f"      - {step.params}"]
    if outs:
        lines += ["    outs:", *(f"      - {o}" for o in outs)]
    if metrics:
        lines += ["    metrics:"]
        for m in metrics:
            lines += [f"      - {m}:", "          cache: false"]
    return lines


def render(lay: Layout = DEFAULT) -> str:
    """The text of ``dvc.yaml`` for layout ``lay`` (default: the project's own)."""
    lines = [HEADER.rstrip("\n"), "stages:"]
    for step in TABLE:
        lines += _stage(step, lay)
    lines += ["", "# The matplotlib figures (PNG); DVC's vega templates need a network to render."]
    lines += ["plots:", *(f"  - {p}" for p in PLOTS)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(render())
