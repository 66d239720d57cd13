"""Regenerate ``tests/data/sample_fit.json`` from the project's default fit.

The fixture is the parameter set of the default fit of the sample campaign (``make run``
writes it to ``data/fit/params.json``: ``eer identify``, then ``eer fit`` with
``params.yaml``), stored as a plain parameter set (``schema``, ``name``, ``parameters``),
so that the tests that simulate with fitted values do not refit. ``make sample-fit``
runs the pipeline and this script::

    python tests/data/make_sample_fit.py [PARAMS_JSON] [OUT]

Defaults: ``data/fit/params.json`` and ``tests/data/sample_fit.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.model.params import ParameterSet

NAME = "sample-campaign-fit"


def main(argv: list[str]) -> int:
    src = Path(argv[0]) if argv else Path("data/fit/params.json")
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).with_name("sample_fit.json")
    fitted = ParameterSet.load(src)
    ParameterSet(NAME, fitted.parameters).save(out)
    print(f"wrote {out} from {src}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
