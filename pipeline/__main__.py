"""``python -m pipeline ...`` is the same as ``eer ...``."""

import sys

from pipeline.cli import main

sys.exit(main())
