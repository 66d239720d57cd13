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
stages:
  ingest:
    cmd: eer ingest raw_data --out data/runs
    deps:
      - pipeline
      - raw_data
    outs:
      - data/runs
  energy:
    cmd: eer energy --runs data/runs --out data/energy
    deps:
      - pipeline
      - data/runs
    outs:
      - data/energy
  identify:
    cmd: eer identify --runs data/runs --out data/identify
    deps:
      - pipeline
      - data/runs
    outs:
      - data/identify
  fit:
    cmd: >-
      eer fit --runs data/runs --identify data/identify --config params.yaml --out
      data/fit/params.json
    deps:
      - pipeline
      - data/runs
      - data/identify
    params:
      - fit
    outs:
      - data/fit/params.json
      - data/fit/friction_map.csv
  validate:
    cmd: >-
      eer validate --runs data/runs --params data/fit/params.json --config params.yaml
      --out data/validate/metrics.csv
    deps:
      - pipeline
      - data/runs
      - data/fit/params.json
    params:
      - validate
    outs:
      - data/validate
  report:
    cmd: >-
      eer report --runs data/runs --energy data/energy --params data/fit/params.json
      --metrics data/validate/metrics.csv --identify data/identify --out reports
    deps:
      - pipeline
      - data/runs
      - data/energy
      - data/identify
      - data/fit/params.json
      - data/validate
    outs:
      - reports/index.html
      - reports/report.pdf
  summary:
    cmd: eer run --steps summary --out .
    deps:
      - pipeline
      - data/runs
      - data/energy
      - data/fit/params.json
      - data/validate
    outs:
      - data/runs.csv
    metrics:
      - data/metrics.json:
          cache: false

# The matplotlib figures (PNG); DVC's vega templates need a network to render.
plots:
  - data/energy/fig11_energy_efficiency.png
  - data/energy/fig11_all_volumes.png
  - data/energy/tank_pressure_vs_cycle.png
