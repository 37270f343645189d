"""An emulated RDT (Net F/T style) UDP streaming server on loopback.

Answers start-real-time-streaming (streaming to the requester's address, `sample count` records
or endlessly), stop and set-software-bias, from a wrench source at a fixed period.
"""
from __future__ import annotations

import ipaddress
import select
import socket

import numpy as np

from drivers import rdt_protocol as rdt
from sim_drivers.emulator_faults import FaultPlan
from sim_drivers.stream_emulator import StreamEmulator

NOT_READY_STATUS = 0x8000_0000  # the summary error bit of Net F/T status words


class RdtServer(StreamEmulator):
    """Serves on `host` (a loopback address) and `port` (0: an ephemeral one, see `address`).

    rdt_start is the first rdt_sequence (tests use it to reach the 32-bit wrap quickly).
    """

    def __init__(self, source, *, host: str = "127.0.0.1", port: int = 0, period: float = 0.001,
                 counts_per_force: float = 1e6, counts_per_torque: float = 1e6,
                 faults: FaultPlan | None = None, rdt_start: int = 1, log_times: bool = False):
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ValueError(f"RdtServer: host must be a loopback IPv4 address, got {host!r}")
        for name, value in (("counts_per_force", counts_per_force), ("counts_per_torque", counts_per_torque)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"RdtServer: {name} must be a positive number, got {value!r}")
        super().__init__(source, period, faults, log_times, "rdt server")
        self._counts_per_unit = np.array([float(counts_per_force)] * 3 + [float(counts_per_torque)] * 3)
        self.rdt_start = int(rdt_start)
        self.client: tuple[str, int] | None = None
        self.bad_requests = 0
        self.start_requests = 0
        self._remaining: int | None = None
        self._ignore_starts = self.faults.ignore_starts
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def counts(self, wrench: np.ndarray) -> np.ndarray:
        """The int32 counts a record carries for `wrench` (rounded, saturating)."""
        return np.clip(np.rint(np.asarray(wrench, float) * self._counts_per_unit),
                       -rdt.INT32_MAX - 1, rdt.INT32_MAX).astype(np.int64)

    def _encode(self, k: int, wrench: np.ndarray, corrupt: bool) -> list:
        status = NOT_READY_STATUS if self.not_ready else 0
        record = rdt.encode_record(self.rdt_start + k, k, status, self.counts(wrench))
        if corrupt:  # alternate short and long packets
            record = record[:-1] if k % 2 == 0 else record + b"\0"
        return [record]

    def _transmit(self, packets: list) -> None:
        for packet in packets:
            self._sock.sendto(packet, self.client)

    def _emit(self) -> None:
        super()._emit()
        if self._remaining is not None:
            self._remaining -= 1
            if self._remaining <= 0:
                self._end_stream()

    def _poll(self, timeout: float) -> None:
        readable, _, _ = select.select([self._sock], [], [], timeout)
        if not readable:
            return
        data, sender = self._sock.recvfrom(2048)
        if self._is_silent():
            return
        try:
            command, count = rdt.decode_request(data)
        except ValueError:
            self.bad_requests += 1
            return
        if command == rdt.CMD_START_REALTIME:
            self.start_requests += 1
            if self._ignore_starts > 0:
                self._ignore_starts -= 1
                return
            self.client = sender
            self._remaining = count or None
            self._begin_stream()
        elif command == rdt.CMD_STOP:
            self._end_stream()
        elif command == rdt.CMD_SET_SOFTWARE_BIAS:
            self._zero()
        else:
            self.bad_requests += 1

    def _close(self) -> None:
        self._sock.close()
