"""An emulated Universal Robots controller speaking RTDE (version 2) on loopback TCP, running the
register program of the `ur-rtde` driver on an `Arm` (the simulated world's, in the task loop).

    robot = RtdeRobot(SimArm(world), faults=RtdeFaultPlan("protective-stop", at=200)).start()
    arm = open_arm("ur-rtde", host="127.0.0.1", port=robot.address[1])

Once a client has set up its recipes and started the stream, every period (1 / the requested
frequency) the emulator applies a due fault, advances `step` if given (a standalone world), runs
one period of the robot program (`drivers/urscript/rtde_register_control.script`: mode 1 pose
target, mode 2 twist, hold on mode 0, on a counter unchanged for more than `hold_periods`
periods of the wall clock, or while stopped by a fault) and sends the output package, with the
counter the program read echoed in output_int_register_{offset} while it plays. With
`external_program` the owner calls `program_period()` instead, from the thread that advances
the arm's world, so the program runs in the world's time as a robot controller runs in its own
(an emulator thread held up by a busy machine would otherwise apply commands late and jerk the
simulated arm). It serves one client at a time and accepts the next when it leaves (a
reconnect).

Faults (`FAULT_KINDS`), from output package `at` on: protective-stop (safety status 3),
emergency-stop (7, robot emergency stop), program-stopped (runtime state 1), connection-closed
(the socket is closed), silence (no more packages, the connection stays open), reduced (safety
status 2: the safety configuration's reduced mode, in which the program runs on); `late` package
indices are sent `late_delay` s late (those after them follow back to back). `inject(kind)`
applies one at the next period; `clear()` returns to normal, as a user does on the teach pendant;
`send_raw(data)` puts any bytes on the stream (a malformed or foreign package).
"""
from __future__ import annotations

import ipaddress
import math
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

from drivers import rtde_protocol as rtde
from drivers.ur_pose import pose_from_ur, pose_to_ur
from sim_drivers.service_thread import ServiceThread

FAULT_KINDS = ("protective-stop", "emergency-stop", "program-stopped", "connection-closed", "silence",
               "reduced")
PROTECTIVE_STOP, ROBOT_EMERGENCY_STOP = 3, 7
RUNTIME_STOPPED = 1
ROBOT_RUNNING = 7
REGISTERS = 48

OUTPUT_TYPES = {"timestamp": "DOUBLE", "actual_TCP_pose": "VECTOR6D", "actual_TCP_speed": "VECTOR6D",
                "target_TCP_pose": "VECTOR6D", "robot_mode": "INT32", "safety_status": "INT32",
                "safety_mode": "INT32", "runtime_state": "UINT32"}


def _register_type(name: str, prefixes) -> str | None:
    for prefix, kind in prefixes:
        if name.startswith(prefix) and name[len(prefix):].isdigit() and int(name[len(prefix):]) < REGISTERS:
            return kind
    return None


def _input_type(name: str) -> str | None:
    return _register_type(name, (("input_int_register_", "INT32"), ("input_double_register_", "DOUBLE")))


def _output_type(name: str) -> str | None:
    return OUTPUT_TYPES.get(name) or _register_type(name, (("output_int_register_", "INT32"),))


@dataclass(frozen=True)
class RtdeFaultPlan:
    kind: str | None = None
    at: int = 0
    late: frozenset[int] = field(default_factory=frozenset)
    late_delay: float = 0.02

    def __post_init__(self):
        if self.kind is not None and self.kind not in FAULT_KINDS:
            raise ValueError(f"RtdeFaultPlan.kind {self.kind!r}: choose from {', '.join(FAULT_KINDS)}")
        if not isinstance(self.at, int) or self.at < 0:
            raise ValueError(f"RtdeFaultPlan.at must be a package index >= 0, got {self.at!r}")
        late = frozenset(self.late)
        if any(not isinstance(k, int) or k < 0 for k in late):
            raise ValueError(f"RtdeFaultPlan.late must hold package indices >= 0, got {sorted(late)!r}")
        object.__setattr__(self, "late", late)
        if not 0 < self.late_delay < 10:
            raise ValueError(f"RtdeFaultPlan.late_delay must be in (0, 10) s, got {self.late_delay!r}")


class RtdeRobot(ServiceThread):
    """Serves on `host` (loopback) and `port` (0: an ephemeral one, see `address`). `period`: the
    program's period (default: the output period, 1 / the client's frequency); it holds once the
    counter has not changed for more than `hold_periods` periods of the wall clock. `in_use`:
    input variables answered IN_USE (as when a fieldbus holds them); `not_found`: variables
    answered NOT_FOUND (as by an older controller). `program_offset`: the REGISTER_OFFSET the
    robot program was written for (default: the client's register offset); another one emulates
    a program that reads and echoes other registers than the client writes."""

    name = "rtde robot"

    def __init__(self, arm, *, host: str = "127.0.0.1", port: int = 0, faults: RtdeFaultPlan | None = None,
                 step=None, external_program: bool = False, period: float | None = None,
                 hold_periods: int = 3,
                 controller_version=(5, 15, 0, 0), in_use=(), not_found=(), program_offset: int | None = None):
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ValueError(f"RtdeRobot: host must be a loopback IPv4 address, got {host!r}")
        if not isinstance(hold_periods, int) or hold_periods < 1:
            raise ValueError(f"RtdeRobot: hold_periods must be a positive integer, got {hold_periods!r}")
        if external_program and step is not None:
            raise ValueError("RtdeRobot: with external_program the owner advances the world; drop step")
        self.arm, self.step, self.hold_periods = arm, step, hold_periods
        self.external_program = bool(external_program)
        if period is not None and not 0 < period < 1:
            raise ValueError(f"RtdeRobot: period must be in (0, 1) s, got {period!r}")
        self.period = period
        self.faults = faults if faults is not None else RtdeFaultPlan()
        self.controller_version = tuple(controller_version)
        self.in_use, self.not_found = frozenset(in_use), frozenset(not_found)
        if program_offset is not None and not (isinstance(program_offset, int) and 0 <= program_offset <= 42):
            raise ValueError(f"RtdeRobot: program_offset must be an integer in 0..42, got {program_offset!r}")
        self.program_offset = program_offset
        self.output_int_registers = [0] * REGISTERS
        self.int_registers = [0] * REGISTERS
        self.double_registers = [0.0] * REGISTERS
        self.safety_status, self.runtime_state = rtde.SAFETY_NORMAL, rtde.RUNTIME_PLAYING
        self.silent = False
        self.holding = True
        self.connections = 0
        self.sent = 0            # output packages sent on the current connection
        self.applied = 0         # program periods that moved the arm
        self.changed_time = -math.inf   # time.monotonic() when the program saw a new counter
        self._fresh_since = -math.inf   # ... unless it has held since (then: never)
        self.held_time = None           # ... when it last went to a hold
        self.holds = 0                  # holds after moving (the watchdog's, a fault's, mode 0's)
        self.frequency: float | None = None
        self.error: BaseException | None = None
        self._pending: str | None = None
        self._fault_spent = False
        self._offset: int | None = None           # register offset of the client's input recipe
        self._last_counter: int | None = None
        self._link = None                         # (socket, package reader) while streaming
        self._io_lock = threading.Lock()          # one thread at a time reads or writes the socket
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind((host, port))
        self._server.listen(1)
        ServiceThread.__init__(self)

    @property
    def address(self) -> tuple[str, int]:
        return self._server.getsockname()

    # --- control -----------------------------------------------------------------------------
    def _close(self) -> None:
        self._server.close()

    def inject(self, kind: str) -> None:
        """Apply fault `kind` at the next period."""
        if kind not in FAULT_KINDS:
            raise ValueError(f"RtdeRobot.inject: {kind!r} is not one of {', '.join(FAULT_KINDS)}")
        self._pending = kind

    def send_raw(self, data: bytes) -> None:
        """Put `data` on the output stream between two packages, as a controller of another
        version or a corrupted stream would (a foreign recipe, a truncated or unknown package)."""
        link = self._link
        if link is None:
            raise RuntimeError("RtdeRobot.send_raw: no client is streaming")
        with self._io_lock:
            link[0].sendall(data)

    def clear(self) -> None:
        """Back to normal: safety normal, program playing, talking; the planned fault is spent."""
        self.safety_status, self.runtime_state, self.silent = rtde.SAFETY_NORMAL, rtde.RUNTIME_PLAYING, False
        self._pending = None

    @property
    def _program_at(self) -> int | None:
        """The offset of the registers the program reads (None before a client's input recipe)."""
        if self._offset is None:
            return None
        return self._offset if self.program_offset is None else self.program_offset

    @property
    def mode(self) -> int:
        o = self._program_at
        return self.int_registers[o] if o is not None else 0

    @property
    def counter(self) -> int:
        o = self._program_at
        return self.int_registers[o + 1] if o is not None else 0

    def target(self) -> tuple[float, ...]:
        """The six target registers as last written."""
        o = self._program_at or 0
        return tuple(self.double_registers[o:o + 6])

    # --- the connection ----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop_event.is_set():
                readable, _, _ = select.select([self._server], [], [], 0.05)
                if readable:
                    conn, _ = self._server.accept()
                    self.connections += 1
                    with conn:
                        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                        self._serve(conn)
                    self._hold()
        except BaseException as exc:  # kept for the test or user who owns the emulator
            self.error = exc

    def _serve(self, conn: socket.socket) -> None:
        """Answer the handshake as packages come; once streaming, read what the client sent
        once per period (as the controller reads its registers), so a command does not wake
        this thread and hold up the client's own thread in the same process. With
        external_program the program's period reads it as well, in the world's time."""
        reader = rtde.PackageReader()
        self._outputs = self._inputs = None
        self._offset = None
        self._streaming = False
        self.sent = 0
        next_due = 0.0
        try:
            while not self._stop_event.is_set():
                if self._streaming:
                    delay = next_due - time.monotonic()
                    if delay > 0:
                        time.sleep(min(delay, 0.05))
                        continue
                    with self._io_lock:
                        if not self._receive(conn, reader, 0.0):
                            return
                    if not self._period(conn):
                        return
                    next_due += 1.0 / self.frequency
                else:
                    if not self._receive(conn, reader, 0.05):
                        return
                    if self._streaming:
                        next_due = time.monotonic()
                        self._link = (conn, reader)
        finally:
            self._link = None

    def _receive(self, conn, reader, wait: float) -> bool:
        """Serve every package that arrives within `wait` s; False once the client has gone."""
        while select.select([conn], [], [], wait)[0]:
            try:
                data = conn.recv(65536)
            except OSError:
                return False
            if not data:
                return False
            reader.feed(data)
            while (package := reader.pop()) is not None:
                self._answer(conn, *package)
            wait = 0.0
        return True

    def _answer(self, conn, kind: int, payload: bytes) -> None:
        """Serve one package from the client."""
        if kind == rtde.REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack(">H", payload)
            conn.sendall(rtde.encode(kind, bytes([version == rtde.PROTOCOL_VERSION])))
        elif kind == rtde.GET_URCONTROL_VERSION:
            conn.sendall(rtde.encode(kind, struct.pack(">IIII", *self.controller_version)))
        elif kind == rtde.CONTROL_PACKAGE_SETUP_OUTPUTS:
            frequency, names = rtde.decode_setup_outputs(payload)
            types = ["NOT_FOUND" if n in self.not_found else _output_type(n) or "NOT_FOUND" for n in names]
            ok = names and "NOT_FOUND" not in types and 0 < frequency <= 500
            if ok:
                self.frequency, self._outputs = frequency, rtde.Recipe(1, names, types)
            conn.sendall(rtde.encode_setup_answer(kind, 1 if ok else 0, types))
        elif kind == rtde.CONTROL_PACKAGE_SETUP_INPUTS:
            names = rtde.decode_setup_inputs(payload)
            types = ["IN_USE" if n in self.in_use else "NOT_FOUND" if n in self.not_found
                     else (_input_type(n) or "NOT_FOUND") for n in names]
            ok = names and not set(types) & set(rtde.UNAVAILABLE)
            if ok:
                self._inputs = rtde.Recipe(2, names, types)
                self._offset = int(names[0].rsplit("_", 1)[1])
            conn.sendall(rtde.encode_setup_answer(kind, 2 if ok else 0, types))
        elif kind == rtde.CONTROL_PACKAGE_START:
            ok = self._outputs is not None
            conn.sendall(rtde.encode(kind, bytes([ok])))
            self._streaming = self._streaming or ok
        elif kind == rtde.CONTROL_PACKAGE_PAUSE:
            self._streaming = False
            conn.sendall(rtde.encode(kind, b"\x01"))
        elif kind == rtde.DATA_PACKAGE and self._inputs is not None and rtde.recipe_id(payload) == self._inputs.id:
            for name, value in self._inputs.unpack(payload).items():
                index = int(name.rsplit("_", 1)[1])
                (self.int_registers if "_int_" in name else self.double_registers)[index] = value
        else:
            conn.sendall(rtde.encode_text_message(f"unexpected package type {kind}", "rtde robot", 2))

    # --- one controller period ---------------------------------------------------------------
    def _period(self, conn) -> bool:
        """Faults, the program, the output package; False once the connection is closed."""
        k = self.sent
        planned = self.faults.kind if (not self._fault_spent and k >= self.faults.at) else None
        kind = self._pending or planned
        if kind is not None:
            self._pending = None
            self._fault_spent = self._fault_spent or planned is not None
            if kind == "connection-closed":
                return False
            self._apply(kind)
        if self.step is not None:
            self.step()
        if not self.external_program:
            self.program_period()
        if self.silent:
            self.sent += 1
            return True
        if k in self.faults.late:
            time.sleep(self.faults.late_delay)
        o = self._program_at
        if o is not None and self.safety_status in rtde.SAFETY_RUNNING and self.runtime_state == rtde.RUNTIME_PLAYING:
            self.output_int_registers[o] = self.counter   # the program echoes the counter it read
        state = self.arm.state()
        values = {"timestamp": k / self.frequency, "actual_TCP_pose": pose_to_ur(state.pose),
                  "actual_TCP_speed": tuple(float(v) for v in state.twist),
                  "target_TCP_pose": pose_to_ur(state.pose), "robot_mode": ROBOT_RUNNING,
                  "safety_status": self.safety_status, "safety_mode": self.safety_status,
                  "runtime_state": self.runtime_state}
        try:
            with self._io_lock:
                conn.sendall(self._outputs.pack([values[n] if n in values else self._output_register(n)
                                                 for n in self._outputs.names]))
        except OSError:
            return False
        self.sent += 1
        return True

    def _output_register(self, name: str) -> int:
        return self.output_int_registers[int(name.rsplit("_", 1)[1])]

    def _apply(self, kind: str) -> None:
        if kind == "protective-stop":
            self.safety_status = PROTECTIVE_STOP
        elif kind == "emergency-stop":
            self.safety_status = ROBOT_EMERGENCY_STOP
        elif kind == "reduced":
            self.safety_status = rtde.SAFETY_REDUCED
        elif kind == "program-stopped":
            self.runtime_state = RUNTIME_STOPPED
        elif kind == "silence":
            self.silent = True

    def program_period(self) -> None:
        """One period of the register program (the URScript shipped with the driver)."""
        link = self._link
        if self.external_program and link is not None:
            with self._io_lock:  # the registers as the client has written them by now
                self._receive(*link, 0.0)
        if self._offset is None or self.safety_status not in rtde.SAFETY_RUNNING \
                or self.runtime_state != rtde.RUNTIME_PLAYING:
            self._hold()
            return
        # the counter's age on the wall clock: the host's stall, not a burst of the world's time
        now, counter = time.monotonic(), self.counter
        if counter != self._last_counter:
            self._last_counter, self.changed_time, self._fresh_since = counter, now, now
        period = self.period if self.period is not None else 1.0 / self.frequency
        mode = self.mode
        if now - self._fresh_since > self.hold_periods * period or mode not in (1, 2):
            self._hold()
            return
        target = self.target()
        if mode == 1:
            self.arm.command_pose(pose_from_ur(target))
        else:
            self.arm.command_twist(target)
        self.holding = False
        self.applied += 1

    def _hold(self) -> None:
        if not self.holding:
            self.arm.stop()
            self.holding, self.held_time = True, time.monotonic()
            self.holds += 1
        # only a counter written after the hold moves the arm again
        self._last_counter, self._fresh_since = self.counter, -math.inf
