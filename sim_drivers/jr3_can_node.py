"""An emulated JR3 CAN node (the protocol of drivers.jr3_can_protocol) on any python-can bus.

It answers get-state, get-full-scales, start-async, stop, zero, set-filter and reset, and streams
forces and moments frames at the requested period. Synchronous mode is not emulated.
"""
from __future__ import annotations

import can
import numpy as np

from drivers import jr3_can_protocol as proto
from sim_drivers.emulator_faults import FaultPlan
from sim_drivers.stream_emulator import StreamEmulator

UNKNOWN_OP = 0x780  # an identifier the protocol does not define, used for corrupted frames


class Jr3CanNode(StreamEmulator):
    """Streams `source` (callable of t, or (N, 6) array) as JR3 node `node_id`.

    full_scales: Fx Fy Fz [N] (integers) and Mx My Mz [N m] (multiples of 0.1). Pass an open
    `bus`, or interface/channel (and more can.Bus keywords) to open one, closed on stop().
    counter_start lets tests reach the 16-bit counter wrap quickly.
    """

    def __init__(self, source, *, bus: can.BusABC | None = None, interface: str = "virtual",
                 channel="jr3", node_id: int = 1, full_scales=(400, 400, 800, 20, 20, 20),
                 faults: FaultPlan | None = None, counter_start: int = 0, log_times: bool = False,
                 **bus_options):
        self.node_id = proto.check_node_id(node_id)
        fs = np.asarray(full_scales, float)
        if fs.shape != (6,):
            raise ValueError(f"Jr3CanNode: full_scales must have 6 values, got {full_scales!r}")
        force_fs = np.rint(fs[:3])
        moment_fs = np.rint(fs[3:] * proto.MOMENT_UNITS_PER_NM)
        units = np.concatenate([force_fs, moment_fs])
        if (np.any(np.abs(fs[:3] - force_fs) > 1e-9) or np.any(np.abs(fs[3:] * 10 - moment_fs) > 1e-6)
                or np.any(units < 1) or np.any(units > 0xFFFF)):
            raise ValueError(f"Jr3CanNode: full_scales {full_scales!r} must be whole newtons and multiples "
                             "of 0.1 N m, each 1..65535 protocol units")
        self.force_fs = force_fs.astype(int)
        self.moment_fs = moment_fs.astype(int)  # in 0.1 N m
        self._raw_per_unit = np.concatenate([proto.RAW_FULL_SCALE / force_fs,
                                             proto.RAW_FULL_SCALE * proto.MOMENT_UNITS_PER_NM / moment_fs])
        self.counter_start = int(counter_start)
        self.cutoff_hz = 0.0
        super().__init__(source, 0.001, faults, log_times, f"jr3 can node {self.node_id}")
        self._own_bus = bus is None
        self.bus = bus if bus is not None else can.Bus(interface=interface, channel=channel, **bus_options)

    def raw(self, wrench: np.ndarray) -> np.ndarray:
        """The int16 values the node sends for `wrench` (rounded, saturating)."""
        return np.clip(np.rint(np.asarray(wrench, float) * self._raw_per_unit), -32768, 32767).astype(int)

    def _frame(self, op: int, data: bytes) -> can.Message:
        return can.Message(arbitration_id=op | self.node_id, is_extended_id=False, data=data)

    def _ack(self, extra: bytes = b"") -> None:
        if self.not_ready:
            extra = b""
        self.bus.send(self._frame(proto.ACK, bytes([proto.STATE_NOT_INITIALISED if self.not_ready
                                                    else proto.STATE_READY]) + extra))

    def _encode(self, k: int, wrench: np.ndarray, corrupt: bool) -> list:
        raw = self.raw(wrench)
        counter = self.counter_start + k
        forces = proto.encode_data(raw[:3], counter)
        moments = self._frame(proto.MOMENTS, proto.encode_data(raw[3:], counter))
        if not corrupt:
            return [self._frame(proto.FORCES, forces), moments]
        if k % 2:  # alternate the two kinds of malformed frame
            return [self._frame(UNKNOWN_OP, forces), moments]
        return [self._frame(proto.FORCES, forces[:7]), moments]

    def _transmit(self, packets: list) -> None:
        for msg in packets:
            self.bus.send(msg)

    def _poll(self, timeout: float) -> None:
        msg = self.bus.recv(timeout=timeout)
        if msg is None or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return
        op, node = proto.split_id(msg.arbitration_id)
        if node != self.node_id or op not in proto.HOST_OPS or self._is_silent():
            return
        data = bytes(msg.data)
        if op == proto.GET_STATE:
            self._ack()
        elif op == proto.GET_FS_FORCES:
            self._ack(proto.encode_full_scales_ack(0, self.force_fs)[1:])
        elif op == proto.GET_FS_MOMENTS:
            self._ack(proto.encode_full_scales_ack(0, self.moment_fs)[1:])
        elif op == proto.START_ASYNC and len(data) == 6:
            self.cutoff_hz, period_us = proto.decode_start_async(data)
            if not self.not_ready:
                self.period = period_us * 1e-6
                self._begin_stream()
            self._ack()
        elif op == proto.STOP:
            self._end_stream()
            self._ack()
        elif op == proto.ZERO_OFFSETS:
            if not self.not_ready:
                self._zero()
            self._ack()
        elif op == proto.SET_FILTER and len(data) == 2:
            self.cutoff_hz = int.from_bytes(data, "little") / 100.0
            self._ack()
        elif op == proto.RESET:
            self._end_stream()
            self.offset = np.zeros(6)
            self.bus.send(self._frame(proto.BOOTUP, b""))

    def _close(self) -> None:
        if self._own_bus:
            self.bus.shutdown()
            self._own_bus = False
