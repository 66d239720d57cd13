"""Numba's disk cache for the model, in a folder keyed on the hash of the model's sources.

numba's ``cache=True`` checks only the file that defines a function: an edit of
``physics.py`` or ``layout.py`` (whose state and parameter indices numba freezes into
the code) would otherwise leave ``solver.py``'s cached kernel stale and silently wrong.
Every compiled function of ``pipeline/model`` is therefore decorated with :func:`njit`
here, which is ``numba.njit(cache=True)`` with numba's documented cache-folder setting
(``NUMBA_CACHE_DIR``, i.e. ``numba.config.CACHE_DIR``) pointed, while the function is
decorated, at a folder named after the SHA-256 of all ``pipeline/model/*.py`` files, the
shared constants they import (``pipeline/constants.py``, ``pipeline/schema.py``) and the
numba version. Any edit or upgrade therefore starts from an empty folder and
compiles everything once; numba's own checks still apply inside the folder. The
setting is restored after each decoration (numba fixes a function's cache path when it
is decorated), so other packages' numba functions keep their own cache places.

The folder is ``$NUMBA_CACHE_DIR/eer-model-<hash>`` when the user set
``NUMBA_CACHE_DIR``, else ``$XDG_CACHE_HOME/eer-pipeline/numba/<hash>`` (default
``~/.cache``), else, when that cannot be created, one under the temporary folder.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import tempfile
from pathlib import Path

import numba
import numba.core.options

log = logging.getLogger(__name__)

_DIR = Path(__file__).resolve().parent
#: files outside pipeline/model whose module-level values compiled code freezes
#: (physics.py imports RHO_ANR and T_ANR; layout.py the schema's names)
_SHARED = ("constants.py", "schema.py")
_MARKER = ".compiled"
_announced = False


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """SHA-256 (16 hex digits) of every model source file, ``pipeline/constants.py``,
    ``pipeline/schema.py`` and the numba version."""
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(_DIR.glob("*.py")) + [_DIR.parent / name for name in _SHARED]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def cache_dir() -> Path:
    """The model's cache folder for the present sources (created on first use)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        candidates = [Path(user) / f"eer-model-{source_hash()}"]
    else:
        home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        candidates = [Path(home) / "eer-pipeline" / "numba" / source_hash()]
    candidates.append(
        Path(tempfile.gettempdir()) / f"eer-pipeline-numba-{os.getuid()}" / source_hash()
    )
    for path in candidates:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    return candidates[-1]


#: numba's switch of its runtime's reference counting for one function (``_nrt``, an
#: option of numba's CPU target since 2015; absent, every function keeps the runtime)
_NRT_OPTION = "_nrt" if hasattr(numba.core.options.DefaultOptions, "_nrt") else None


def njit(*args, nrt: bool = True, **options):
    """``numba.njit`` with ``cache=True`` in :func:`cache_dir` (same options otherwise).

    ``nrt=False`` compiles the function without numba's runtime (NRT): no atomic
    reference count on its array arguments and views at every call. Such a function
    cannot allocate or return an array (numba refuses to compile it if it tries); it
    may read and write the arrays it is given. The model's inner functions (the
    right-hand side, the steps, the tick loop) are compiled so: with the runtime the
    ``lock``-prefixed increments and decrements took 59 % of a fit replay's CPU
    (``perf``, 2026-12-24; docs/model.md, "Reference counts"). Where numba lacks the
    option the function keeps the runtime: slower, the same results.
    """
    if args and callable(args[0]):
        return njit(nrt=nrt, **options)(args[0])
    options.setdefault("cache", True)
    options.setdefault("error_model", "numpy")
    if not nrt and _NRT_OPTION is not None:
        options[_NRT_OPTION] = False

    def decorate(func):
        previous = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(cache_dir())
        try:
            return numba.njit(*args, **options)(func)
        finally:
            numba.config.CACHE_DIR = previous

    return decorate


def is_warm() -> bool:
    """True when a process already compiled the kernel into :func:`cache_dir`."""
    return (cache_dir() / _MARKER).exists()


def announce_compile() -> None:
    """Say once per process, at INFO, that the first call compiles the kernel."""
    global _announced
    if _announced:
        return
    _announced = True
    if not is_warm():
        log.info(
            "compiling the model kernel (once after an install or a change of pipeline/model; "
            "about 1-2 min on 2 cores; cached in %s)",
            cache_dir(),
        )


def mark_warm() -> None:
    """Record that the kernel is compiled into :func:`cache_dir` (after its first run)."""
    marker = cache_dir() / _MARKER
    if not marker.exists():
        try:
            marker.touch()
        except OSError:
            pass
