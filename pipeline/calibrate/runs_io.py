"""Loading a campaign's runs: moved to :func:`pipeline.ingest.reader.load_runs` (the run
tables' module); the name stays importable from here."""

from pipeline.ingest.reader import load_runs  # noqa: F401
