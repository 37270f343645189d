"""JR3 force-torque sensor over CAN (python-can), as the `jr3-can` driver.

Works on any python-can interface (socketcan, pcan, kvaser, ..., `virtual` for tests). The node
streams one forces frame and one moments frame per sample, both carrying the same frame counter;
the driver pairs them, unwraps the counter into `WrenchSample.seq` and counts gaps.
"""
from __future__ import annotations

import queue
import time

import can
import numpy as np

from drivers import jr3_can_protocol as proto
from drivers.interfaces import DriverError, SensorFault, SensorTimeout, WrenchSample
from drivers.sequence import SequenceTracker
from drivers.streaming import StreamingSensor, put_dropping_oldest

# half-samples waiting for their partner: at most this many, none more than this many counts from
# the newest frame's counter; others are abandoned (counted dropped). A half kept longer would pair
# with the other half of a new sample when the 16-bit counter comes round again.
_MAX_PENDING = 8
# acknowledgements kept for a command to find; the oldest go first, so that the node's answers to
# another host on the bus do not pile up for as long as the stream runs
_MAX_ACKS = 16
# the UDP driver's options, which python-can would take as bus options and ignore without a word:
# a CAN node reports its own full scales, and scales its counts by them
_UDP_OPTIONS = ("counts_per_force", "counts_per_torque", "host", "port")


class Jr3CanSensor(StreamingSensor):
    """A JR3 CAN node streaming asynchronously at `period_us`.

    interface, channel, bitrate and any other keyword go to `can.Bus`; or pass an open `bus`
    (it is then left open on close). cutoff_hz sets the node's low-pass filter (0.01 Hz steps).
    """

    def __init__(self, interface: str | None = None, channel=None, node_id: int = 1,
                 period_us: int = 1000, cutoff_hz: float = 0.0, bitrate: int | None = None,
                 bus: can.BusABC | None = None, ack_timeout: float = 0.5, queue_size: int = 256,
                 **bus_options):
        misplaced = sorted(set(bus_options) & set(_UDP_OPTIONS))
        if misplaced:
            one = len(misplaced) == 1
            raise ValueError(f"jr3-can: {', '.join(misplaced)} {'is a jr3-udp option' if one else 'are jr3-udp options'}; "
                             "a JR3 CAN node reports its own full scales (read at start) and needs none: "
                             f"drop {'it' if one else 'them'}, or choose --driver jr3-udp")
        self.node_id = proto.check_node_id(node_id)
        self._start_payload = proto.encode_start_async(cutoff_hz, period_us)
        self.period_us = int(period_us)
        self.cutoff_hz = float(cutoff_hz)
        if not ack_timeout > 0:
            raise ValueError(f"jr3-can: ack_timeout must be positive, got {ack_timeout!r}")
        self.ack_timeout = float(ack_timeout)
        where = f"{interface}:{channel}" if bus is None else str(getattr(bus, "channel_info", bus))
        super().__init__(f"jr3-can node {self.node_id} on {where}", queue_size)
        self._own_bus = bus is None
        if bus is None:
            if bitrate is not None:
                bus_options["bitrate"] = bitrate
            try:
                bus = can.Bus(interface=interface, channel=channel, **bus_options)
            except (can.CanError, ImportError, ValueError, OSError, NotImplementedError) as exc:
                raise DriverError(f"jr3-can: cannot open CAN bus interface={interface!r} "
                                  f"channel={channel!r}: {exc}") from exc
        self.bus = bus
        self._acks: queue.Queue = queue.Queue(maxsize=_MAX_ACKS)
        self._pending: dict[int, list] = {}
        self._tracker = SequenceTracker(proto.COUNTER_MODULUS)
        self._force_fs = np.full(3, np.nan)
        self._moment_fs = np.full(3, np.nan)
        self._force_scale = np.full(3, np.nan)
        self._moment_scale = np.full(3, np.nan)
        self._streaming = False
        self._counts = dict(received=0, malformed=0, frames=0, bootups=0, bus_errors=0, clipped=0)

    # commands --------------------------------------------------------------------------------

    def _send(self, op: int, data: bytes = b"") -> None:
        msg = can.Message(arbitration_id=op | self.node_id, is_extended_id=False, data=data)
        try:
            self.bus.send(msg, timeout=self.ack_timeout)
        except can.CanError as exc:
            raise DriverError(f"{self.description}: sending 0x{msg.arbitration_id:03x} failed: {exc}") from exc

    def _command(self, op: int, what: str, data: bytes = b"", reply_len: int = 1) -> bytes:
        """Send a command and wait for its acknowledgement; SensorFault if the node is not ready."""
        while not self._acks.empty():
            self._acks.get_nowait()
        self._send(op, data)
        deadline = time.monotonic() + self.ack_timeout
        while True:
            try:
                reply = self._acks.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise SensorTimeout(f"{self.description}: no acknowledgement to {what} within "
                                    f"{self.ack_timeout:g} s (node powered? node id and bitrate right?)") from None
            if reply[0] != proto.STATE_READY:
                meaning = "not initialised" if reply[0] == proto.STATE_NOT_INITIALISED else "not ready"
                raise SensorFault(f"{self.description}: node reports state {reply[0]} ({meaning}) to {what}")
            if len(reply) == reply_len:
                return reply
            # else a late acknowledgement of an earlier command: keep waiting for ours

    def start(self) -> None:
        if self.running:
            self._drop_queued()
            return
        self._pending.clear()
        self._tracker = SequenceTracker(proto.COUNTER_MODULUS)
        self._start_reader()
        try:
            self._command(proto.GET_STATE, "get state")
            _, forces = proto.decode_full_scales_ack(self._command(proto.GET_FS_FORCES, "get force full scales", reply_len=7))
            _, moments = proto.decode_full_scales_ack(self._command(proto.GET_FS_MOMENTS, "get moment full scales", reply_len=7))
            if 0 in forces or 0 in moments:
                raise SensorFault(f"{self.description}: node reports a zero full scale "
                                  f"(forces {forces}, moments {moments})")
            self._force_fs = np.array(forces, float)
            self._moment_fs = np.array(moments, float) / proto.MOMENT_UNITS_PER_NM
            self._force_scale = np.array([proto.force_scale(f) for f in forces])
            self._moment_scale = np.array([proto.moment_scale(m) for m in moments])
            self._streaming = True
            self._command(proto.START_ASYNC, "start async", self._start_payload)
        except BaseException:
            self._streaming = False
            self._stop_reader()
            raise

    def zero(self) -> None:
        if not self.running:
            raise DriverError(f"{self.description}: zero() before start()")
        self._command(proto.ZERO_OFFSETS, "zero offsets")
        self._drop_queued()  # decoded before the acknowledgement: taken before the tare

    def stop(self) -> None:
        if not self.running:
            return
        self._streaming = False
        try:
            self._command(proto.STOP, "stop")
        except DriverError:
            pass  # a node gone silent or that lost its state, or a bus gone off: still a stop for us
        finally:
            self._stop_reader()

    def close(self) -> None:
        try:
            self.stop()
        finally:
            if self._own_bus:
                self.bus.shutdown()

    # reader thread ---------------------------------------------------------------------------

    def _read_once(self) -> None:
        msg = self.bus.recv(timeout=0.05)
        if msg is None:
            return
        if msg.is_error_frame:
            self._counts["bus_errors"] += 1
            self._discard("CAN error frames")
            return
        if msg.is_extended_id or msg.is_remote_frame:
            return
        op, node = proto.split_id(msg.arbitration_id)
        if node != self.node_id:
            return  # another device on a shared bus
        self._counts["frames"] += 1
        if op in (proto.FORCES, proto.MOMENTS):
            if msg.dlc != 8 or len(msg.data) != 8:
                self._counts["malformed"] += 1
                self._discard("data frames of a wrong length")
                return
            if self._streaming:
                self._half_sample(op, msg.data)
        elif op == proto.ACK:
            if len(msg.data) in (1, 7):
                put_dropping_oldest(self._acks, bytes(msg.data))
            else:
                self._counts["malformed"] += 1
        elif op == proto.BOOTUP:
            self._counts["bootups"] += 1
            if self._streaming:  # ends the reader: read() raises this once the samples before it are read
                raise SensorFault("the node restarted (boot-up frame): its stream, tare and filter are gone; "
                                  "start() it again")
        elif op not in proto.HOST_OPS:  # host commands (ours echoed, or another host's) are valid
            self._counts["malformed"] += 1

    def _half_sample(self, op: int, data) -> None:
        raw, counter = proto.decode_data(data)
        halves = self._pending.get(counter)
        if halves is None:
            for stale in [k for k in self._pending if _counter_distance(k, counter) > _MAX_PENDING]:
                del self._pending[stale]
            if len(self._pending) >= _MAX_PENDING:
                del self._pending[next(iter(self._pending))]
            halves = self._pending[counter] = [None, None]
        halves[0 if op == proto.FORCES else 1] = raw
        if halves[0] is None or halves[1] is None:
            return
        del self._pending[counter]
        seq = self._tracker.accept(counter)
        if seq is None:
            self._discard("samples with a repeated or late counter")
            return
        force = np.array(halves[0], float) * self._force_scale
        torque = np.array(halves[1], float) * self._moment_scale
        raw6 = halves[0] + halves[1]
        clipped = min(raw6) == proto.RAW_MIN or max(raw6) == proto.RAW_MAX
        if clipped:
            self._counts["clipped"] += 1
        self._counts["received"] += 1
        self._deliver(WrenchSample(time.monotonic(), force, torque, seq,
                                   proto.STATUS_CLIPPED if clipped else 0))

    # properties ------------------------------------------------------------------------------

    @property
    def full_scales(self) -> np.ndarray:
        """Fx Fy Fz [N], Mx My Mz [N m] as reported by the node (NaN before start())."""
        return np.concatenate([self._force_fs, self._moment_fs])

    @property
    def stats(self) -> dict:
        return dict(self._counts, dropped=self._tracker.dropped, out_of_order=self._tracker.out_of_order,
                    duplicates=self._tracker.duplicates, overflow=self.overflow)


def _counter_distance(a: int, b: int) -> int:
    """How many counts apart two frame counters are, either way round the wrap."""
    d = (a - b) % proto.COUNTER_MODULUS
    return min(d, proto.COUNTER_MODULUS - d)
