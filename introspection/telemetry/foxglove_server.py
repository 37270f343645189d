"""A live server of the channels over the Foxglove WebSocket protocol (JSON control messages,
binary message frames), on the `websockets` library in a thread of its own.

The protocol is the one Foxglove, Lichtblick and PlotJuggler speak: the subprotocol is named
`foxglove.websocket.v1` (the Foxglove SDK's servers call the same protocol `foxglove.sdk.v1`;
both are accepted). On connecting a client gets `serverInfo` and `advertise` (every channel, JSON
encoding, JSON Schema); it sends `subscribe` / `unsubscribe`; each message then comes as a binary
frame: opcode 0x01, subscription id (uint32 LE), log time in ns (uint64 LE), the JSON payload.
A new subscription gets the channel's latest message at once (a viewer that connects mid-run
sees the running skill). A client message the server cannot use (not JSON, an unknown op or
channel) is answered with a `status` warning saying why; the client stays connected. A client
that cannot keep up loses messages (its queue is bounded), never the publisher's time.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import json
import struct
import threading

from .channels import CHANNELS, schema_bytes

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
MESSAGE_DATA = 0x01
CLIENT_QUEUE = 20_000   # frames a client may lag behind (20 s of wrench at 1 kHz)
WARNING = 1             # the protocol's status levels: 0 info, 1 warning, 2 error


def _whole(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and 0 <= x < 2 ** 32


class _Client:
    def __init__(self, ws):
        self.ws = ws
        self.subscriptions: dict[int, int] = {}   # channel id -> subscription id
        self.queue: asyncio.Queue = asyncio.Queue(CLIENT_QUEUE)
        self.dropped = 0


class FoxgloveServer:
    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "introspection"):
        self.name = name
        self._channel_ids = {topic: i + 1 for i, topic in enumerate(CHANNELS)}
        self._advertise = json.dumps({"op": "advertise", "channels": [
            {"id": cid, "topic": topic, "encoding": "json", "schemaName": CHANNELS[topic][0],
             "schema": schema_bytes(topic).decode(), "schemaEncoding": "jsonschema"}
            for topic, cid in self._channel_ids.items()]})
        self._clients: set[_Client] = set()
        self._latest: dict[int, tuple[int, bytes]] = {}   # channel id -> (log time, payload)
        self._loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._stop: asyncio.Future | None = None
        self._thread = threading.Thread(target=self._run, args=(host, port), daemon=True,
                                        name="foxglove-server")
        self._thread.start()
        self._started.wait(10)
        if self._error is not None:
            raise self._error
        if not self._started.is_set():
            raise RuntimeError(f"the live server on {host}:{port} did not start")

    # --- the server's thread ---------------------------------------------------------------
    def _run(self, host, port):
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve(host, port))
        except BaseException as exc:   # reported to the constructor while it waits
            self._error = exc
            self._started.set()

    async def _serve(self, host, port):
        from websockets.asyncio.server import serve
        self._stop = self._loop.create_future()
        async with serve(self._handle, host, port, subprotocols=list(SUBPROTOCOLS),
                         compression=None) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._started.set()
            await self._stop

    async def _handle(self, ws):
        client = _Client(ws)
        await ws.send(json.dumps({"op": "serverInfo", "name": self.name, "capabilities": [],
                                  "supportedEncodings": [], "metadata": {}, "sessionId": self.name}))
        await ws.send(self._advertise)
        self._clients.add(client)
        sender = asyncio.create_task(self._send_frames(client))
        try:
            async for text in ws:
                self._on_client_message(client, text)
        except Exception:   # a client that goes away mid-message: drop it
            pass
        finally:
            self._clients.discard(client)
            sender.cancel()

    def _on_client_message(self, client: _Client, text) -> None:
        """Apply a client's message; one the server cannot use is answered with a status message
        saying why, and the client stays connected (one bad message must not end its view)."""
        problem = self._apply(client, text)
        if problem is not None:
            self._status(client, WARNING, problem)

    def _apply(self, client: _Client, text) -> str | None:
        if not isinstance(text, str):
            return "binary client messages are not supported (no client publishing)"
        try:
            msg = json.loads(text)
        except json.JSONDecodeError:
            return f"not JSON: {text[:80]!r}"
        if not isinstance(msg, dict):
            return f"not a JSON object: {text[:80]!r}"
        op = msg.get("op")
        if op == "subscribe":
            subscriptions = msg.get("subscriptions")
            if not isinstance(subscriptions, list):
                return "subscribe: subscriptions must be a list of {id, channelId}"
            unusable = []
            for s in subscriptions:
                sid, cid = (s.get("id"), s.get("channelId")) if isinstance(s, dict) else (None, None)
                if not (_whole(sid) and cid in self._channel_ids.values()):
                    unusable.append(s)
                    continue
                client.subscriptions[cid] = sid
                if cid in self._latest:
                    self._put(client, sid, *self._latest[cid])
            if unusable:
                return (f"subscribe: no channel of these ids, or no whole-number id: {unusable!r:.200} "
                        f"(channels {sorted(self._channel_ids.values())})")
        elif op == "unsubscribe":
            gone = msg.get("subscriptionIds")
            if not isinstance(gone, list):
                return "unsubscribe: subscriptionIds must be a list"
            gone = {g for g in gone if _whole(g)}
            client.subscriptions = {c: s for c, s in client.subscriptions.items() if s not in gone}
        else:
            return f"unsupported op {op!r} (this server takes subscribe and unsubscribe)"
        return None

    def _status(self, client: _Client, level: int, message: str) -> None:
        try:
            client.queue.put_nowait(json.dumps({"op": "status", "level": level, "message": message}))
        except asyncio.QueueFull:
            client.dropped += 1

    async def _send_frames(self, client: _Client):
        while True:
            frame = await client.queue.get()
            await client.ws.send(frame)

    def _put(self, client: _Client, sid: int, log_time_ns: int, data: bytes) -> None:
        try:
            client.queue.put_nowait(struct.pack("<BIQ", MESSAGE_DATA, sid, log_time_ns) + data)
        except asyncio.QueueFull:
            client.dropped += 1

    def _enqueue(self, batch) -> None:
        ids = self._channel_ids
        for topic, log_time_ns, data in batch:
            self._latest[ids[topic]] = (log_time_ns, data)
        for client in list(self._clients):
            subs = client.subscriptions
            for topic, log_time_ns, data in batch:
                sid = subs.get(ids[topic])
                if sid is not None:
                    self._put(client, sid, log_time_ns, data)

    # --- any thread ------------------------------------------------------------------------
    def status(self) -> dict:
        """Connected clients, their subscriptions and the messages they lost (counted in the
        server's thread, which owns them)."""
        done = concurrent.futures.Future()

        def count():
            clients = list(self._clients)
            done.set_result({"clients": len(clients),
                             "subscriptions": sum(len(c.subscriptions) for c in clients),
                             "dropped": sum(c.dropped for c in clients)})

        self._loop.call_soon_threadsafe(count)
        return done.result(10)

    def publish(self, batch) -> None:
        """Send [(topic, log time ns, JSON bytes)] to the clients subscribed to those topics."""
        if batch:
            self._loop.call_soon_threadsafe(self._enqueue, batch)

    def close(self, drain_s: float = 2.0) -> None:
        """Stop serving, after giving the clients up to `drain_s` to take their queued messages."""
        if self._stop is not None and self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(self._drain_and_stop(drain_s), self._loop)
        self._thread.join(drain_s + 5)

    async def _drain_and_stop(self, drain_s: float) -> None:
        end = self._loop.time() + drain_s
        while any(not c.queue.empty() for c in self._clients) and self._loop.time() < end:
            await asyncio.sleep(0.02)
        self._stop.set_result(None)
