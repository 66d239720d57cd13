"""``python -m pipeline ...`` is the same as ``eer ...``."""

from pipeline.cli import entry

entry()
