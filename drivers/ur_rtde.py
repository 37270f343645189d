"""A Universal Robots arm over RTDE (protocol version 2): `ur-rtde`.

The driver writes a mode, a command counter and a six-number target into input registers; the
robot-side program shipped with it (`robot_program()`, `drivers/urscript/`) reads them and moves
the arm: mode 0 holds, 1 servoes to a pose target (x, y, z, UR's rotation vector, base frame),
2 runs a tool twist (base frame). Every command increments the counter, and the program holds
when it has not changed for more than 3 of its periods, so a stalled host stops the arm. It
echoes the counter it read into an output register, and the driver connects only once it has
seen two of its holds echoed: the right program, at the right offset, is playing.

A reader thread decodes the robot's output packages (`timestamp`, `actual_TCP_pose`,
`actual_TCP_speed`, `robot_mode`, `safety_status`, `runtime_state`) into the latest ArmState and
watches them: a safety status other than normal or reduced (the robot runs on within its
reduced limits; counted in `stats`), a program no longer playing, a closed
connection or a reader error is latched, and the next `state()` or command raises an RtdeFault
naming it, as it does when no package arrived for `timeout` seconds. `start()` reconnects after
a fault.
"""
from __future__ import annotations

import math
import socket
import struct
import threading
import time
from importlib import resources

import numpy as np

from drivers import rtde_protocol as rtde
from drivers.interfaces import Arm, ArmState, DriverError
from drivers.ur_pose import pose_from_ur, pose_to_ur

OUTPUTS = ("timestamp", "actual_TCP_pose", "actual_TCP_speed", "robot_mode", "safety_status",
           "runtime_state")  # and the program's echo of the counter, output_int_register_{offset}
MODE_HOLD, MODE_POSE, MODE_TWIST = 0, 1, 2
PROGRAM = "rtde_register_control.script"
OFFSET_MARK = "REGISTER_OFFSET = 24"
LATE_PERIODS = 2.0  # a package arriving this many periods after the previous one counts as late
MAX_TIMEOUT_S = 2.0  # longer, the loop would go on commanding an arm whose state it has not seen
EMERGENCY_STOPS = (6, 7)
# what the user does about each fault; the next run (start()) reconnects
PLAY_PROGRAM = (f"play the program running {PROGRAM} on the teach pendant (`introspect arm --program` "
                "writes it), then run again")
CLEAR_EMERGENCY = ("release the emergency stop, reset the robot on the teach pendant and play the "
                   "program again, then run again")
CLEAR_STOP = "clear the stop on the teach pendant (and its cause), play the program again, then run again"
CHECK_LINK = "check the cable and that the controller is on, then run again"
CHECK_ADDRESS = "check the host and port (RTDE listens on 30004), the cable, and that RTDE is enabled"


class RtdeFault(DriverError):
    """The robot or the connection failed: safety stop, program stopped, closed, silent."""


def safety_fault(safety) -> str:
    """The fault of a safety status other than normal or reduced, with what to do about it."""
    what = CLEAR_EMERGENCY if safety in EMERGENCY_STOPS else CLEAR_STOP
    return f"safety status {safety} ({rtde.SAFETY_STATUS.get(safety, 'unknown')}): {what}"


def unavailable_variable(what: str, name: str, typ: str) -> str:
    """An input or output variable the controller answered NOT_FOUND or IN_USE, with what to do."""
    if typ == "IN_USE":
        return (f"{what} variable {name} is IN_USE (another RTDE client or a fieldbus uses it): choose "
                "a free register_offset, the same in the driver's options and in the program "
                "(`introspect arm --program --option register_offset=N`)")
    if what == "input":
        return (f"{what} variable {name} is {typ}: this controller does not offer it (an older "
                "software version?); choose a register_offset among its registers, the same in the "
                "program, or update the controller")
    return f"{what} variable {name} is {typ}: this controller does not offer it (update its software)"


def output_names(register_offset: int) -> list[str]:
    """The output recipe: the robot's state, then the counter the program last read."""
    return [*OUTPUTS, f"output_int_register_{register_offset}"]


def input_names(register_offset: int) -> list[str]:
    """The input recipe: mode, counter, then the six target registers."""
    o = register_offset
    return ([f"input_int_register_{o}", f"input_int_register_{o + 1}"]
            + [f"input_double_register_{o + i}" for i in range(6)])


def check_register_offset(register_offset) -> None:
    """The protocol uses registers offset..offset+5 of the controller's 0..47."""
    if isinstance(register_offset, bool) or not isinstance(register_offset, int) or not 0 <= register_offset <= 42:
        raise ValueError(f"ur-rtde: register_offset must be an integer in 0..42 (registers "
                         f"offset..offset+5 of 0..47), got {register_offset!r}")


def robot_program(register_offset: int = 24) -> str:
    """The URScript program that executes the register protocol at `register_offset`."""
    check_register_offset(register_offset)
    text = resources.files("drivers").joinpath("urscript", PROGRAM).read_text(encoding="utf-8")
    if OFFSET_MARK not in text:
        raise DriverError(f"{PROGRAM}: no {OFFSET_MARK!r} line to set the offset")
    return text.replace(OFFSET_MARK, f"REGISTER_OFFSET = {register_offset}")


def _next_counter(counter: int) -> int:
    """counter + 1 as a wrapping int32."""
    return counter + 1 if counter < 2 ** 31 - 1 else -2 ** 31


class UrRtdeArm(Arm):
    """Connects (and handshakes) on construction; `connect_timeout` bounds the TCP connect and
    each handshake answer."""

    def __init__(self, host: str, port: int = rtde.DEFAULT_PORT, frequency: float = 500.0,
                 register_offset: int = 24, timeout: float = 0.1, connect_timeout: float = 2.0):
        if not isinstance(host, str) or not host:
            raise ValueError(f"ur-rtde: host must be a host name or address, got {host!r}")
        if not isinstance(port, int) or not 0 < port < 65536:
            raise ValueError(f"ur-rtde: port must be an integer in 1..65535, got {port!r}")
        if not (isinstance(frequency, (int, float)) and 0 < frequency <= 500):
            raise ValueError(f"ur-rtde: frequency must be in (0, 500] Hz, got {frequency!r}")
        check_register_offset(register_offset)
        for name, value in (("timeout", timeout), ("connect_timeout", connect_timeout)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"ur-rtde: {name} must be a positive number of seconds, got {value!r}")
        if timeout > MAX_TIMEOUT_S:
            raise ValueError(f"ur-rtde: timeout {timeout:g} s is more than {MAX_TIMEOUT_S:g} s: for that long "
                             "the loop would command an arm whose state it has not seen; lower it")
        if timeout <= LATE_PERIODS / frequency:  # every package would come near the timeout
            raise ValueError(f"ur-rtde: timeout {timeout:g} s must exceed {LATE_PERIODS:g} periods at "
                             f"frequency {frequency:g} Hz ({LATE_PERIODS / frequency:g} s): raise timeout "
                             "or frequency")
        self.host, self.port = host, port
        self.frequency, self.register_offset = float(frequency), register_offset
        self.timeout, self.connect_timeout = float(timeout), float(connect_timeout)
        self.description = f"ur-rtde {host}:{port}"
        self.controller_version: tuple[int, ...] | None = None
        self.last_message: str | None = None
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self._send_lock = threading.Lock()
        self._fault: str | None = None
        self._latest: tuple | None = None      # the latest output package's values
        self._state: ArmState | None = None    # ... as an ArmState, built by state()
        self._state_of: tuple | None = None
        self._arrival = 0.0
        self._counter = 0
        self._counts = dict(received=0, late=0, skipped=0, malformed=0, connects=0, reduced=0)
        self.start()

    # --- connection --------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self._fault is None

    def start(self) -> None:
        """Connect, set up the recipes and start the stream; after a fault, reconnect."""
        if self.connected:
            return
        self._disconnect()
        self._fault, self._latest = None, None
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except OSError as exc:
            raise DriverError(f"{self.description}: cannot connect: {exc}; {CHECK_ADDRESS}") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock, self._reader = sock, rtde.PackageReader(sock)
        try:
            self._handshake()
            self._wait_first_package()
        except OSError as exc:
            self._disconnect()
            raise DriverError(f"{self.description}: handshake failed: {exc}; {CHECK_ADDRESS}") from exc
        except BaseException:
            self._disconnect()
            raise
        self._counts["connects"] += 1

    def _handshake(self) -> None:
        (accepted,) = self._ask(rtde.REQUEST_PROTOCOL_VERSION, struct.pack(">H", rtde.PROTOCOL_VERSION), ">B")
        if not accepted:
            raise DriverError(f"{self.description}: the controller refused RTDE protocol version "
                              f"{rtde.PROTOCOL_VERSION}")
        self.controller_version = self._ask(rtde.GET_URCONTROL_VERSION, b"", ">IIII")
        outputs = output_names(self.register_offset)
        self._outputs = self._setup(rtde.CONTROL_PACKAGE_SETUP_OUTPUTS,
                                    rtde.encode_setup_outputs(self.frequency, outputs), outputs, "output")
        fields = self._outputs.fields
        self._echo_at = fields[outputs[-1]]
        self._t_at, self._safety_at = fields["timestamp"], fields["safety_status"]
        self._runtime_at = fields["runtime_state"]
        self._motion_at = (fields["actual_TCP_pose"], fields["actual_TCP_speed"])
        names = input_names(self.register_offset)
        self._inputs = self._setup(rtde.CONTROL_PACKAGE_SETUP_INPUTS, rtde.encode_setup_inputs(names),
                                   names, "input")
        expected = ["INT32", "INT32"] + ["DOUBLE"] * 6
        if self._inputs.types != expected:
            raise DriverError(f"{self.description}: input registers typed {self._inputs.types}, "
                              f"expected {expected}")
        (accepted,) = self._ask(rtde.CONTROL_PACKAGE_START, b"", ">B")
        if not accepted:
            raise DriverError(f"{self.description}: the controller refused to start the stream")
        # hold at once: the registers may still hold another client's last command
        self._send_command(MODE_HOLD, (0.0,) * 6)
        self._sock.settimeout(min(0.05, self.timeout))
        self._stop_event.clear()
        self._thread = threading.Thread(target=self._reader_main, name=f"reader {self.description}",
                                        daemon=True)
        self._thread.start()

    def _wait_first_package(self) -> None:
        """Until the program has echoed two holds in turn: a program of another offset, or another
        program, never moves the arm and would otherwise fail the trial only by a skill's timeout
        (an echo left from an earlier session matches one of the two at most)."""
        wait = max(self.connect_timeout, self.timeout)
        deadline = time.monotonic() + wait
        for hold in range(2):
            if hold:
                self._send_command(MODE_HOLD, (0.0,) * 6)
            while self._latest is None or self._latest[self._echo_at] != self._counter:
                if self._fault is not None:
                    raise RtdeFault(self._fault)
                if time.monotonic() > deadline:
                    raise RtdeFault(self._no_echo(wait))
                time.sleep(0.001)

    def _no_echo(self, wait: float) -> str:
        if self._latest is None:
            return f"{self.description}: no data package within {wait:g} s of starting the stream; {CHECK_LINK}"
        o = self.register_offset
        return (f"{self.description}: the robot program did not echo the command counter within {wait:g} s "
                f"(output_int_register_{o} holds {self._latest[self._echo_at]}, sent {self._counter}): the "
                f"program playing is not {PROGRAM} at register_offset={o}; play the one "
                f"`introspect arm --program --option register_offset={o}` writes, then run again")

    def _setup(self, kind: int, package: bytes, names, what: str) -> rtde.Recipe:
        self._sock.sendall(package)
        recipe, types = rtde.decode_setup_answer(self._await(kind))
        for name, typ in zip(names, types):
            if typ in rtde.UNAVAILABLE:
                raise DriverError(f"{self.description}: {unavailable_variable(what, name, typ)}")
        if recipe == 0:  # no recipe id: the controller refused the set-up as a whole
            raise DriverError(f"{self.description}: the controller refused the {what} recipe "
                              f"{','.join(names)} (answered {','.join(types)})")
        try:
            return rtde.Recipe(recipe, names, types)
        except rtde.ProtocolError as exc:
            raise DriverError(f"{self.description}: {what} recipe: {exc}") from exc

    def _ask(self, kind: int, payload: bytes, answer: str) -> tuple:
        self._sock.sendall(rtde.encode(kind, payload))
        data = self._await(kind)
        try:
            return struct.unpack(answer, data)
        except struct.error:
            raise DriverError(f"{self.description}: answer to package type {chr(kind)!r} of "
                              f"{len(data)} bytes") from None

    def _await(self, kind: int) -> bytes:
        """The payload of the next package of `kind` (text messages kept, data skipped)."""
        deadline = time.monotonic() + self.connect_timeout
        while time.monotonic() < deadline:
            try:
                package = self._reader.next()
            except (OSError, ConnectionError) as exc:
                raise DriverError(f"{self.description}: handshake failed: {exc}; {CHECK_ADDRESS}") from exc
            except rtde.ProtocolError as exc:  # another service's port (dashboard 29999, ...)
                raise DriverError(f"{self.description}: handshake failed, the peer does not speak RTDE "
                                  f"({exc}); {CHECK_ADDRESS}") from exc
            if package is None:
                continue
            got, payload = package
            if got == kind:
                return payload
            if got == rtde.TEXT_MESSAGE:
                self.last_message = rtde.decode_text_message(payload)[0]
        raise DriverError(f"{self.description}: no answer to package type {chr(kind)!r} within "
                          f"{self.connect_timeout:g} s (connect_timeout); {CHECK_ADDRESS}")

    def _disconnect(self) -> None:
        self._stop_event.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._sock is not None:
            try:
                self._sock.close()
            except OSError:
                pass
            self._sock = None

    # --- reader thread -----------------------------------------------------------------------
    def _reader_main(self) -> None:
        try:
            while not self._stop_event.is_set():
                package = self._reader.next()
                if package is None:
                    continue
                kind, payload = package
                if kind == rtde.DATA_PACKAGE:
                    self._on_data(payload)
                elif kind == rtde.TEXT_MESSAGE:
                    self.last_message = rtde.decode_text_message(payload)[0]
        except ConnectionError:
            self._latch(f"connection closed by the robot: {CHECK_LINK}")
        except OSError as exc:
            if not self._stop_event.is_set():
                self._latch(f"connection failed: {exc}; {CHECK_LINK}")
        except Exception as exc:  # a malformed stream: nothing after it can be trusted
            self._counts["malformed"] += 1
            self._latch(f"reading stopped: {type(exc).__name__}: {exc}")

    def _on_data(self, payload: bytes) -> None:
        """Keep the package's values and check the robot's status; the ArmState is built by the
        next state() call (in the control thread, once per package), so this thread holds the
        interpreter as briefly as it can."""
        now = time.monotonic()
        flat = self._outputs.unpack_flat(payload)
        pose_at, speed_at = self._motion_at
        if not all(map(math.isfinite, (flat[self._t_at], *flat[pose_at], *flat[speed_at]))):
            # no state to control from: a fault, never an ArmState of NaN the controller would follow
            raise rtde.ProtocolError(f"data package with a timestamp, TCP pose or TCP speed that is not finite "
                                     f"(pose {flat[pose_at]}, speed {flat[speed_at]})")
        previous = self._latest
        if previous is not None:
            if now - self._arrival > LATE_PERIODS / self.frequency:
                self._counts["late"] += 1
            if flat[self._t_at] - previous[self._t_at] > 1.5 / self.frequency:
                self._counts["skipped"] += 1
        self._counts["received"] += 1
        self._latest, self._arrival = flat, now
        safety, runtime = flat[self._safety_at], flat[self._runtime_at]
        if safety == rtde.SAFETY_REDUCED:
            self._counts["reduced"] += 1
        if safety not in rtde.SAFETY_RUNNING:
            self._latch(safety_fault(safety))
        elif runtime != rtde.RUNTIME_PLAYING:
            self._latch(f"program not running: runtime state {runtime} "
                        f"({rtde.RUNTIME_STATE.get(runtime, 'unknown')}): {PLAY_PROGRAM}")

    def _value(self, name: str):
        return None if self._latest is None else self._latest[self._outputs.fields[name]]

    @property
    def robot_mode(self) -> int | None:
        """The latest package's codes (the tables in rtde_protocol); None before the first."""
        return self._value("robot_mode")

    @property
    def safety_status(self) -> int | None:
        return self._value("safety_status")

    @property
    def runtime_state(self) -> int | None:
        return self._value("runtime_state")

    def _latch(self, cause: str) -> None:
        if self._fault is None:
            self._fault = f"{self.description}: {cause}"

    # --- the Arm interface -------------------------------------------------------------------
    def _check(self) -> None:
        if self._fault is not None:
            raise RtdeFault(self._fault)
        if self._sock is None:
            raise DriverError(f"{self.description}: not connected (closed)")
        silent = time.monotonic() - self._arrival
        if silent > self.timeout:
            raise RtdeFault(f"{self.description}: no data package for {silent:.3f} s "
                            f"(timeout {self.timeout:g} s): the controller or the network stalled; "
                            f"{CHECK_LINK}")

    def state(self) -> ArmState:
        self._check()
        latest = self._latest
        if latest is not self._state_of:
            f = self._outputs.fields
            self._state = ArmState(latest[f["timestamp"]], np.array(pose_from_ur(latest[f["actual_TCP_pose"]])),
                                   np.array(latest[f["actual_TCP_speed"]]))
            self._state_of = latest
        return self._state

    def command_pose(self, pose) -> None:
        self._check()
        self._send_command(MODE_POSE, pose_to_ur(_finite6(pose, "command_pose")))

    def command_twist(self, twist) -> None:
        self._check()
        self._send_command(MODE_TWIST, tuple(float(v) for v in _finite6(twist, "command_twist")))

    def _send_command(self, mode: int, target) -> None:
        with self._send_lock:
            self._counter = _next_counter(self._counter)
            package = self._inputs.pack((mode, self._counter, *target))
            try:
                self._sock.sendall(package)
            except (BrokenPipeError, ConnectionResetError) as exc:  # before the reader saw the end
                self._latch(f"connection closed by the robot (sending: {exc}): {CHECK_LINK}")
                raise RtdeFault(self._fault) from exc
            except OSError as exc:
                self._latch(f"sending failed: {exc}; {CHECK_LINK}")
                raise RtdeFault(self._fault) from exc

    def stop(self) -> None:
        """Command a hold; never raises (the robot-side watchdog holds a silent host anyway)."""
        if self._sock is None:
            return
        try:
            self._send_command(MODE_HOLD, (0.0,) * 6)
        except (DriverError, OSError):
            pass

    def close(self) -> None:
        """Hold, then close gracefully: the robot reads the hold before the end of the stream
        (closing with output packages unread would reset the connection and could lose it)."""
        self.stop()
        if self._sock is not None and self._thread is not None:
            try:
                self._sock.shutdown(socket.SHUT_WR)
                self._thread.join(timeout=max(0.1, 5.0 / self.frequency))  # until the robot hangs up
            except OSError:
                pass
        self._disconnect()

    @property
    def fault(self) -> str | None:
        """The latched fault, None while healthy."""
        return self._fault

    @property
    def stats(self) -> dict:
        """received, late (arrived over 2 periods after the previous), skipped (robot timestamps
        over 1.5 periods apart), malformed, connects, reduced (packages in the safety
        configuration's reduced mode) and the command counter."""
        return dict(self._counts, counter=self._counter)


def _finite6(value, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ValueError(f"ur-rtde {what}: expected 6 finite numbers, got {value!r}")
    return v
