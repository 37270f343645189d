"""The part the protocol emulators share: a thread that streams samples at a fixed period from a
wrench source, applies a FaultPlan, and between samples serves the host's requests."""
from __future__ import annotations

import abc
import time

import numpy as np

from sim_drivers.emulator_faults import FaultPlan
from sim_drivers.service_thread import ServiceThread
from sim_drivers.wrench_source import as_wrench_source


class StreamEmulator(ServiceThread, abc.ABC):
    """Sample k has source time k * period. A late thread catches up by sending back to back, so
    every sample index is accounted for (sent, or withheld by a fault).

    `send_times` (with log_times=True) maps sample index -> time.monotonic() just after sending.
    """

    def __init__(self, source, period: float, faults: FaultPlan | None, log_times: bool, name: str):
        if not (isinstance(period, (int, float)) and 1e-5 <= period <= 10):
            raise ValueError(f"{name}: period must be within 10 us .. 10 s, got {period!r}")
        self.name = name
        self.period = float(period)
        self.faults = faults if faults is not None else FaultPlan()
        self._wrench_of = as_wrench_source(source)
        self.offset = np.zeros(6)
        self.silent = False
        self.not_ready = self.faults.not_ready
        self.streaming = False
        self.index = 0        # next sample index
        self.sent = 0         # samples put on the wire (corrupted ones included)
        self.send_times: dict[int, float] | None = {} if log_times else None
        self._held = None
        self._next_due = 0.0
        ServiceThread.__init__(self)
        self.error: BaseException | None = None

    # subclass hooks --------------------------------------------------------------------------

    @abc.abstractmethod
    def _poll(self, timeout: float) -> None:
        """Wait up to `timeout` s for one request from the host and serve it."""

    @abc.abstractmethod
    def _encode(self, k: int, wrench: np.ndarray, corrupt: bool) -> list:
        """The packets or frames of sample k (one of them malformed if `corrupt`)."""

    @abc.abstractmethod
    def _transmit(self, packets: list) -> None: ...


    def set_silent(self, flag: bool) -> None:
        """Fall silent (send nothing, answer nothing) or resume; sample indices keep advancing."""
        self.silent = bool(flag)

    def set_not_ready(self, flag: bool) -> None:
        self.not_ready = bool(flag)

    def wrench(self, k: int) -> np.ndarray:
        """The wrench sample k carries (source minus the current tare offset)."""
        return self._wrench_of(k, k * self.period) - self.offset

    # for subclasses --------------------------------------------------------------------------

    def _is_silent(self) -> bool:
        return self.silent or (self.faults.silent_from is not None and self.index >= self.faults.silent_from)

    def _begin_stream(self) -> None:
        if not self.streaming:
            self.streaming = True
            self._next_due = time.monotonic()

    def _end_stream(self) -> None:
        self.streaming = False
        self._held = None

    def _zero(self) -> None:
        """Tare: the load of the latest sample now reads as zero."""
        k = max(self.index - 1, 0)
        self.offset = self._wrench_of(k, k * self.period).copy()

    # thread ----------------------------------------------------------------------------------

    def _emit(self) -> None:
        k = self.index
        silent = self._is_silent()
        self.index += 1
        held, self._held = self._held, None
        if not silent and k not in self.faults.drop:
            packets = self._encode(k, self.wrench(k), k in self.faults.corrupt)
            if k in self.faults.reorder:
                self._held = (k, packets)
            else:
                self._send(k, packets)
        if held is not None and not silent:
            self._send(*held)

    def _send(self, k: int, packets: list) -> None:
        self._transmit(packets)
        self.sent += 1
        if self.send_times is not None:
            self.send_times[k] = time.monotonic()

    def _run(self) -> None:
        try:
            while not self._stop_event.is_set():
                now = time.monotonic()
                if self.streaming and now >= self._next_due:
                    self._emit()
                    self._next_due += self.period
                    continue
                wait = self._next_due - now if self.streaming else 0.05
                self._poll(min(max(wait, 0.0), 0.05))
        except BaseException as exc:  # kept for the test or user who owns the emulator
            self.error = exc
