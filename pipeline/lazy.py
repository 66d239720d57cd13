"""Public names of a package that load on first use (PEP 562), so that importing one of
its light modules (an ``eer`` command's options) does not load numpy, pandas or numba.

A package lists its names and the modules that define them::

    __getattr__, __dir__ = exports(__name__, {"read_run": "pipeline.ingest.reader"})

``from package import name``, ``package.name`` and ``import package.module`` work as
with eager imports; the defining module is imported when the name is first asked for.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from importlib import import_module


def exports(package: str, table: dict[str, str]) -> tuple[Callable, Callable]:
    """The module-level ``__getattr__`` and ``__dir__`` of ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    table : dict of str to str
        Public name -> the module that defines it.

    Returns
    -------
    (callable, callable)
        ``__getattr__(name)``: the name's value (cached in the package once loaded);
        ``__dir__()``: the package's names with the lazy ones.
    """

    def __getattr__(name: str):
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(table[name]), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *table})

    return __getattr__, __dir__
