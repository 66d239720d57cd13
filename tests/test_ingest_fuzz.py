"""Property-based fuzzing of the readers: every outcome is a correct table or a clean error.

Valid MCAP and CSV files (extracts of a real run) are mutated - truncated, byte
flipped, a field given the wrong type, times shuffled - and read. The reader
must either return a run whose table keeps the contract (and equals the
original where the mutation cannot have touched the data) or raise
``InputError`` whose message starts with the file name. Any other exception
is a bug.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline import read_run
from pipeline.errors import InputError
from pipeline.ingest import COLUMNS
from pipeline.ingest.mcap_writer import write_run_mcap

N = 300  # samples in the fuzzed extract (0.3 s)
FUZZ = settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


class _Base(tuple):
    """(folder, bytes, run) with a short repr, so hypothesis reports stay readable."""

    def __new__(cls, *items):
        return super().__new__(cls, items)

    def __repr__(self) -> str:
        return "<fuzz base>"


@pytest.fixture(scope="module")
def base(tmp_path_factory, reference_run):
    d = tmp_path_factory.mktemp("fuzz")
    data = reference_run.data.iloc[:N].reset_index(drop=True)
    path = write_run_mcap(d / "base.mcap", data, reference_run.meta.to_strings(), decimals=3)
    return _Base(d, path.read_bytes(), read_run(path))


def check(path, original):
    try:
        run = read_run(path)
    except InputError as exc:
        assert str(exc).startswith(f"{path}: "), str(exc)
        assert "\n" not in str(exc)
        return None
    d = run.data
    assert list(d.columns) == list(COLUMNS)
    assert (np.diff(d["t"]) > 0).all()
    for v in ("val1", "val2", "val3"):
        assert d[v].dtype == bool
    if run.meta == original.meta and len(d) == len(original.data):
        for col in COLUMNS:
            a, b = d[col].to_numpy(float), original.data[col].to_numpy(float)
            assert np.array_equal(a, b, equal_nan=True), col
    return run


@FUZZ
@given(cut=st.integers(min_value=0, max_value=10**9))
def test_truncation(base, cut):
    d, raw, original = base
    p = d / "cut.mcap"
    p.write_bytes(raw[: cut % len(raw)])
    check(p, original)


@FUZZ
@given(
    flips=st.lists(st.tuples(st.integers(0, 10**9), st.integers(1, 255)), min_size=1, max_size=4)
)
def test_byte_flips(base, flips):
    d, raw, original = base
    buf = bytearray(raw)
    for pos, xor in flips:
        buf[pos % len(buf)] ^= xor
    p = d / "flip.mcap"
    p.write_bytes(bytes(buf))
    check(p, original)


#: the run-table column, and its channel and field in the file, that a test corrupts
FIELDS = {
    "p_a": ("/bench/pressure", "chamber_a"),
    "p_t": ("/bench/pressure", "tank"),
    "x": ("/bench/displacement", "x"),
    "force": ("/bench/force", "force"),
    "q_tank": ("/bench/flow", "to_tank"),
}
#: examples of test_wrong_field_type that must reach the reader: every one (hypothesis
#: runs ``max_examples`` unless it finds the space exhausted, which a row x value space of
#: 300 rows and open-ended text is not)
REACHED_MIN = FUZZ.max_examples


@pytest.fixture(scope="module")
def base_messages(base):
    """The base file as hand-made messages: ``(metadata, channels, [(topic, t_ns, payload)])``."""
    import orjson
    from mcap.reader import make_reader

    d, _raw, original = base
    with open(d / "base.mcap", "rb") as fh:
        reader = make_reader(fh)
        channels = {c.topic: dict(c.metadata) for c in reader.get_summary().channels.values()}
        messages = [
            (channel.topic, msg.log_time, orjson.loads(msg.data))
            for _schema, channel, msg in reader.iter_messages(log_time_order=True)
        ]
    return original.meta.to_strings(), channels, messages


def test_wrong_field_type(base, base_messages):
    """A field of the wrong JSON type (text, boolean, null, array) in any message: the
    payloads are written by hand (as in test_ingest_bad_input.py, the run writer writes
    numbers only), so each example reaches the reader, which must refuse the file and
    name the channel, the field and the message."""
    from hand_mcap import raw_mcap

    d = base[0]
    meta, channels, messages = base_messages
    reached = []

    @FUZZ
    @given(
        col=st.sampled_from(sorted(FIELDS)),
        row=st.integers(0, N - 1),
        value=st.one_of(
            st.text(max_size=5),
            st.booleans(),
            st.none(),
            st.lists(st.integers(-(2**63), 2**63 - 1), max_size=2),  # JSON's (orjson's) range
        ),
    )
    def one(col, row, value):
        topic, field = FIELDS[col]
        out, k = [], 0
        for top, t, payload in messages:
            if top == topic:
                if k == row:
                    payload = {**payload, field: value}
                k += 1
            out.append((top, t, payload))
        p = raw_mcap(d / "type.mcap", meta, out, channels)
        reached.append(col)
        with pytest.raises(InputError) as info:  # never a table
            read_run(p)
        msg = str(info.value)
        assert msg.startswith(f"{p}: {topic}: field '{field}' of message {row} is "), msg
        assert "\n" not in msg

    one()
    assert len(reached) >= REACHED_MIN, f"{len(reached)} of {FUZZ.max_examples} examples read"


@FUZZ
@given(perm=st.permutations(list(range(20))))
def test_shuffled_times(base, perm):
    d, _raw, original = base
    data = original.data.copy()
    t = data["t"].to_numpy().copy()
    t[100:120] = t[100:120][list(perm)]
    data["t"] = t
    p = d / "shuffle.mcap"
    write_run_mcap(p, data, original.meta.to_strings(), decimals=3)
    run = check(p, original)
    if perm != sorted(perm):
        assert run is None  # times going backwards is always refused


@pytest.fixture(scope="module")
def csv_base(tmp_path_factory, raw_dir):
    d = tmp_path_factory.mktemp("fuzzcsv")
    lines = (raw_dir / "csv" / "ps6_pb1.0_vt4.csv").read_text().splitlines()[: N + 1]
    side = (raw_dir / "csv" / "ps6_pb1.0_vt4.json").read_text()
    return _Base(d, "\n".join(lines) + "\n", side)


@FUZZ
@given(
    ops=st.lists(
        st.tuples(
            st.sampled_from(["cut", "flip", "drop"]), st.integers(0, 10**9), st.integers(1, 127)
        ),
        min_size=1,
        max_size=3,
    )
)
def test_csv_mutations(csv_base, ops):
    d, text, side = csv_base
    buf = bytearray(text.encode())
    for op, pos, val in ops:
        if not buf:
            break
        i = pos % len(buf)
        if op == "cut":
            buf = buf[:i]
        elif op == "flip":
            buf[i] = val
        else:
            del buf[i : i + val]
    p = d / "ps6_pb1.0_vt4.csv"
    p.write_bytes(bytes(buf))
    (d / "ps6_pb1.0_vt4.json").write_text(side)
    try:
        run = read_run(p)
    except InputError as exc:
        assert str(exc).startswith(str(p)) and "\n" not in str(exc)
        return
    assert list(run.data.columns) == list(COLUMNS)
    assert (np.diff(run.data["t"]) > 0).all()


@FUZZ
@given(junk=st.binary(max_size=200))
def test_sidecar_garbage(csv_base, junk):
    d, text, _side = csv_base
    p = d / "ps6_pb1.0_vt4.csv"
    p.write_text(text)
    (d / "ps6_pb1.0_vt4.json").write_bytes(junk)
    with pytest.raises(InputError) as info:
        read_run(p)
    assert "ps6_pb1.0_vt4" in str(info.value)
