#!/usr/bin/env python3
"""Reads a radarflow recording with the official `mcap` library and checks it
against what the test expects: every channel (topic, message encoding,
metadata), its schema (name, encoding, JSON), its message count, and each
message's radarflow.message.v1 header (magic, a buffer offset inside the
record, the MCAP log time equal to the header stamp).

usage: check_mcap.py FILE.mcap EXPECTED.json
EXPECTED: {"graph": NAME, "channels": {"node/port": {"count": N,
           "schema_name": "radarflow.<kind>", "schema": <PortSchema JSON>}},
           "foxglove": {"/node/port[/sub]": {"count": N, "schema_name": "foxglove.<Type>"}}}

The Foxglove channels (protobuf) are decoded with their own schemas by the
`mcap-protobuf-support` decoder (pip install mcap-protobuf-support), and
each decoded message is checked for its type's invariants.
Prints one line per channel and "ok"; exits non-zero on any difference.
"""
import json
import struct
import sys

try:
    from mcap.reader import make_reader
except ImportError:
    sys.exit("the Python `mcap` library is missing: pip install mcap")
try:
    from mcap_protobuf.decoder import DecoderFactory
except ImportError:
    sys.exit("the MCAP protobuf decoder is missing: pip install mcap-protobuf-support")


def check_foxglove(schema_name, log_time, m):
    """The invariants of one decoded Foxglove message."""
    stamp = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
    assert stamp == log_time, (schema_name, stamp, log_time)
    if schema_name == "foxglove.RawImage":
        assert m.encoding == "32FC1", m.encoding
        assert m.step == 4 * m.width and len(m.data) == m.step * m.height, (m.width, m.height)
    elif schema_name == "foxglove.PointCloud":
        assert m.point_stride == 4 * len(m.fields), (m.point_stride, len(m.fields))
        assert [f.name for f in m.fields][:3] == ["x", "y", "z"], m.fields
        assert len(m.data) % m.point_stride == 0, len(m.data)
    elif schema_name == "foxglove.PoseInFrame":
        assert m.frame_id == "world", m.frame_id
        q = m.pose.orientation
        assert abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1) < 1e-6, q
    elif schema_name == "foxglove.PosesInFrame":
        assert m.frame_id == "world" and len(m.poses) >= 1, m
    elif schema_name == "foxglove.FrameTransform":
        assert m.parent_frame_id == "world" and m.child_frame_id, m
    elif schema_name == "foxglove.SceneUpdate":
        assert all(e.cubes for e in m.entities), m
    else:
        raise AssertionError(f"unexpected Foxglove schema {schema_name}")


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
        fox_want = expected.get("foxglove", {})
        fox = {c.topic: c for c in summary.channels.values() if c.message_encoding == "protobuf"}
        assert sorted(fox) == sorted(fox_want), f"Foxglove channels {sorted(fox)} != {sorted(fox_want)}"
        for topic, c in fox.items():
            s = summary.schemas[c.schema_id]
            assert s.encoding == "protobuf" and s.name == fox_want[topic]["schema_name"], (topic, s.name)
        topics = {c.topic: c for c in summary.channels.values() if c.message_encoding != "protobuf"}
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
            if channel.topic in fox:
                continue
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
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        fox_counts = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=list(fox)):
            check_foxglove(schema.name, message.log_time, decoded)
            fox_counts[channel.topic] = fox_counts.get(channel.topic, 0) + 1
        for topic in fox:
            n = fox_counts.get(topic, 0)
            assert n == fox_want[topic]["count"], (topic, n, fox_want[topic]["count"])
            print(f"{topic}: {n} messages, {fox_want[topic]['schema_name']}, decoded")
    chunks = summary.chunk_indexes
    assert chunks and all(ci.compression == "zstd" for ci in chunks), [ci.compression for ci in chunks]
    print("ok")


if __name__ == "__main__":
    main()
