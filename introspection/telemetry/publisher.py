"""The control loop's side: `Telemetry` starts the worker process (with the live server when a
port is given) and takes each tick's numbers into the shared ring; skill starts, events and the
trial's end go by a pipe (rare, off the per-tick path).

    tel = Telemetry(live_port=8765)              # or Telemetry() for MCAP recordings only
    tel.start_trial("run/trial.mcap")            # or None: live only
    tel.skill(0.0, "approach")
    tel.tick(t, wrench, pose)                    # every tick, or on a tick with a fresh verdict:
    tel.tick_verdict(t, wrench, pose, tel.code(skill), tel.code(identified), confidence, loglik,
                     threshold, 1.0 if anomaly else 0.0, tel.code(kind), score,
                     1.0 if overtime else 0.0, limit)
    info = tel.end_trial(t, outcome="success")   # waits until the MCAP file is complete
    tel.close()
"""
from __future__ import annotations

import importlib.util
import math
import os
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from . import ring
from .ring_kernels import write_tick, write_verdict_tick

EXTRA = "ros"
START_TIMEOUT_S = 60.0   # the worker imports numpy and the libraries: seconds on a busy machine
END_TIMEOUT_S = 60.0


class TelemetryError(RuntimeError):
    """The telemetry worker could not start or stopped answering; the message says why."""


def require(*modules: str) -> None:
    """Raise ImportError naming the extra when one of `modules` is not installed."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise ImportError(f"{', '.join(missing)} not installed: pip install 'introspection[{EXTRA}]'")


class Telemetry:
    def __init__(self, live_port: int | None = None, live_host: str = "127.0.0.1",
                 capacity: int = ring.CAPACITY):
        require("mcap", *(("websockets",) if live_port is not None else ()))
        if live_port is not None and not (isinstance(live_port, int) and 0 <= live_port <= 65535):
            raise ValueError(f"live port must be 0..65535, got {live_port!r}")
        self._shm = ring.create(capacity)
        self._conn = self._proc = None
        try:
            self._start(live_port, live_host, capacity)
        except BaseException:   # a failed start or a Ctrl-C meanwhile: no worker, no block left behind
            if self._proc is not None and self._proc.poll() is None:
                self._proc.kill()
            self._release()     # before the wait, which a second Ctrl-C may interrupt
            if self._proc is not None:
                self._proc.wait()
            raise

    def _start(self, live_port, live_host: str, capacity: int) -> None:
        self._rows, self._count = ring.views(self._shm, capacity)
        self._count[0] = 0
        self._cap = capacity
        self._n = 0
        self._codes: dict[str, float] = {}
        # a process of its own, started afresh (not forked, not re-running the caller's script)
        ours, theirs = socket.socketpair()
        self._conn = Connection(ours.detach())
        port = "-" if live_port is None else str(live_port)
        # the worker imports this package from where the caller found it
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        # its own session: a Ctrl-C at the terminal reaches the control process only, which ends
        # the trial (its MCAP file closed) and then the worker
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "introspection.telemetry.worker", self._shm.name, str(capacity),
             str(theirs.fileno()), live_host, port], pass_fds=[theirs.fileno()], stdin=subprocess.DEVNULL,
            env=env, start_new_session=True)
        theirs.close()
        reply = self._reply(START_TIMEOUT_S, "start")
        if reply[0] == "error":
            self._reap()
            where = f"live server on {live_host}:{live_port}" if live_port is not None else "telemetry"
            raise TelemetryError(f"{where}: {reply[1]}")
        self.port = reply[1]
        self.in_trial = False
        self._compile()

    def _compile(self) -> None:
        """Load (or compile) the ring writes for the usual argument types now, not in a tick
        (into scratch arrays of the ring's types: the worker must not see these rows)."""
        rows, count = np.zeros((1, ring.WIDTH)), np.zeros(1, dtype=np.int64)
        scratch = np.zeros(6)
        frozen = np.zeros(6)
        frozen.flags.writeable = False      # a sensor sample's wrench is read-only
        for w in (scratch, frozen):
            write_tick(rows, count, 0, 0.0, w, scratch)
            write_verdict_tick(rows, count, 0, 0.0, w, scratch, *([0.0] * 10))

    def _reap(self) -> None:
        """Wait for a worker that is ending on its own; a busy machine may take seconds to let it."""
        try:
            self._proc.wait(30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    def _reply(self, timeout: float, what: str):
        if not self._conn.poll(timeout):
            self._proc.kill()
            self._proc.wait()
            self._release()
            raise TelemetryError(f"the telemetry worker did not answer ({what}) within {timeout:g} s")
        try:
            return self._conn.recv()
        except EOFError:
            self._reap()
            self._release()
            raise TelemetryError(f"the telemetry worker ended ({what}), exit status "
                                 f"{self._proc.returncode}") from None

    def _send(self, op: str, *args) -> None:
        self._conn.send((op, self._n, *args))

    def code(self, name: str | None) -> float:
        """The ring code of `name` (announced to the worker the first time)."""
        c = self._codes.get(name)
        if c is None:
            if name is None:
                return ring.NONE
            c = self._codes[name] = float(len(self._codes))
            self._send("names", {c: name})
        return c

    # --- per trial -------------------------------------------------------------------------
    def start_trial(self, mcap_path=None) -> None:
        self._send("start", None if mcap_path is None else str(mcap_path))
        self.in_trial = True

    def skill(self, t: float, name: str, attempt: int = 1) -> None:
        self._send("skill", float(t), name, int(attempt))

    def event(self, t: float, **fields) -> None:
        self._send("event", float(t), fields)

    def tick(self, t: float, wrench, pose) -> None:
        """One tick's row (wrench and pose: float arrays of 6)."""
        write_tick(self._rows, self._count, self._n, t, wrench, pose)
        self._n += 1

    def tick_verdict(self, t: float, wrench, pose, skill: float, identified: float,
                     confidence: float, loglik: float, threshold: float, anomaly: float,
                     kind: float, score: float = math.nan, overtime: float = 0.0,
                     limit: float = math.nan) -> None:
        """A tick with a fresh verdict: names as `code(name)`, the rest as floats (score: the
        frame score compared with the threshold, limit: that threshold, NaN from an introspector
        without them)."""
        write_verdict_tick(self._rows, self._count, self._n, t, wrench, pose, skill, identified,
                           confidence, loglik, threshold, anomaly, kind, score, overtime, limit)
        self._n += 1

    def verdict(self, t: float, skill: str, identified: str | None, confidence: float, loglik: float,
                threshold: float, anomaly: bool, kind: str | None, score: float, overtime: bool,
                limit: float) -> None:
        """A verdict that no tick carries (a skill's last, finished as the next one starts), by the
        pipe: rare, off the per-tick path."""
        self._send("verdict", float(t), (skill, identified, confidence, loglik, threshold, anomaly, kind,
                                         score, overtime, limit))

    def end_trial(self, t: float, **fields) -> dict:
        """Publish the trial's end event, close its MCAP file; returns {"mcap", "messages", "lost"}."""
        self._send("end", float(t), {"event": "trial_end", **fields})
        self.in_trial = False
        reply = self._reply(END_TIMEOUT_S, "end of trial")
        return reply[1]

    def live_status(self) -> dict:
        """{"clients", "subscriptions", "dropped"} of the live server ({} without one)."""
        self._send("status")
        return self._reply(END_TIMEOUT_S, "status")[1]

    def close(self) -> None:
        try:
            if self._proc.poll() is None:
                try:
                    self._send("stop")
                    self._proc.wait(10)
                except (OSError, subprocess.TimeoutExpired):
                    self._proc.kill()
                    self._proc.wait(5)
        finally:   # a Ctrl-C in the wait leaves no block behind (the worker ends on the closed pipe)
            self._release()

    def _release(self) -> None:
        if self._conn is not None:
            self._conn.close()
        if self._shm is not None:
            self._rows = self._count = None   # no view may hold the block as it closes
            self._shm.close()
            self._shm.unlink()
            self._shm = None

    def __enter__(self) -> "Telemetry":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
