"""The executor through both protocols: the wrench from the JR3 CAN emulator on a virtual bus,
the arm through the ur-rtde driver and the RTDE robot emulator, both on the fake spring floor.
Every RTDE fault ends the trial failed, with the arm stopped and the cause recorded."""
import itertools

import pytest

from drivers import open_arm, open_sensor
from fake_world import FakeArm, FakeWorld
from fsm import Plugin, run_trial
from fsm_helpers import floor_task
from introspection.datasets import read_trial, trial_recorder
from sim_drivers.jr3_can_node import Jr3CanNode
from sim_drivers.rtde_emulator import RtdeFaultPlan, RtdeRobot

_channels = itertools.count()


class AdvanceWorld(Plugin):
    """Advances the fake world one period per executor tick, so that a busy machine stalling the
    loop stalls the world with it (the commands still go through RTDE and its emulator)."""

    def __init__(self, world):
        self.world = world

    def on_tick(self, obs):
        self.world.advance()


def run_floor(tmp_path, faults=None, hold_s=0.2, timeout=0.3):
    """One floor-press trial over JR3 CAN + RTDE; returns (result, robot emulator, world).
    timeout: the arm driver's, for a data package (a loaded machine can stall the emulator's
    thread past 0.3 s, which is then the fault the driver reports)."""
    # a softer floor than the lockstep tests': the force loop closes through RTDE's delay here
    world = FakeWorld(stiffness=5000.0, start_pose=(0, 0, 0.004, 0, 0, 0))
    world.reading()  # compile the numba kernels now, not in an emulator's thread
    channel = f"ur-e2e-{next(_channels)}"
    source = lambda t: (world.reading()[:3], world.reading()[3:])
    with Jr3CanNode(source, channel=channel, node_id=1), \
            RtdeRobot(FakeArm(world), faults=faults) as robot:
        sensor = open_sensor("jr3-can", interface="virtual", channel=channel, node_id=1, period_us=1000)
        arm = open_arm("ur-rtde", host="127.0.0.1", port=robot.address[1], timeout=timeout)
        try:
            res = run_trial(sensor, arm, floor_task(hold_s=hold_s), plugins=[AdvanceWorld(world)],
                            recorder=trial_recorder(tmp_path / "t"), read_timeout=0.5)
        finally:
            sensor.close()
            arm.close()
        assert robot.error is None
    return res, robot, world


def test_floor_press_succeeds_through_both_protocols(tmp_path):
    res, robot, world = run_floor(tmp_path)
    assert res.outcome == "success", res.reason
    assert [s[0] for s in res.skills] == ["approach", "press"]
    assert abs(world.contact_force_base()[2] - 8.0) < 1.0
    assert robot.applied > 100 and robot.mode == 0  # the robot moved; close() left it holding


@pytest.mark.parametrize("kind, cause", [
    ("protective-stop", "protective stop"),
    ("emergency-stop", "robot emergency stop"),
    ("program-stopped", "program not running"),
    ("connection-closed", "connection closed by the robot"),
    ("silence", "no data package for"),
])
def test_every_rtde_fault_fails_the_trial_with_the_arm_stopped(tmp_path, kind, cause):
    # the silence is found by the timeout; the other faults must be named whatever the load
    res, robot, world = run_floor(tmp_path, RtdeFaultPlan(kind, at=200), hold_s=3.0,
                                  timeout=0.3 if kind == "silence" else 2.0)
    assert res.outcome == "failure"
    assert res.reason.startswith("driver error: ur-rtde") and cause in res.reason
    assert res.duration_s < 1.0  # the fault came 0.4 s into the stream (silence: + 0.3 s timeout)
    # holding, and stopped if it moved at all (a busy machine may start the trial late)
    assert robot.holding and (world.stopped or robot.applied == 0)
    if kind != "connection-closed":
        assert robot.mode == 0  # the executor's stop() reached the robot
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "failure" and cause in trial.meta["failure_reason"]
