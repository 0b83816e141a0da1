#!/usr/bin/env python3
"""Reads a radarflow recording with the official `mcap` library and checks it
against what the test expects: every channel (topic, message encoding,
metadata), its schema (name, encoding, JSON), its message count, and each
message's radarflow.message.v1 header (magic, a buffer offset inside the
record, the MCAP log time equal to the header stamp).

usage: check_mcap.py FILE.mcap EXPECTED.json
EXPECTED: {"graph": NAME, "channels": {"node/port": {"count": N,
           "schema_name": "radarflow.<kind>", "schema": <PortSchema JSON>}}}
Prints one line per channel and "ok"; exits non-zero on any difference.
"""
import json
import struct
import sys

try:
    from mcap.reader import make_reader
except ImportError:
    sys.exit("the Python `mcap` library is missing: pip install mcap")


def main():
    path, expected_path = sys.argv[1], sys.argv[2]
    with open(expected_path) as f:
        expected = json.load(f)
    want = expected["channels"]
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        header = reader.get_header()
        assert header.profile == "radarflow", header.profile
        topics = {c.topic: c for c in summary.channels.values()}
        assert sorted(topics) == sorted(want), f"channels {sorted(topics)} != {sorted(want)}"
        for topic, c in topics.items():
            assert c.message_encoding == "radarflow.message.v1", c.message_encoding
            for key in ("graph", "node", "plugin", "port"):
                assert key in c.metadata, (topic, c.metadata)
            assert c.metadata["graph"] == expected["graph"], c.metadata
            assert f'{c.metadata["node"]}/{c.metadata["port"]}' == topic, c.metadata
            s = summary.schemas[c.schema_id]
            assert s.encoding == "radarflow.schema.v1", s.encoding
            assert s.name == want[topic]["schema_name"], (topic, s.name)
            got = json.loads(s.data)
            assert got == want[topic]["schema"], (topic, got, want[topic]["schema"])
        last_seq = {}
        for schema, channel, message in reader.iter_messages():
            data = message.data
            assert data[:4] == b"RFM1", data[:4]
            (n_tensors,) = struct.unpack_from("<I", data, 4)
            seq, stamp = struct.unpack_from("<QQ", data, 8)
            (offset,) = struct.unpack_from("<Q", data, 56)
            assert 64 <= offset <= len(data) and offset % 8 == 0, offset
            assert message.log_time == stamp, (message.log_time, stamp)
            prev = last_seq.get(channel.topic)
            assert prev is None or seq > prev, (channel.topic, prev, seq)
            last_seq[channel.topic] = seq
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        stats = summary.statistics
        for topic, c in topics.items():
            n = counts.get(topic, 0)
            assert n == want[topic]["count"], (topic, n, want[topic]["count"])
            assert stats.channel_message_counts.get(c.id, 0) == n, (topic, stats.channel_message_counts)
            print(f"{topic}: {n} messages, schema {summary.schemas[c.schema_id].name}")
    chunks = summary.chunk_indexes
    assert chunks and all(ci.compression == "zstd" for ci in chunks), [ci.compression for ci in chunks]
    print("ok")


if __name__ == "__main__":
    main()
