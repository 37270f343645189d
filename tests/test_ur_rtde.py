"""The ur-rtde driver against the RTDE robot emulator on loopback: handshake, pose and twist round
trips, every fault, the robot-side watchdog and reconnecting."""
from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drivers import DriverError, open_arm
from drivers import rtde_protocol as rtde
from drivers.interfaces import Arm, ArmState
from drivers.ur_pose import rotvec_to_rpy, rpy_to_rotvec
from drivers.ur_rtde import RtdeFault, input_names, robot_program
from sim_drivers.rtde_emulator import RtdeFaultPlan, RtdeRobot


class KinematicArm(Arm):
    """Goes where it is told at once; remembers what it was told."""

    def __init__(self, pose=(0.4, -0.1, 0.3, 0.1, -0.2, 0.3)):
        self.pose, self.twist = np.array(pose, float), np.zeros(6)
        self.stops = 0
        self.commands = 0

    def state(self):
        return ArmState(0.0, self.pose.copy(), self.twist.copy())

    def command_pose(self, pose):
        self.pose, self.twist = np.array(pose, float), np.zeros(6)
        self.commands += 1

    def command_twist(self, twist):
        self.twist = np.array(twist, float)
        self.commands += 1

    def stop(self):
        self.twist = np.zeros(6)
        self.stops += 1


def matrix(rpy):
    return Rotation.from_euler("ZYX", np.asarray(rpy)[::-1]).as_matrix()


def wait_for(condition, limit_s=5.0):
    deadline = time.monotonic() + limit_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.002)


def connect(robot, **options):
    return open_arm("ur-rtde", host="127.0.0.1", port=robot.address[1], **options)


@pytest.fixture
def robot():
    r = RtdeRobot(KinematicArm()).start()
    yield r
    r.stop()
    assert r.error is None


# --- conversions ---------------------------------------------------------------------------------

SINGULAR = [(0.3, np.pi / 2, -0.4), (-1.0, -np.pi / 2, 2.0), (0.2, np.pi / 2 - 1e-7, 0.1),
            (0.0, -np.pi / 2 + 1e-5, 3.1)]


@pytest.mark.parametrize("rpy", list(np.random.default_rng(0).uniform(-3.1, 3.1, (20, 3)) * [1, 0.5, 1])
                         + [(0, 0, 0), (np.pi, 0, 0), (0, 0, np.pi), (1e-9, -2e-9, 0)] + SINGULAR)
def test_rotation_vector_agrees_with_scipy_and_round_trips(rpy):
    rv = np.array(rpy_to_rotvec(*rpy))
    np.testing.assert_allclose(Rotation.from_rotvec(rv).as_matrix(), matrix(rpy), atol=1e-9)
    assert np.linalg.norm(rv) <= np.pi + 1e-12
    back = rotvec_to_rpy(*rv)
    np.testing.assert_allclose(matrix(back), matrix(rpy), atol=1e-6)
    assert abs(back[1]) <= np.pi / 2 + 1e-12


# --- handshake -----------------------------------------------------------------------------------

def test_handshake_sets_up_the_recipes_and_streams(robot):
    arm = connect(robot, frequency=250.0, register_offset=30)
    try:
        assert arm.controller_version == (5, 15, 0, 0)
        assert robot.frequency == 250.0
        assert robot._inputs.names == input_names(30)
        assert input_names(30) == ["input_int_register_30", "input_int_register_31"] + [
            f"input_double_register_{i}" for i in range(30, 36)]
        wait_for(lambda: arm.stats["received"] >= 25)
        st = arm.state()
        np.testing.assert_allclose(matrix(st.pose[3:]), matrix(robot.arm.pose[3:]), atol=1e-12)
        np.testing.assert_allclose(st.pose[:3], robot.arm.pose[:3])
        assert robot.mode == 0  # the driver holds as soon as it connects
    finally:
        arm.close()


def test_unavailable_variables_are_named_with_what_to_do():
    with RtdeRobot(KinematicArm(), in_use={"input_double_register_27"}) as r:
        with pytest.raises(DriverError, match="input_double_register_27 is IN_USE .*choose a free register_offset"):
            connect(r)
    with RtdeRobot(KinematicArm(), not_found={"input_double_register_26"}) as r:
        with pytest.raises(DriverError, match="input variable input_double_register_26 is NOT_FOUND: this "
                                              "controller does not offer it"):
            connect(r)
    with RtdeRobot(KinematicArm(), not_found={"safety_status"}) as r:
        with pytest.raises(DriverError, match="output variable safety_status is NOT_FOUND"):
            connect(r)


def test_bad_options_and_no_robot():
    with pytest.raises(ValueError, match="register_offset"):
        open_arm("ur-rtde", host="127.0.0.1", register_offset=43)
    with pytest.raises(ValueError, match="frequency"):
        open_arm("ur-rtde", host="127.0.0.1", frequency=0)
    # a timeout within two periods would call every package's normal gap a silence
    with pytest.raises(ValueError, match=r"timeout 0.1 s must exceed 2 periods at frequency 10 Hz \(0.2 s\)"):
        open_arm("ur-rtde", host="127.0.0.1", frequency=10)
    # a silence of seconds is a fault, not something to command through
    with pytest.raises(ValueError, match=r"^ur-rtde: timeout 5 s is more than 2 s: for that long the loop would "
                                         r"command an arm whose state it has not seen; lower it$"):
        open_arm("ur-rtde", host="127.0.0.1", timeout=5)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(DriverError, match="cannot connect"):
        open_arm("ur-rtde", host="127.0.0.1", port=port)


# --- round trips ---------------------------------------------------------------------------------

@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (np.pi - 0.01, 0.4, -2.0), (0.3, np.pi / 2, -0.4),
                                 (0.5, -np.pi / 2 + 1e-6, 1.0)])
def test_pose_round_trip(robot, rpy):
    arm = connect(robot)
    try:
        pose = np.array([0.5, 0.2, 0.1, *rpy])
        counter = arm.stats["counter"]
        arm.command_pose(pose)
        assert arm.stats["counter"] == counter + 1
        wait_for(lambda: robot.counter == counter + 1 and robot.mode == 1)
        target = np.array(robot.target())
        np.testing.assert_allclose(target[:3], pose[:3])
        np.testing.assert_allclose(Rotation.from_rotvec(target[3:]).as_matrix(), matrix(rpy), atol=1e-9)
        wait_for(lambda: robot.arm.commands > 0)
        # a package sent after the command was applied (a busy machine may take a while to send it)
        wait_for(lambda: np.allclose(arm.state().pose[:3], pose[:3], rtol=0, atol=1e-12))
        st = arm.state()
        np.testing.assert_allclose(st.pose[:3], pose[:3], atol=1e-12)
        np.testing.assert_allclose(matrix(st.pose[3:]), matrix(rpy), atol=1e-6)
    finally:
        arm.close()


def test_twist_round_trip_and_the_counter_wraps(robot):
    arm = connect(robot)
    try:
        arm._counter = 2 ** 31 - 2
        twist = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.05])
        for _ in range(3):
            arm.command_twist(twist)
        assert arm.stats["counter"] == -2 ** 31 + 1
        wait_for(lambda: robot.counter == -2 ** 31 + 1 and robot.mode == 2)
        np.testing.assert_array_equal(robot.target(), twist)
        deadline = time.monotonic() + 1.0
        while not np.array_equal(arm.state().twist, twist):  # a live loop keeps the twist going
            assert time.monotonic() < deadline, arm.state().twist
            arm.command_twist(twist)
            time.sleep(0.001)
    finally:
        arm.close()


def test_the_robot_holds_when_the_counter_stalls(robot):
    arm = connect(robot, frequency=20.0, timeout=1.0)  # 50 ms periods: room for a busy machine
    try:
        deadline = time.monotonic() + 0.4
        while time.monotonic() < deadline:  # a live loop: the robot follows
            arm.command_twist([0.01, 0, 0, 0, 0, 0])
            time.sleep(0.002)
        assert robot.applied >= 5
        stops = robot.arm.stops
        wait_for(lambda: robot.holding)
        # never before the counter is more than 3 periods old; at the first period after that
        # unless this busy machine delayed the emulator's thread
        assert 0.15 < robot.held_time - robot.changed_time < 0.15 + 0.2
        assert robot.arm.stops == stops + 1 and np.all(robot.arm.twist == 0)
        applied = robot.applied
        time.sleep(0.2)
        assert robot.applied == applied  # the stale command is not taken up again
        arm.command_twist([0.01, 0, 0, 0, 0, 0])
        wait_for(lambda: not robot.holding)
    finally:
        arm.close()


# --- faults --------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind, message", [
    ("protective-stop", r"safety status 3 \(protective stop\): clear the stop on the teach pendant"),
    ("emergency-stop", r"safety status 7 \(robot emergency stop\): release the emergency stop"),
    ("program-stopped", r"program not running: runtime state 1 \(stopped\): play the program running "
                        r"rtde_register_control\.script"),
    ("connection-closed", "connection closed by the robot: check the cable"),
    ("silence", r"no data package for 0\.\d+ s \(timeout 0.3 s\).*check the cable"),
])
def test_every_fault_raises_from_the_next_call_naming_it_and_what_to_do(kind, message):
    with RtdeRobot(KinematicArm(), faults=RtdeFaultPlan(kind, at=20)) as robot:
        arm = connect(robot, timeout=0.3)  # generous: a busy machine may stall a thread
        try:
            with pytest.raises(RtdeFault, match=message):
                deadline = time.monotonic() + 2.0
                while time.monotonic() < deadline:
                    arm.state()
                    arm.command_twist([0.01, 0, 0, 0, 0, 0])
                    time.sleep(0.002)
            with pytest.raises(RtdeFault, match=message):  # latched
                arm.command_pose([0.4, 0, 0.3, 0, 0, 0])
            arm.stop()  # never raises, not even on a closed connection
            wait_for(lambda: robot.holding)
            if kind != "connection-closed":
                wait_for(lambda: robot.mode == 0)  # stop() reached the robot
        finally:
            arm.close()
        arm.stop()  # closed: still no exception


def test_the_reduced_safety_mode_runs_on_and_is_counted():
    """Reduced mode (a safety plane crossed, a person near a collaborative cell) lowers the
    robot's limits and the program runs on: no fault, the commands still move the arm."""
    with RtdeRobot(KinematicArm(), faults=RtdeFaultPlan("reduced", at=10)) as robot:
        arm = connect(robot, timeout=0.5)
        try:
            wait_for(lambda: arm.safety_status == rtde.SAFETY_REDUCED)
            applied = robot.applied
            for _ in range(50):
                arm.state()
                arm.command_pose([0.41, -0.1, 0.3, 0.1, -0.2, 0.3])
                time.sleep(0.002)
            wait_for(lambda: robot.applied > applied)   # the program took the new commands up
            assert arm.stats["reduced"] > 0
        finally:
            arm.close()


def test_late_packages_are_counted():
    plan = RtdeFaultPlan(late=frozenset({30, 60}), late_delay=0.06)
    with RtdeRobot(KinematicArm(), faults=plan) as robot:
        arm = connect(robot, frequency=100.0, timeout=0.5)
        try:
            wait_for(lambda: arm.stats["received"] >= 80, 3.0)
            stats = arm.stats
            arm.state()  # late, not silent for the timeout: no fault
        finally:
            arm.close()
    # each delay makes one late arrival; a loaded machine may add a stray one
    assert 2 <= stats["late"] <= 4
    assert stats["skipped"] == 0  # the robot's own clock never skipped a period


def test_reconnect_after_a_fault():
    with RtdeRobot(KinematicArm(), faults=RtdeFaultPlan("protective-stop", at=10)) as robot:
        arm = connect(robot)
        try:
            wait_for(lambda: arm.fault is not None)
            with pytest.raises(RtdeFault, match="protective stop"):
                arm.state()
            with pytest.raises(RtdeFault, match="protective stop"):
                arm.start()  # still stopped: the new stream reports it at once
            robot.clear()  # the operator clears the stop on the teach pendant
            # a package the robot packed before the clear may still say stopped (a busy machine
            # lets the emulator's thread run late): an operator starts again, as here
            deadline = time.monotonic() + 5.0
            while True:
                try:
                    arm.start()
                    break
                except RtdeFault:
                    if time.monotonic() > deadline:
                        raise
            assert arm.stats["connects"] >= 2 and robot.connections >= 3
            before = robot.arm.commands
            arm.command_pose([0.45, 0.0, 0.25, 0.0, 0.1, 0.0])
            # each period that sees a fresh counter applies the command again: wait for one
            wait_for(lambda: robot.arm.commands > before)
            np.testing.assert_allclose(robot.arm.pose[:3], [0.45, 0.0, 0.25])
        finally:
            arm.close()


def test_robot_program_sets_the_offset():
    text = robot_program(30)
    assert "REGISTER_OFFSET = 30" in text and "REGISTER_OFFSET = 24" not in text
    for call in ("read_input_integer_register(REGISTER_OFFSET + 1)", "servoj(", "speedl(", "HOLD_AFTER = 3",
                 "write_output_integer_register(REGISTER_OFFSET, counter)"):
        assert call in text


def _data_package(robot, recipe_id=None, cut=0, pose=(0.4, 0, 0.3, 0, 0, 0)):
    """An output package of the client's recipe with the emulator's current values, its recipe id
    replaced and/or its last `cut` bytes left out (the header's size made to match)."""
    recipe = robot._outputs
    payload = recipe.pack([0.0, pose, (0,) * 6, 7, 1, 2, 0][:len(recipe.names)])[3:]
    if recipe_id is not None:
        payload = bytes([recipe_id]) + payload[1:]
    return rtde.encode(rtde.DATA_PACKAGE, payload[:len(payload) - cut])


@pytest.mark.parametrize("bad, message", [
    (lambda r: _data_package(r, recipe_id=7), "data package for recipe 7, expected 1"),
    (lambda r: _data_package(r, cut=8), r"data package of \d+ bytes for recipe 1 \(\d+ expected\)"),
    (lambda r: rtde.HEADER.pack(6, ord("Z")) + b"abc", "RTDE header with size 6 and type 90"),
    (lambda r: rtde.encode(rtde.TEXT_MESSAGE, b"\x09hi"), "truncated text message"),
    (lambda r: _data_package(r, pose=(0.4, 0, float("nan"), 0, 0, 0)),
     r"data package with a timestamp, TCP pose or TCP speed that is not finite \(pose \(0.4, 0.0, nan"),
])
def test_a_malformed_or_foreign_package_is_a_fault_naming_it_and_stop_still_holds(robot, bad, message):
    arm = connect(robot, timeout=0.5)
    try:
        wait_for(lambda: arm.stats["received"] >= 5)
        robot.send_raw(bad(robot))
        wait_for(lambda: arm.fault is not None)
        with pytest.raises(RtdeFault, match="reading stopped: ProtocolError: " + message):
            arm.state()
        assert arm.stats["malformed"] == 1
        with pytest.raises(RtdeFault, match=message):
            arm.command_twist([0.01, 0, 0, 0, 0, 0])
        arm.stop()
        wait_for(lambda: robot.holding and robot.mode == 0)
    finally:
        arm.close()


def test_a_program_not_playing_at_connect_says_to_play_it():
    with RtdeRobot(KinematicArm(), faults=RtdeFaultPlan("program-stopped", at=0)) as robot:
        with pytest.raises(RtdeFault, match="program not running.*play the program"):
            connect(robot)


def test_a_port_of_another_service_is_named_as_not_rtde():
    """The dashboard server (port 29999) greets with a line of text, not an RTDE answer."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        port = server.getsockname()[1]

        def greet():
            conn, _ = server.accept()
            with conn:
                conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
                time.sleep(1.0)

        thread = threading.Thread(target=greet, daemon=True)
        thread.start()
        with pytest.raises(DriverError, match="does not speak RTDE.*check the host and port .RTDE listens on 30004"):
            open_arm("ur-rtde", host="127.0.0.1", port=port)
        thread.join()


@pytest.mark.parametrize("left_over", [0, 1])
def test_a_program_of_another_register_offset_is_refused_before_the_arm_moves(left_over):
    """The program reads (and echoes) registers the driver does not write: the arm would never
    move, and the trial end only at a skill's timeout. An echo left by an earlier session that
    matches the first hold's counter does not pass for the program's."""
    with RtdeRobot(KinematicArm(), program_offset=30) as robot:
        robot.output_int_registers[24] = left_over
        with pytest.raises(RtdeFault, match=r"did not echo the command counter .*output_int_register_24 holds "
                                            r".*not rtde_register_control.script at register_offset=24"):
            connect(robot, connect_timeout=0.3)
        assert robot.applied == 0


def test_the_program_echoes_the_counter_it_read(robot):
    arm = connect(robot)
    try:
        arm.command_pose([0.41, -0.1, 0.3, 0.1, -0.2, 0.3])
        wait_for(lambda: robot.output_int_registers[24] == arm.stats["counter"])
    finally:
        arm.close()
