"""Read another bench's log (TDMS, LVM, CSV) through a bench profile into a :class:`Run`.

Open (``tdms_reader``, ``lvm_reader``, ``profile_csv_reader``), map (the
profile's group, channels, time base and metadata), convert (voltage scaling
and units to SI, gauge to absolute), then validate and assemble exactly as the
MCAP reader does (:func:`pipeline.ingest.run.assemble`): same run table, same
gaps. A sensor's end of range is its profile span (:func:`profile.span_flags`),
not the bench's sensors'; its unit is the profile's, else the file's
(:func:`signal_unit`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import InputError, TruncatedFileError
from pipeline.ingest import profile as pf
from pipeline.ingest.log_file import LogChannel, LogFile
from pipeline.ingest.meta import RIG_DEFAULTS, MetaError, parse_meta
from pipeline.ingest.run import CHANNEL_COLUMNS, VALVES, AssemblyError, Run, assemble

#: The run table's clock: the 1 kHz of the bench's logger [s].
CLOCK_S = 1e-3


def read_log(path: str | Path, profile: pf.Profile) -> LogFile:
    """Open a log in the format the profile reads it (:meth:`Profile.format_of`)."""
    fmt = profile.format_of(path)
    if not Path(path).exists():
        raise InputError(path, "no such file")
    if fmt == "tdms":
        from pipeline.ingest.tdms_reader import read_tdms

        return read_tdms(path)
    if fmt == "lvm":
        from pipeline.ingest.lvm_reader import read_lvm

        return read_lvm(path)
    from pipeline.ingest.profile_csv_reader import read_profile_csv

    o = profile.csv
    keys = ("encoding", "delimiter", "decimal", "skip_rows")
    hints = {k: f"csv.{k} in {_where(profile)}" for k in keys}
    return read_profile_csv(path, o.delimiter, o.decimal, o.encoding, o.skip_rows, hints)


def _where(profile: pf.Profile) -> str:
    return f"profile {Path(profile.path).name or profile.name}"


def select_group(log: LogFile, profile: pf.Profile) -> dict[str, LogChannel]:
    """The channels the profile reads: its ``group``, or the file's only group."""
    path = log.path
    if profile.group is None:
        if len(log.groups) == 1:
            return next(iter(log.groups.values()))
        raise InputError(
            path,
            f"has {len(log.groups)} groups ({', '.join(map(repr, log.groups))}); "
            f"name the one to read with group: in {_where(profile)}",
        )
    if log.format != "tdms":
        return next(iter(log.groups.values()))
    if profile.group not in log.groups:
        raise InputError(
            path,
            f"{_where(profile)} reads group {profile.group!r}, which the file lacks"
            f"{pf.nearest(profile.group, log.groups)}; groups: {', '.join(map(repr, log.groups))}",
        )
    return log.groups[profile.group]


def _channel(path, group: dict[str, LogChannel], name: str, what: str, profile) -> LogChannel:
    if name not in group:
        raise InputError(
            path,
            f"{_where(profile)} maps {what} to channel {name!r}, which the file lacks"
            f"{pf.nearest(name, group)}",
        )
    ch = group[name]
    if ch.bad is not None:
        row, text = ch.bad
        wrong_mark = profile.csv.decimal == "." and "," in text
        comma = f" (is csv.decimal in {_where(profile)} right?)" if wrong_mark else ""
        raise InputError(path, f"row {row}, column {name!r}: {text!r} is not a number{comma}")
    if ch.data.dtype == object:
        raise InputError(path, f"channel {name!r} ({what}) holds text, not numbers")
    return ch


def _seconds(ch: LogChannel) -> np.ndarray:
    if np.issubdtype(ch.data.dtype, np.datetime64):
        return (ch.data - ch.data[0]) / np.timedelta64(1, "ns") * 1e-9
    return np.asarray(ch.data, dtype=float)


def _time_base(path, profile, group, used: dict[str, LogChannel]) -> np.ndarray:
    """Times of the samples [s]: the time channel, the fixed rate or the waveform timing."""
    tspec = profile.time
    n = len(next(iter(used.values())))
    if tspec.channel is not None:
        ch = _channel(path, group, tspec.channel, "time", profile)
        t = _seconds(ch)
        bad = np.flatnonzero(~np.isfinite(t))
        if len(bad):
            raise InputError(path, f"time channel {ch.name!r}: sample {int(bad[0])} has no time")
        back = np.flatnonzero(np.diff(t) < 0)
        if len(back):
            i = int(back[0])
            raise InputError(
                path,
                f"time channel {ch.name!r}: times go backwards at sample {i + 1} "
                f"({t[i + 1]:.6f} s after {t[i]:.6f} s)",
            )
        return t
    if tspec.rate_hz is not None:
        return np.arange(n) / tspec.rate_hz
    timing = {name: (ch.t0 or 0.0, ch.dt) for name, ch in used.items()}
    lacking = [ch.name for name, ch in used.items() if not ch.dt or ch.dt <= 0]
    if lacking:
        raise InputError(
            path,
            f"time: waveform, but channel(s) {', '.join(map(repr, lacking))} have no "
            "waveform timing (wf_increment / Delta_X); use time: {channel: ...} or {rate_hz: ...}",
        )
    ref_name = next(iter(used))
    t0, dt = timing[ref_name]
    differ = [
        used[s].name
        for s, (a, b) in timing.items()
        if abs(b - dt) > 1e-9 * dt or abs(a - t0) > 0.5 * dt
    ]
    if differ:
        raise InputError(
            path,
            f"channel(s) {', '.join(map(repr, differ))} have other waveform timing than "
            f"{used[ref_name].name!r} (wf_start_offset {t0:g} s, wf_increment {dt:g} s)",
        )
    return t0 + np.arange(n) * dt


def _equal_lengths(path, log: LogFile, used: dict[str, LogChannel], salvage: bool, warnings):
    """All mapped channels must be equally long; a salvaged truncated file is cut to the shortest."""
    lengths = {ch.name: len(ch) for ch in used.values()}
    if len(set(lengths.values())) <= 1:
        return used
    if log.truncation and salvage:
        n = min(lengths.values())
        warnings.append(
            f"salvaged: channels cut to the {n} sample(s) all of them hold "
            f"(the longest had {max(lengths.values())})"
        )
        return {
            s: LogChannel(c.name, c.data[:n], c.unit, c.t0, c.dt, c.start) for s, c in used.items()
        }
    longest = max(lengths.values())
    short = ", ".join(f"{k!r} {v}" for k, v in lengths.items() if v != longest)
    raise InputError(
        path,
        f"channels of unequal length: {short} sample(s), the others {longest}",
    )


def run_meta(path, profile: pf.Profile, log: LogFile) -> tuple[dict, dict]:
    """The ``eer.run`` and ``eer.rig`` strings of one log, later sources winning.

    Sources: the profile's ``meta:``; the log's start time as ``date``; TDMS
    root properties named like a key; the fields of ``run_id_pattern`` in the
    file's stem. ``run_id`` is the stem.
    """
    stem = Path(path).stem
    merged: dict = dict(profile.meta)
    if log.start:
        merged["date"] = log.start
    if log.format == "tdms":
        merged.update({k: v for k, v in log.properties.items() if k in pf.META_KEYS})
    if profile.run_id_pattern:
        m = pf.compile_pattern(profile.run_id_pattern).fullmatch(stem)
        if m is None:
            raise InputError(
                path,
                f"file name {stem!r} does not match run_id_pattern "
                f"{profile.run_id_pattern!r} of {_where(profile)}",
            )
        merged.update(m.groupdict())
    run = {k: v for k, v in merged.items() if k not in RIG_DEFAULTS}
    run["run_id"] = stem
    rig = {k: v for k, v in merged.items() if k in RIG_DEFAULTS}
    return run, rig


def read_profiled(path: str | Path, profile: pf.Profile, salvage: bool = False) -> Run:
    """Read one log through ``profile`` into a :class:`Run` (SI, absolute pressures).

    Parameters
    ----------
    path : str or Path
        A TDMS, LVM or CSV log.
    profile : Profile
    salvage : bool
        Accept a TDMS file a crashed logger left truncated: keep the samples
        every mapped channel holds (the run's warnings say how many).

    Raises
    ------
    InputError
        The log breaks the profile or the bench contract (``FILE: defect``).
    TruncatedFileError
        The file ends early and ``salvage`` is False.
    """
    path = Path(path)
    log = read_log(path, profile)
    warnings = list(log.warnings)
    group = select_group(log, profile)
    mapped = profile.mapped()
    used = {s: _channel(path, group, sig.channel, s, profile) for s, sig in mapped.items()}
    if log.truncation:
        n_read = min(len(c) for c in used.values())
        what = (
            f"truncated TDMS (a crashed logger?): {n_read} sample(s) of every mapped channel "
            f"could be read, the rest is lost (npTDMS: {log.truncation.split(',')[0]})"
        )
        if not salvage:
            raise TruncatedFileError(path, what + "; use --salvage to keep what was read")
        warnings.append("salvaged " + what)
    if profile.time.channel is not None:
        used["time"] = _channel(path, group, profile.time.channel, "time", profile)
    used = _equal_lengths(path, log, used, salvage, warnings)
    time_ch = used.pop("time", None)
    if time_ch is not None:
        group = {**group, time_ch.name: time_ch}
    n = len(next(iter(used.values())))
    if n < 2:
        raise InputError(path, f"has {n} sample(s); a run needs at least 2")
    t = _time_base(path, profile, group, used)
    try:
        run, rig = run_meta(path, profile, log)
        meta, meta_warnings = parse_meta(run, rig)
    except MetaError as exc:
        raise InputError(path, f"{exc} (from {_where(profile)}, the file and its name)") from None
    warnings.extend(meta_warnings)
    values = {}
    for s, sig in mapped.items():
        raw = np.asarray(used[s].data, dtype=float)
        if pf.KIND[s] == "valve":
            values[s] = raw
            continue
        unit = signal_unit(path, s, sig, used[s], profile, warnings)
        warnings.extend(pf.span_flags(s, sig, unit, raw, t))
        scale, offset = pf.linear(sig.model_copy(update={"unit": unit}), meta.ambient_pressure_pa)
        values[s] = raw * scale + offset
    states = np.column_stack([_valve(path, values.pop(v), mapped[v], used[v].name) for v in VALVES])
    t, values, states = to_clock(t, values, states)
    t_ns = np.rint(t * 1e9).astype(np.int64)
    channels = {}
    for name, cols in CHANNEL_COLUMNS.items():
        present = {c: values[c] for c in cols if c in values}
        if present:
            channels[name] = (t_ns, present)
    for s in pf.OPTIONAL_SIGNALS:
        if s not in mapped:
            warnings.append(f"{s} is not mapped by {_where(profile)}; its column is NaN")
    change = np.concatenate(([True], (np.diff(states, axis=0) != 0).any(axis=1)))
    try:
        out = assemble(
            meta,
            t_ns,
            channels,
            (t_ns[change], states[change]),
            str(path),
            warnings,
            bench_sensors=False,
        )
    except AssemblyError as exc:
        raise InputError(path, str(exc)) from None
    out.profile = profile.name
    return out


def signal_unit(path, name: str, sig: pf.Signal, ch: LogChannel, profile, warnings) -> str:
    """The unit a sensor's channel is read in: the profile's, else the file's.

    Where both give one and they disagree (another unit, or a voltage where the
    profile has no ``volts``), the profile's wins and ``warnings`` says so.

    Raises
    ------
    InputError
        Neither gives a unit of the signal's kind, or the file's lacks a reference.
    """
    kind = pf.KIND[name]
    stated = (ch.unit or "").strip()
    where = _where(profile)
    if sig.unit is None:
        unit = pf.unit_named(kind, stated)
        if unit is None:
            said = f"gives it in {stated!r}" if stated else "states no unit"
            raise InputError(
                path,
                f"{where} gives signals.{name} no unit and the file {said} for channel "
                f"{ch.name!r}; set signals.{name}.unit ({', '.join(pf.UNITS[kind])})",
            )
        bad = pf.unit_defects(f"signals.{name}", kind, unit, sig.reference)
        if bad:
            raise InputError(path, f"{where}: {bad[0]} (channel {ch.name!r} is in {unit})")
        return unit
    stated_kind = pf.unit_kind(stated)
    if stated_kind is None:
        return sig.unit
    if sig.volts is not None:
        if stated_kind != "volt":
            warnings.append(
                f"{name}: the file gives channel {ch.name!r} in {stated}, {where} scales it "
                f"as a voltage (volts: {list(sig.volts)}); the profile's is used"
            )
    elif stated.lower() != sig.unit.lower():
        warnings.append(
            f"{name}: the file gives channel {ch.name!r} in {stated}, {where} in {sig.unit}; "
            "the profile's is used"
        )
    return sig.unit


def to_clock(
    t: np.ndarray, values: dict[str, np.ndarray], states: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """Put a log sampled faster than the 1 kHz clock on that clock.

    A log whose sample interval is below 0.75 of :data:`CLOCK_S` is binned into
    ticks of 1 ms from its first sample: a sensor's value at a tick is the mean
    of its samples in ``[t, t + 1 ms)`` (NaN ones left out), a valve's state is
    its state at the tick's first sample. A tick without samples is missing (a
    gap). Slower logs are returned unchanged (their own clock, as for MCAP).

    Parameters
    ----------
    t : ndarray
        Sample times [s], non-decreasing.
    values : dict of str to ndarray
        Sensor columns (SI).
    states : ndarray of bool, shape (n, 3)
        Valve states per sample.

    Returns
    -------
    t, values, states
        On the 1 kHz clock (times [s] of the ticks that hold samples).
    """
    steps = np.diff(t)
    positive = steps[steps > 0]
    if not len(positive) or float(np.median(positive)) >= 0.75 * CLOCK_S:
        return t, values, states
    tick = np.floor((t - t[0]) / CLOCK_S + 1e-6).astype(np.int64)
    ticks, first = np.unique(tick, return_index=True)
    n = int(ticks[-1]) + 1
    out = {}
    for col, v in values.items():
        ok = ~np.isnan(v)
        total = np.bincount(tick[ok], weights=v[ok], minlength=n)
        count = np.bincount(tick[ok], minlength=n)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[col] = np.where(count > 0, total / np.maximum(count, 1), np.nan)[ticks]
    return t[0] + ticks * CLOCK_S, out, states[first]


def _valve(path, raw: np.ndarray, sig: pf.Signal, name: str) -> np.ndarray:
    """Energised where the channel is above the threshold; a missing value keeps the last state."""
    if np.isnan(raw).all():
        raise InputError(path, f"valve channel {name!r} has no values")
    threshold = pf.VALVE_THRESHOLD if sig.threshold is None else sig.threshold
    state = np.where(np.isnan(raw), np.nan, raw > threshold)
    filled = np.flatnonzero(~np.isnan(state))
    idx = np.maximum.accumulate(np.where(~np.isnan(state), np.arange(len(state)), 0))
    idx[: filled[0]] = filled[0]
    return state[idx].astype(bool)
