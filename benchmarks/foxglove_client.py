"""A Foxglove WebSocket client for the benchmarks: subscribes to every advertised channel and
counts the message frames per topic until it has heard nothing for --idle seconds (or --seconds
have passed), then prints the counts as JSON.

    python benchmarks/foxglove_client.py --port 8765 [--seconds 120] [--idle 5]
"""
from __future__ import annotations

import argparse
import json
import struct
import time
from collections import Counter

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--idle", type=float, default=5.0)
    args = ap.parse_args()
    counts, topics = Counter(), {}
    end = time.monotonic() + args.seconds
    with connect(f"ws://127.0.0.1:{args.port}", subprotocols=["foxglove.websocket.v1"],
                 open_timeout=10, max_size=None) as ws:
        while time.monotonic() < end:
            try:
                msg = ws.recv(timeout=args.idle)
            except (TimeoutError, ConnectionClosed):
                break
            if isinstance(msg, str):
                doc = json.loads(msg)
                if doc.get("op") == "advertise":
                    topics = {c["id"]: c["topic"] for c in doc["channels"]}
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": cid, "channelId": cid} for cid in topics]}))
            else:
                _, sid, _ = struct.unpack_from("<BIQ", msg)
                counts[topics.get(sid, sid)] += 1
    print(json.dumps(dict(counts)), flush=True)


if __name__ == "__main__":
    main()
