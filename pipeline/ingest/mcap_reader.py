"""Reader of the bench's MCAP files (bench-log-format.md).

Open, parse, validate (STYLE.md habit 4). For speed the reader walks the
file's records once with the official ``mcap`` stream reader, decompresses
each chunk itself and slices the raw message payloads out of it; the JSON of
one channel is then decoded in one ``orjson`` call over all its messages
instead of one ``json.loads`` per message (``benchmarks/ingest.py``).
"""

from __future__ import annotations

import io
import struct
import zlib
from array import array
from pathlib import Path

import numpy as np
import orjson

from pipeline.errors import InputError, TruncatedFileError
from pipeline.ingest import units
from pipeline.ingest.meta import MetaError, parse_meta
from pipeline.ingest.run import VALVES, AssemblyError, Run, assemble

MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05
_MSG_HEADER = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time

#: topic -> (schema name, fields, required)
TOPICS = {
    "/bench/pressure": ("eer.Pressure", ("chamber_a", "chamber_b", "tank", "supply"), True),
    "/bench/displacement": ("eer.Displacement", ("x",), True),
    "/bench/force": ("eer.Force", ("force",), False),
    "/bench/flow": ("eer.Flow", ("supply", "to_tank"), False),
    "/bench/valves": ("eer.Valves", ("val1", "val2", "val3"), True),
}


class _Channel:
    """One channel's raw messages: times, and payloads joined per chunk (compact)."""

    __slots__ = ("encoding", "id", "metadata", "parts", "pending", "times", "topic")

    def __init__(self, cid: int, topic: str, encoding: str, metadata: dict):
        self.id, self.topic, self.encoding, self.metadata = cid, topic, encoding, dict(metadata)
        self.times = array("q")
        self.pending: list = []  # payload views of the chunk being parsed
        self.parts: list[tuple[bytes, int]] = []  # (comma-joined payloads, count)

    def flush(self) -> None:
        """Join the pending payloads into one part, releasing the chunk's buffer."""
        if self.pending:
            self.parts.append((b",".join(self.pending), len(self.pending)))
            self.pending = []

    @property
    def n_messages(self) -> int:
        return len(self.times)


def _decompress(chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"chunk compression {chunk.compression!r} is not supported")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk decompresses to a different size than its header says")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch (corrupted data)")
    return data


def _parse_chunk(data: bytes, channels: dict[int, _Channel], schemas: dict) -> int:
    """Slice the message records out of one decompressed chunk; return the count."""
    from mcap.records import Channel, Schema

    off, end, count = 0, len(data), 0
    unpack = _MSG_HEADER.unpack_from
    view = memoryview(data)
    while off < end:
        if off + 9 > end:
            raise ValueError("chunk ends inside a record header")
        op = data[off]
        length = int.from_bytes(data[off + 1 : off + 9], "little")
        body, off = off + 9, off + 9 + length
        if off > end:
            raise ValueError("chunk record runs past the end of its chunk")
        if op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = unpack(data, body)
            ch = channels.get(cid)
            if ch is None:
                raise ValueError(f"message on channel id {cid} before that channel is defined")
            ch.times.append(log_time)
            ch.pending.append(view[body + 22 : off])
            count += 1
        elif op == _OP_CHANNEL:
            rec = _record(Channel, view[body:off])
            channels.setdefault(
                rec.id, _Channel(rec.id, rec.topic, rec.message_encoding, rec.metadata)
            )
        elif op == _OP_SCHEMA:
            rec = _record(Schema, view[body:off])
            schemas[rec.id] = rec
    return count


class _Chunk:
    __slots__ = ("compression", "data", "uncompressed_crc", "uncompressed_size")

    def __init__(self, body: memoryview):
        self.uncompressed_size, self.uncompressed_crc = struct.unpack_from("<QI", body, 16)
        n = int.from_bytes(body[28:32], "little")
        self.compression = bytes(body[32 : 32 + n]).decode()
        size = int.from_bytes(body[32 + n : 40 + n], "little")
        self.data = body[40 + n : 40 + n + size]
        if len(self.data) != size:
            raise ValueError("chunk record is shorter than its records field says")


def _record(cls, body: memoryview):
    from mcap.data_stream import ReadDataStream

    try:
        return cls.read(ReadDataStream(io.BytesIO(body)))
    except Exception as exc:  # EndOfFile, struct and Unicode errors: a damaged record
        raise ValueError(f"damaged {cls.__name__} record ({type(exc).__name__})") from None


def _walk(raw: bytes):
    """Walk the file's top-level records once.

    Returns ``(channels, metadata, n_msgs, truncation)``; ``truncation`` is None
    for a complete file, else the reason it ends early. Raises ValueError on a
    corrupted record (bad CRC, bad chunk, unknown compression).
    """
    from mcap.records import Channel, Metadata

    channels: dict[int, _Channel] = {}
    schemas: dict = {}
    metadata: dict[str, dict] = {}
    n_msgs, off, end = 0, len(MAGIC), len(raw)
    view = memoryview(raw)
    truncation = None
    saw_footer = False
    while off < end:
        if off + 9 > end:
            truncation = "the file ends inside a record header"
            break
        op = raw[off]
        length = int.from_bytes(raw[off + 1 : off + 9], "little")
        body_start, next_off = off + 9, off + 9 + length
        if next_off > end:
            truncation = f"the last record (opcode 0x{op:02x}) is cut off"
            break
        body = view[body_start:next_off]
        if op == 0x06:  # chunk
            try:
                n_msgs += _parse_chunk(_decompress(_Chunk(body)), channels, schemas)
                for ch in channels.values():
                    ch.flush()
            except Exception as exc:  # zstd/lz4/struct/mcap errors: all mean a bad chunk
                raise ValueError(f"corrupted chunk at byte {off}: {exc}") from None
        elif op == 0x0C:  # metadata
            rec = _record(Metadata, body)
            metadata[rec.name] = dict(rec.metadata)
        elif op == _OP_CHANNEL:
            rec = _record(Channel, body)
            channels.setdefault(
                rec.id, _Channel(rec.id, rec.topic, rec.message_encoding, rec.metadata)
            )
        elif op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = _MSG_HEADER.unpack_from(body, 0)
            ch = channels.get(cid)
            if ch is None:
                raise ValueError(f"message on channel id {cid} before its channel")
            ch.times.append(log_time)
            ch.pending.append(body[22:])
            ch.flush()
            n_msgs += 1
        elif op == 0x0F:  # data end: CRC of everything before it
            crc = int.from_bytes(body[0:4], "little")
            if crc and zlib.crc32(view[:off]) != crc:
                raise ValueError("data section CRC mismatch (the file is corrupted)")
        elif op == 0x02:  # footer
            saw_footer = True
            break
        elif op == 0x00 or op > 0x7F:
            raise ValueError(f"invalid record opcode 0x{op:02x} at byte {off}")
        off = next_off
    if truncation is None and not saw_footer:
        truncation = "no footer record"
    return channels, metadata, n_msgs, truncation


def _decode(path: Path, ch: _Channel, fields: tuple[str, ...], kind: type) -> dict:
    """Decode a channel's payloads, one orjson call per chunk; check the field types."""
    allowed = {bool} if kind is bool else {int, float}
    dtype = bool if kind is bool else float
    pieces: dict[str, list[np.ndarray]] = {f: [] for f in fields}
    base = 0
    for part, count in ch.parts:
        try:
            records = orjson.loads(b"[" + part + b"]")
        except orjson.JSONDecodeError:
            records = None
        if records is None or len(records) != count:
            raise InputError(
                path,
                f"{ch.topic}: a message in messages {base} to {base + count - 1} is not valid JSON",
            )
        if set(map(type, records)) != {dict}:
            i = next(i for i, r in enumerate(records) if type(r) is not dict)
            raise InputError(path, f"{ch.topic}: message {base + i} is not a JSON object")
        for f in fields:
            values = [r.get(f) for r in records]
            if not set(map(type, values)) <= allowed:
                i = next(i for i, v in enumerate(values) if type(v) not in allowed)
                bad = records[i].get(f)
                what = "missing" if f not in records[i] else f"{type(bad).__name__} {bad!r}"
                raise InputError(
                    path,
                    f"{ch.topic}: field '{f}' of message {base + i} is {what}, expected "
                    f"{'a boolean' if kind is bool else 'a number'}",
                )
            pieces[f].append(np.array(values, dtype=dtype))
        base += count
    return {f: np.concatenate(p) if p else np.array([], dtype=dtype) for f, p in pieces.items()}


def _times(path: Path, ch: _Channel) -> np.ndarray:
    t = np.array(ch.times, dtype=np.int64)
    back = np.flatnonzero(np.diff(t) < 0)
    if len(back):
        raise InputError(
            path,
            f"{ch.topic}: times go backwards at message {int(back[0]) + 1} "
            f"(log_time {t[back[0] + 1]} ns after {t[back[0]]} ns)",
        )
    return t


def read_mcap(path: str | Path, salvage: bool = False) -> Run:
    """Read one bench MCAP file into a :class:`Run` (SI units, absolute pressures).

    Parameters
    ----------
    path : str or Path
    salvage : bool
        Accept a truncated file: keep what could be read (and say how much was
        lost in the run's warnings). Without it a truncated file is refused.

    Raises
    ------
    InputError
        The file breaks the bench contract; the message says how.
    TruncatedFileError
        The file ends early and ``salvage`` is False.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror})") from None
    if len(raw) == 0:
        raise InputError(path, "empty file (0 bytes)")
    if not raw.startswith(MAGIC):
        raise InputError(path, "not an MCAP file (the MCAP magic bytes are missing)")
    try:
        channels, metadata, n_msgs, truncation = _walk(raw)
    except (ValueError, struct.error, UnicodeDecodeError) as exc:
        raise InputError(path, f"corrupt MCAP: {exc}") from None
    warnings: list[str] = []
    if truncation is not None:
        read_to = max((max(c.times) for c in channels.values() if len(c.times)), default=None)
        start = min((min(c.times) for c in channels.values() if len(c.times)), default=None)
        span = f"{(read_to - start) * 1e-9:.3f} s" if read_to is not None else "0 s"
        what = (
            f"truncated MCAP ({len(raw)} bytes; {truncation}): "
            f"{n_msgs} messages covering {span} could be read, the summary is lost and "
            "so is everything logged after that"
        )
        if not salvage:
            raise TruncatedFileError(path, what + "; use --salvage to keep what was read")
        warnings.append("salvaged " + what)
    return _build(path, channels, metadata, warnings)


def _build(path: Path, channels: dict[int, _Channel], metadata: dict, warnings: list[str]):
    try:
        meta, meta_warnings = parse_meta(metadata.get("eer.run"), metadata.get("eer.rig"))
    except MetaError as exc:
        raise InputError(path, str(exc)) from None
    warnings.extend(meta_warnings)
    by_topic = {}
    for ch in channels.values():
        if ch.topic in by_topic:
            raise InputError(path, f"topic {ch.topic} appears on two channels")
        by_topic[ch.topic] = ch
    for topic, (_schema, _fields, required) in TOPICS.items():
        ch = by_topic.get(topic)
        if ch is None or not len(ch.times):
            state = "missing" if ch is None else "empty (no messages)"
            if required:
                raise InputError(path, f"channel {topic} is {state}")
            warnings.append(f"channel {topic} is {state}; its columns are NaN")
        elif ch.encoding != "json":
            raise InputError(
                path, f"channel {topic} has message encoding {ch.encoding!r}, expected 'json'"
            )
    p_amb = meta.ambient_pressure_pa
    decoded = {}
    try:
        ch = by_topic["/bench/pressure"]
        scale, offset = units.pressure_to_pa_abs(
            ch.metadata.get("unit"), ch.metadata.get("reference"), p_amb
        )
        v = _decode(path, ch, TOPICS[ch.topic][1], float)
        clock = _times(path, ch)
        decoded["pressure"] = (
            clock,
            {
                col: v[f] * scale + offset
                for col, f in zip(("p_a", "p_b", "p_t", "p_s"), TOPICS[ch.topic][1], strict=True)
            },
        )
        ch = by_topic["/bench/displacement"]
        scale = units.length_to_m(ch.metadata.get("unit"))
        decoded["displacement"] = (
            _times(path, ch),
            {"x": _decode(path, ch, ("x",), float)["x"] * scale},
        )
        ch = by_topic.get("/bench/force")
        if ch is not None and len(ch.times):
            scale = units.force_to_n(ch.metadata.get("unit"))
            decoded["force"] = (
                _times(path, ch),
                {"force": _decode(path, ch, ("force",), float)["force"] * scale},
            )
        ch = by_topic.get("/bench/flow")
        if ch is not None and len(ch.times):
            scale = units.flow_to_kg_s(ch.metadata.get("unit"), ch.metadata.get("reference"))
            v = _decode(path, ch, ("supply", "to_tank"), float)
            decoded["flow"] = (
                _times(path, ch),
                {"q_supply": v["supply"] * scale, "q_tank": v["to_tank"] * scale},
            )
    except units.UnitError as exc:
        raise InputError(path, f"{ch.topic}: {exc}") from None
    ch = by_topic["/bench/valves"]
    v = _decode(path, ch, VALVES, bool)
    valves = (_times(path, ch), np.column_stack([v[k] for k in VALVES]))
    try:
        return assemble(meta, clock, decoded, valves, str(path), warnings)
    except AssemblyError as exc:
        raise InputError(path, str(exc)) from None
