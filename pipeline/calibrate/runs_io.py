"""Loading a campaign's runs: moved to :func:`pipeline.ingest.store.load_runs` (the run
tables' module); the name stays importable from here."""

from pipeline.ingest.store import load_runs  # noqa: F401
