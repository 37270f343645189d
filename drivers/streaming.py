"""Machinery shared by the streaming drivers: a reader thread fills a small queue that read() drains.

The queue is bounded: if the consumer stops reading, the oldest samples are discarded and counted
as `overflow`, so memory stays flat and a late reader resumes at recent data. What the reader threw
away since the last sample (`_discard`) is named in a timeout's message: a stream that goes on
arriving but yields no sample (error frames, a wrong frame layout, a sender that restarted its
sequence) is told apart from a silent one.
"""
from __future__ import annotations

import abc
import queue
import threading

from drivers.interfaces import DriverError, ForceTorqueSensor, SensorTimeout, WrenchSample


def put_dropping_oldest(q: queue.Queue, item) -> int:
    """Put `item` in the bounded queue `q`, dropping its oldest items to make room; how many."""
    dropped = 0
    while True:
        try:
            q.put_nowait(item)
            return dropped
        except queue.Full:
            try:
                q.get_nowait()
                dropped += 1
            except queue.Empty:
                pass


CHECK_SENSOR = "check the sensor's cable and power, then bench-check it with `introspect sensor`"


class _ReaderFailed:
    """Queue item that carries the exception that ended the reader thread."""

    def __init__(self, error: BaseException):
        self.error = error


class StreamingSensor(ForceTorqueSensor):
    """A sensor whose subclass decodes frames in `_read_once()`, called in a loop by a thread."""

    def __init__(self, description: str, queue_size: int = 256):
        if not isinstance(queue_size, int) or queue_size < 1:
            raise ValueError(f"{description}: queue_size must be a positive integer, got {queue_size!r}")
        self.description = description
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None
        self.overflow = 0
        self._since_sample: dict[str, int] = {}

    # subclass hooks ------------------------------------------------------------------------

    @abc.abstractmethod
    def _read_once(self) -> None:
        """Wait briefly (well under a second) for one frame or packet and handle it."""

    # reader thread -------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def reader_thread(self) -> threading.Thread | None:
        return self._thread

    def _start_reader(self) -> None:
        self._stop_event.clear()
        self._since_sample = {}
        self._drop_queued(keep_failure=False)  # what a previous run left is stale, its end too
        self._thread = threading.Thread(target=self._reader_main, name=f"reader {self.description}",
                                        daemon=True)
        self._thread.start()

    def _stop_reader(self) -> None:
        self._stop_event.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None

    def _reader_main(self) -> None:
        try:
            while not self._stop_event.is_set():
                self._read_once()
        except BaseException as exc:  # handed to the consumer, who sees it on the next read()
            self._put(_ReaderFailed(exc))

    def _put(self, item) -> None:
        self.overflow += put_dropping_oldest(self._queue, item)

    def _drop_queued(self, keep_failure: bool = True) -> None:
        """Drop the samples queued so far: a caller that (re)starts or tares the stream wants the
        samples from then on, not a backlog from before (up to queue_size of them). A reader's
        failure stays queued unless `keep_failure` is False."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if keep_failure and isinstance(item, _ReaderFailed):
                self._put(item)
                return

    def _deliver(self, sample: WrenchSample) -> None:
        if self._since_sample:
            self._since_sample = {}
        self._put(sample)

    def _discard(self, what: str) -> None:
        """Note one frame or packet thrown away instead of becoming a sample (`what`: plural)."""
        self._since_sample[what] = self._since_sample.get(what, 0) + 1

    # consumer side -------------------------------------------------------------------------

    def read(self, timeout: float = 0.1) -> WrenchSample:
        if self._thread is None:
            raise DriverError(f"{self.description}: read() before start()")
        try:
            item = self._queue.get(timeout=timeout)
        except queue.Empty:
            since = dict(self._since_sample)  # one copy: the reader thread may be adding to it
            came = ", ".join(f"{n} {what}" for what, n in since.items())
            raise SensorTimeout(f"{self.description}: no sample within {timeout:g} s"
                                + (f" (since the last sample it discarded {came})" if came else "")
                                + f"; {CHECK_SENSOR}") from None
        if isinstance(item, _ReaderFailed):
            self._put(item)  # every later read fails the same way
            raise DriverError(f"{self.description}: reading stopped: {item.error}") from item.error
        return item
