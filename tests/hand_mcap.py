"""MCAP files written message by message, for tests of the reader's defect handling.

``pipeline.ingest.mcap_writer.write_run_mcap`` writes only what the bench writes (a
number field holds a number); the broken files the reader must refuse are built here
from hand-made JSON payloads instead.
"""

from __future__ import annotations

import orjson
from mcap.writer import Writer

#: the required channels' metadata of a gauge-bar, millimetre bench log
CHANNELS = {
    "/bench/pressure": {"unit": "bar", "reference": "gauge"},
    "/bench/displacement": {"unit": "mm"},
    "/bench/valves": {},
}


def raw_mcap(path, meta, messages, channels=None):
    """Write an MCAP with hand-made messages: ``messages`` = [(topic, t_ns, payload dict)],
    ``meta`` the ``eer.run`` strings (None: no metadata record), ``channels`` the
    topics' metadata (default :data:`CHANNELS`). Returns ``path``."""
    channels = channels or CHANNELS
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        ids = {}
        for topic, md in channels.items():
            sid = w.register_schema(name=topic, encoding="jsonschema", data=b"{}")
            ids[topic] = w.register_channel(
                topic=topic, message_encoding="json", schema_id=sid, metadata=md
            )
        if meta is not None:
            w.add_metadata("eer.run", meta)
        for topic, t, payload in messages:
            w.add_message(ids[topic], log_time=t, publish_time=t, data=orjson.dumps(payload))
        w.finish()
    return path
