"""TDMS files (LabVIEW's binary log format), read with npTDMS.

npTDMS (a well-kept library) decodes the segments, DAQmx raw data and
scalings; this module only turns its groups and channels into a
:class:`~pipeline.ingest.log_file.LogFile` and notices a file that a crashed
logger left truncated. npTDMS reads such a file as far as it goes and says so
through its logger (``Last segment of file has less data than expected``,
``Last segment metadata is incomplete``, ``... not a multiple of the chunk
size``); those messages are caught here and become ``LogFile.truncation``.
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.ingest.log_file import LogChannel, LogFile

_NPTDMS_LOGGER = "nptdms"


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@contextlib.contextmanager
def _npTDMS_warnings():
    """Collect npTDMS's warnings and keep them off the console.

    npTDMS's module loggers (``nptdms.reader`` ...) print through one console
    handler of its own (``nptdms.log.log_manager``); it is silenced meanwhile
    and the messages are caught on the parent ``nptdms`` logger.
    """
    from nptdms.log import log_manager

    log = logging.getLogger(_NPTDMS_LOGGER)
    handler, propagate = _Collect(), log.propagate
    console, level = log_manager.console_handler, log_manager.console_handler.level
    log.addHandler(handler)
    log.propagate = False
    console.setLevel(logging.CRITICAL + 1)
    try:
        yield handler.messages
    finally:
        console.setLevel(level)
        log.removeHandler(handler)
        log.propagate = propagate


def _iso(value) -> str | None:
    """ISO 8601 (UTC) of a TDMS timestamp, None when it is not one."""
    if isinstance(value, np.datetime64) and not np.isnat(value):
        return str(np.datetime_as_string(value, unit="ms")) + "+00:00"
    return None


def _text(value) -> str:
    iso = _iso(value)
    if iso is not None:
        return iso
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (np.floating, float)):
        return repr(float(value))
    if isinstance(value, (np.integer, int)):
        return str(int(value))
    return str(value)


def _values(channel) -> np.ndarray:
    data = channel[:]
    if np.issubdtype(data.dtype, np.datetime64):
        return data  # a timestamp channel: profile_reader makes seconds of it
    if data.dtype.kind in "biuf":
        return data
    return np.asarray(data, dtype=object)


def read_tdms(path: str | Path) -> LogFile:
    """Read every group and channel of a TDMS file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    LogFile
        ``properties`` are the file's root properties (as strings); each
        channel's ``unit`` is its ``unit_string`` property, ``t0``/``dt`` its
        ``wf_start_offset``/``wf_increment`` [s], ``start`` its ``wf_start_time``.

    Raises
    ------
    InputError
        Not a TDMS file, or nothing of it can be read.
    """
    from nptdms import TdmsFile

    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror})") from None
    if size == 0:
        raise InputError(path, "empty file (0 bytes)")
    with open(path, "rb") as fh:
        if fh.read(4) != b"TDSm":
            raise InputError(path, "not a TDMS file (it does not start with a TDSm segment)")
    with _npTDMS_warnings() as notes:
        try:
            tdms = TdmsFile.read(path)
            groups = {g.name: {c.name: _channel(c) for c in g.channels()} for g in tdms.groups()}
        except (ValueError, EOFError, KeyError, IndexError, OSError) as exc:
            raise InputError(path, f"corrupt TDMS: {type(exc).__name__}: {exc}") from None
    truncation = next(
        (n for n in notes if "Last segment" in n or "not a multiple of the chunk size" in n),
        None,
    )
    props = {str(k): _text(v) for k, v in tdms.properties.items()}
    start = next((c.start for chans in groups.values() for c in chans.values() if c.start), None)
    if not groups or not any(groups.values()):
        what = "has no channels"
        if truncation:
            what += f" ({truncation.split(',')[0].lower()}: the file is truncated)"
        raise InputError(path, what)
    return LogFile(
        path=str(path),
        format="tdms",
        groups=groups,
        properties=props,
        start=start,
        truncation=truncation,
        warnings=[n for n in notes if n != truncation and "Last segment" not in n],
    )


def _channel(channel) -> LogChannel:
    props = channel.properties

    def number(key):
        value = props.get(key)
        try:
            return float(value) if value is not None else None
        except (TypeError, ValueError):
            return None

    return LogChannel(
        name=channel.name,
        data=_values(channel),
        unit=str(props.get("unit_string", "") or ""),
        t0=number("wf_start_offset"),
        dt=number("wf_increment"),
        start=_iso(props.get("wf_start_time")),
    )
