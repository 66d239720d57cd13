"""A log of another bench as read, before a profile maps it: groups of named channels.

The TDMS, LVM and CSV readers (``tdms_reader``, ``lvm_reader``,
``profile_csv_reader``) all return a :class:`LogFile`; ``profile_reader`` maps
it onto the run table and ``eer profile`` lists it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LogChannel:
    """One channel as logged.

    Attributes
    ----------
    name : str
    data : ndarray
        Values as logged [the channel's unit]; NaN where a text log left a field empty.
    unit : str
        Unit the file states (TDMS ``unit_string``, LVM ``Y_Unit_Label``, a CSV
        header's ``[unit]``), ``''`` when none.
    t0, dt : float or None
        Waveform timing: time of the first sample and sample interval [s]
        (TDMS ``wf_start_offset``/``wf_increment``, LVM ``X0``/``Delta_X``).
    start : str or None
        Absolute start time (ISO 8601) when the file gives one.
    bad : (int, str) or None
        A text log's first cell that is not a number: its line (1-based) and
        text; the channel is then refused if a profile maps it.
    """

    name: str
    data: np.ndarray
    unit: str = ""
    t0: float | None = None
    dt: float | None = None
    start: str | None = None
    bad: tuple[int, str] | None = None

    def __len__(self) -> int:
        return len(self.data)


@dataclass
class LogFile:
    """A log: its groups of channels and its file-level properties.

    Attributes
    ----------
    path : str
    format : str
        ``tdms``, ``lvm`` or ``csv``.
    groups : dict of str to dict of str to LogChannel
        A TDMS file's groups; an LVM or CSV file has one group named ``''``.
    properties : dict of str to str
        File (root) properties (TDMS) or header keys (LVM).
    start : str or None
        Absolute start time of the log (ISO 8601) when the file gives one.
    truncation : str or None
        Why the file ends early (a crashed logger), None for a complete file.
    warnings : list of str
    dialect : dict
        CSV only: the ``delimiter``, ``decimal``, ``encoding`` and ``skip_rows`` it
        was read with, ``detected`` (the encoding was found, not given) and
        ``units`` (a units row under the header).
    """

    path: str
    format: str
    groups: dict[str, dict[str, LogChannel]]
    properties: dict[str, str] = field(default_factory=dict)
    start: str | None = None
    truncation: str | None = None
    warnings: list[str] = field(default_factory=list)
    dialect: dict = field(default_factory=dict)
