"""A protocol emulator's background service: `_run` on a daemon thread until stopped."""
from __future__ import annotations

import threading


class ServiceThread:
    """`start()` runs `_run` on a daemon thread named `name` (again after `stop()`); `_run` must
    return soon after `_stop_event` is set; `stop()` joins it and then calls `_close`. Usable as a
    context manager."""

    name = "service"

    def __init__(self):
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None

    def _run(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        """Release the transport after the thread ended."""

    def start(self):
        if self._thread is not None:
            return self
        self._stop_event.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
