"""Numba's disk cache for the model, keyed by all of the model's compiled sources.

numba's ``cache=True`` checks only the file that defines a function: a
change in ``physics.py`` or ``layout.py`` (the state and parameter indices
that numba freezes into the code) would leave ``solver.py``'s cached kernel
stale and silently wrong. These locators give every compiled function of
``pipeline/model`` one source stamp: the hash of all the files below, so any
edit (or an upgrade) recompiles everything once. Other packages' numba
functions are not affected (their locators come after these and these
decline any file outside this folder).

Imported by physics.py and solver.py before their first ``@njit``.
"""

from __future__ import annotations

import functools
import hashlib
import os

from numba.core import caching

_DIR = os.path.dirname(os.path.abspath(__file__))
#: the files whose content the compiled code depends on
SOURCES = ("_jitcache.py", "layout.py", "physics.py", "solver.py")


@functools.lru_cache(maxsize=8)
def _stamp(signature: tuple) -> str:
    digest = hashlib.sha256()
    for name in SOURCES:
        with open(os.path.join(_DIR, name), "rb") as fh:
            digest.update(fh.read())
    return digest.hexdigest()


def model_source_stamp() -> str:
    """SHA-256 of the model's compiled sources (memoised on their mtimes and sizes)."""
    sig = []
    for name in SOURCES:
        st = os.stat(os.path.join(_DIR, name))
        sig.append((name, st.st_mtime_ns, st.st_size))
    return _stamp(tuple(sig))


class _ModelSources:
    """Mixin: one stamp for all functions defined in this folder."""

    def get_source_stamp(self):
        return model_source_stamp()

    @classmethod
    def from_function(cls, py_func, py_file):
        if os.path.dirname(os.path.abspath(py_file)) != _DIR:
            return None
        return super().from_function(py_func, py_file)


def _register() -> None:
    bases = []
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        base = getattr(caching, name, None) or getattr(caching, "_" + name, None)
        if base is not None:
            bases.append(base)
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    registry = impl._locator_classes
    for base in reversed(bases):
        cls = type("Model" + base.__name__.lstrip("_"), (_ModelSources, base), {})
        if not any(getattr(c, "__name__", "") == cls.__name__ for c in registry):
            registry.insert(0, cls)


_register()
