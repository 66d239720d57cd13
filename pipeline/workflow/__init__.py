"""The pipeline driver: ``eer run`` and the step table it shares with ``dvc.yaml``.

Modules:

- ``steps``: the table of steps (:class:`~pipeline.workflow.steps.Step`: command line,
  inputs, outputs, ``params.yaml`` section, worker use), the stamps that let a rerun
  skip finished steps, and the hashing behind them;
- ``run``: ``eer run`` (:func:`~pipeline.workflow.run.run_pipeline`), which calls each
  step's command line in-process with failure isolation and resuming;
- ``summary``: what a run produced (``data/metrics.json``, the run status table
  ``data/runs.csv``, the closing summary);
- ``dvc``: ``dvc.yaml`` rendered from the step table.

Paths come from ``pipeline.paths`` (:class:`~pipeline.paths.Layout`).
"""
