"""Light helpers of the ``eer`` commands' options: the kind of each path option, checked
before a command does any work, and ``--print-config``.

Each command module declares its path options in ``PATHS`` (option ``dest`` -> kind),
beside its ``add_arguments``; ``pipeline.cli`` checks every declared path that was
given (or defaulted) before the command runs, so a path in the wrong place is one line
``eer COMMAND: PATH: what is wrong`` and nothing is read or written:

* exit status 2 (``ParameterError``): a path of the wrong kind, a file where a folder
  is expected or a folder where a file is expected (also a file among the folders
  above an output);
* exit status 1 (``InputError``): a file that cannot be read (no permission, empty,
  or, for a YAML/JSON file, binary or not UTF-8 text), or an output that cannot be
  written (no permission).

A path that does not exist is left to the command (an output is created, a missing
input is the command's own message; some options take a name or a path).

This module imports nothing heavy: the ``eer`` parser is built from it.
"""

from __future__ import annotations

import os
from pathlib import Path

from pipeline.errors import InputError, ParameterError

#: an input file of any content (a bench log, a run table)
FILE = "file"
#: an input text file, YAML or JSON: UTF-8, not empty
TEXT = "text"
#: an input folder
DIR = "folder"
#: an input file or folder (``eer ingest PATH...``)
FILE_OR_DIR = "file or folder"
#: a file the command writes
OUT_FILE = "output file"
#: a folder the command writes into
OUT_DIR = "output folder"

KINDS = (FILE, TEXT, DIR, FILE_OR_DIR, OUT_FILE, OUT_DIR)

#: a text input longer than this is not read whole for the UTF-8 check [bytes]
TEXT_CHECK_BYTES = 16 * 2**20

#: ``dest`` values whose strings mean "no path" (e.g. ``--plots none``)
NONE_WORDS = ("none",)


def add_print_config_argument(parser, section: str) -> None:
    """The ``--print-config`` option of a stage reading ``section`` of params.yaml."""
    parser.add_argument(
        "--print-config",
        action="store_true",
        help=f"print the effective {section}: configuration (packaged defaults, "
        "params.yaml, command-line options; YAML) and exit without running",
    )


def _wrong_kind(path: Path, defect: str) -> ParameterError:
    return ParameterError(f"{path}: {defect}")


def _unreadable(path: Path, option: str) -> InputError:
    return InputError(path, f"cannot be read (permission denied; {option})")


def _check_text(path: Path, option: str) -> None:
    """``InputError`` when ``path`` is empty, binary or not UTF-8 text."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(TEXT_CHECK_BYTES)
    except PermissionError:
        raise _unreadable(path, option) from None
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror or exc}; {option})") from None
    if not head.strip():
        raise InputError(path, f"is empty ({option} takes a YAML or JSON file)")
    if b"\0" in head:
        raise InputError(path, f"is a binary file, not YAML or JSON text ({option})")
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if len(head) == TEXT_CHECK_BYTES and exc.start >= len(head) - 4:
            return  # a character cut at the end of the part read
        raise InputError(
            path,
            f"is not UTF-8 text (byte 0x{head[exc.start]:02x} at offset {exc.start}); "
            f"{option} takes a YAML or JSON file",
        ) from None


def _check_input(path: Path, kind: str, option: str) -> None:
    if kind == DIR and not path.is_dir():
        raise _wrong_kind(path, f"is a file; {option} must be a folder")
    if kind in (FILE, TEXT) and path.is_dir():
        raise _wrong_kind(path, f"is a folder; {option} must be a file")
    if path.is_dir():
        if not os.access(path, os.R_OK | os.X_OK):
            raise _unreadable(path, option)
        return
    if not path.is_file():
        raise _wrong_kind(path, f"is not a regular file or folder ({option})")
    if not os.access(path, os.R_OK):
        raise _unreadable(path, option)
    if kind == TEXT:
        _check_text(path, option)
    elif kind == FILE and path.stat().st_size == 0:
        raise InputError(path, f"is empty ({option})")


def _check_output(path: Path, kind: str, option: str) -> None:
    if path.exists():
        if kind == OUT_DIR and not path.is_dir():
            raise _wrong_kind(path, f"is a file; {option} must be a folder")
        if kind == OUT_FILE and path.is_dir():
            raise _wrong_kind(path, f"is a folder; {option} must be a file")
        target = path if kind == OUT_DIR else path.parent
    else:
        target = path.parent
    # the nearest folder that exists above the output: every one above it is created
    while not target.exists() and target != target.parent:
        target = target.parent
    if not target.is_dir():
        raise _wrong_kind(path, f"{target} is a file, not a folder ({option})")
    if not os.access(target, os.W_OK | os.X_OK):
        raise InputError(path, f"cannot be written: no permission in {target} ({option})")


def check_path(value, kind: str, option: str) -> None:
    """Check one path option's value against its kind (see the module docstring).

    Parameters
    ----------
    value : str or Path or None
        The option's value; None, an empty string or ``none`` is no path.
    kind : str
        One of :data:`KINDS`.
    option : str
        The option's name for the message (``--out``, ``PATH``).

    Raises
    ------
    ParameterError
        A path of the wrong kind (exit status 2).
    InputError
        A file that cannot be read or an output that cannot be written (exit status 1).
    """
    if value is None or str(value) == "" or str(value).lower() in NONE_WORDS:
        return
    path = Path(value)
    if kind in (OUT_FILE, OUT_DIR):
        _check_output(path, kind, option)
    elif path.exists():
        _check_input(path, kind, option)


def check_paths(args, kinds: dict[str, str], names: dict[str, str]) -> None:
    """Check every declared path option of a parsed command line.

    Parameters
    ----------
    args : argparse.Namespace
    kinds : dict of str to str
        Option ``dest`` -> kind (a command module's ``PATHS``).
    names : dict of str to str
        Option ``dest`` -> its name in messages (``--out``; the metavar of a positional).
    """
    for dest, kind in kinds.items():
        value = getattr(args, dest, None)
        for v in value if isinstance(value, list | tuple) else [value]:
            check_path(v, kind, names.get(dest, dest))
