"""The worker process: reads the tick ring and the command pipe, encodes the channels' messages,
writes them to the trial's MCAP file and hands them to the live server.

Commands (tuples, the second item the number of ring rows written when it was sent, so that the
worker handles rows and commands in the order the control loop produced them):
("names", n, {code: name}), ("start", n, mcap_path or None), ("skill", n, t, name, attempt),
("event", n, t, fields), ("verdict", n, t, (skill, identified, confidence, loglik, threshold,
anomaly, kind, score, overtime, limit)), ("end", n, t, fields) -> replies ("closed", info), ("status", n) ->
replies ("status", the live server's clients and subscriptions), ("stop", n).
"""
from __future__ import annotations

import errno
import json
import os
import socket
import sys
import time
from multiprocessing.connection import Connection

from introspection.telemetry import ring
from introspection.telemetry.channels import encode, plain, tick_messages, verdict_message

POLL_S = 0.01
LIVE_TICK_HZ = 200.0   # wrench and pose to the live view at most this often (the MCAP gets every tick)
NICE = 10              # the worker yields the CPU to the control loop


class _Worker:
    def __init__(self, rows, count, conn, server):
        self.reader = ring.RingReader(rows, count)
        self.conn, self.server = conn, server
        self.quoted: dict[float, str] = {}   # ring code -> the name as JSON text
        self.mcap = None
        self.base_ns = 0          # log time of the trial's t = 0
        self.last_ns = 0
        self.batch: list = []
        self.live_next = -float("inf")   # trial time of the next tick sent live

    def emit(self, topic: str, t: float, data: bytes, live: bool = True) -> None:
        ns = self.base_ns + int(round(t * 1e9))
        self.last_ns = max(self.last_ns, ns)
        if self.mcap is not None:
            self.mcap.write(topic, ns, data)
        if self.server is not None and live:
            self.batch.append((topic, ns, data))

    def rows(self, upto: int) -> None:
        rows = self.reader.take(upto)
        if not len(rows):
            return
        name = self.quoted.get
        wrench, pose = tick_messages(rows[:, ring.T], rows[:, ring.WRENCH], rows[:, ring.POSE])
        for r, w, p in zip(rows, wrench, pose):
            t = float(r[ring.T])
            live = self.server is not None and not t < self.live_next
            if live:
                self.live_next = t + 0.9 / LIVE_TICK_HZ   # 0.9: a tick of exactly that rate is kept
            self.emit("/wrench", t, w, live)
            self.emit("/pose", t, p, live)
            if r[ring.FRESH]:
                self.emit("/introspection", t, verdict_message(
                    t, name(r[ring.SKILL], "null"), name(r[ring.IDENTIFIED], "null"),
                    r[ring.CONFIDENCE], r[ring.LOGLIK], r[ring.THRESHOLD], r[ring.ANOMALY] > 0,
                    name(r[ring.KIND], "null"), r[ring.SCORE], r[ring.OVERTIME] > 0, r[ring.LIMIT]))

    def command(self, cmd) -> bool:
        """Handle one command; False on stop."""
        op = cmd[0]
        self.rows(cmd[1])
        if op == "names":
            self.quoted.update({c: json.dumps(n) for c, n in cmd[2].items()})
        elif op == "start":
            # each trial's clock starts now, after anything already published
            self.base_ns = max(time.time_ns(), self.last_ns + 1_000_000)
            self.live_next = -float("inf")
            if cmd[2] is not None:
                from introspection.telemetry.mcap_sink import McapSink
                self.mcap = McapSink(cmd[2])
        elif op == "skill":
            _, _, t, name, attempt = cmd
            self.emit("/skill", t, encode({"t": t, "name": name, "attempt": attempt}))
        elif op == "event":
            self.emit("/events", cmd[2], encode(plain({"t": cmd[2], **cmd[3]})))
        elif op == "verdict":
            skill, identified, confidence, loglik, threshold, anomaly, kind, score, overtime, limit = cmd[3]
            self.emit("/introspection", cmd[2], verdict_message(
                cmd[2], json.dumps(skill), json.dumps(identified), confidence, loglik, threshold, anomaly,
                json.dumps(kind), score, overtime, limit))
        elif op == "end":
            self.emit("/events", cmd[2], encode(plain({"t": cmd[2], **cmd[3]})))
            self.flush()
            info = {"lost": self.reader.lost, "mcap": None, "messages": 0}
            if self.mcap is not None:
                info["messages"] = self.mcap.messages
                info["mcap"] = str(self.mcap.close())
                self.mcap = None
            self.reader.lost = 0
            self.conn.send(("closed", info))
        elif op == "status":
            self.conn.send(("status", {} if self.server is None else self.server.status()))
        elif op == "stop":
            return False
        return True

    def flush(self) -> None:
        if self.batch:
            self.server.publish(self.batch)
            self.batch = []

    def loop(self) -> None:
        while True:
            available = self.reader.available()
            while self.conn.poll():
                if not self.command(self.conn.recv()):
                    return
            self.rows(available)
            self.flush()
            time.sleep(POLL_S)


def main(shm_name: str, capacity: int, fd: int, host: str, port: int | None) -> None:
    """Serve until told to stop; first replies ("ready", port or None) or ("error", text)."""
    conn = Connection(socket.socket(fileno=fd).detach())
    if hasattr(os, "nice"):
        os.nice(NICE)
    server = None
    try:
        shm = ring.attach(shm_name)
        if port is not None:
            from introspection.telemetry.foxglove_server import FoxgloveServer
            server = FoxgloveServer(host, port)
        conn.send(("ready", None if server is None else server.port))
    except OSError as exc:
        conn.send(("error", f"port {port} is in use, by another program or run: give another port "
                            "(--live 0 takes a free one)" if exc.errno == errno.EADDRINUSE
                   else f"{type(exc).__name__}: {exc}"))
        return
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    worker = _Worker(*ring.views(shm, capacity), conn, server)
    try:
        worker.loop()
    except (EOFError, OSError):   # the control process went away
        pass
    finally:
        if worker.mcap is not None:
            worker.mcap.abandon()
        if server is not None:
            server.close()
        del worker
        shm.close()
        conn.close()


if __name__ == "__main__":   # started by Telemetry: SHM_NAME CAPACITY FD HOST PORT|-
    name, cap, fd, host, port = sys.argv[1:6]
    main(name, int(cap), int(fd), host, None if port == "-" else int(port))
