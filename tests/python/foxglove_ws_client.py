#!/usr/bin/env python3
"""A Foxglove WebSocket client for radarflow's live view tests.

Connects to URL (protocol foxglove.sdk.v1, formerly foxglove.websocket.v1), subscribes to every
advertised channel, and counts the messages each channel delivers for
SECONDS (or until every channel in --want has at least --min messages).
With --slow S it sleeps S seconds after each message, as a slow viewer does.
Prints one JSON object: {"schemas": {topic: schemaName}, "counts": {topic: n},
"first_bytes": {topic: payload length of the first message}}.

Written against the published protocol (github.com/foxglove/ws-protocol),
not against radarflow: it is the independent side of the test.
"""

import argparse
import asyncio
import json
import struct
import sys
import time

import websockets


async def run(args):
    schemas, counts, first, subs = {}, {}, {}, {}
    want = [t for t in (args.want or "").split(",") if t]
    deadline = time.monotonic() + args.seconds
    async with websockets.connect(
        args.url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None
    ) as ws:
        next_id = 1
        while time.monotonic() < deadline:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except asyncio.TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:
                break  # the run ended
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        schemas[ch["topic"]] = ch["schemaName"]
                        subs[next_id] = ch["topic"]
                        new.append({"id": next_id, "channelId": ch["id"]})
                        next_id += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if raw[0] != 0x01:
                continue
            sub, _log_time = struct.unpack_from("<IQ", raw, 1)
            topic = subs.get(sub, "?")
            counts[topic] = counts.get(topic, 0) + 1
            first.setdefault(topic, len(raw) - 13)
            if args.slow:
                await asyncio.sleep(args.slow)
            if want and all(counts.get(t, 0) >= args.min for t in want):
                break
    print(json.dumps({"schemas": schemas, "counts": counts, "first_bytes": first}))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--want", default="")
    p.add_argument("--min", type=int, default=3)
    p.add_argument("--slow", type=float, default=0.0)
    args = p.parse_args()
    try:
        asyncio.run(run(args))
    except OSError as e:
        print(f"cannot connect to {args.url}: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
