"""The simulated sensor and arm implement the driver interfaces on one shared world."""
import numpy as np
import pytest

from drivers import Arm, DriverError, ForceTorqueSensor, open_arm, open_sensor
from sim_drivers.backends import SimArm, SimSensor, open_sim
from sim_drivers.geometry import START_POSE
from sim_drivers.scenario import Scenario


def test_open_sim_shares_one_world_in_lockstep():
    sensor, arm, world = open_sim(scenario=Scenario(), seed=1, rate_hz=500)
    assert isinstance(sensor, ForceTorqueSensor) and isinstance(arm, Arm)
    assert sensor.world is world and arm.world is world
    sensor.start()
    s1 = sensor.read()
    state = arm.state()
    assert state.t == s1.t == pytest.approx(0.002)
    assert arm.state().t == state.t                       # state() does not advance
    s2 = sensor.read(timeout=0.01)
    assert (s1.seq, s2.seq) == (1, 2) and s2.t == pytest.approx(0.004)
    np.testing.assert_allclose(state.pose, START_POSE, atol=1e-9)
    assert sensor.full_scales.shape == (6,)
    assert sensor.stats["received"] == 2 and sensor.stats["dropped"] == 0


def test_arm_commands_move_the_tool_and_zero_tares():
    # a stiff, quiet structure: the arm then reaches its target to 0.1 mm
    sensor, arm, _ = open_sim(Scenario(vary=False, overrides={"mode_freq": 30.0, "mode_excitation": 0.0}),
                              seed=2)
    sensor.start()
    sample = sensor.read()
    assert np.max(np.abs(sample.wrench)) > 1.0            # bias and weight before the tare
    sensor.zero()
    assert np.max(np.abs(sensor.read().force)) < 0.3
    target = START_POSE + np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    arm.command_pose(target)
    for _ in range(200):
        sensor.read()
    assert arm.state().pose[2] == pytest.approx(target[2], abs=1e-4)
    arm.command_twist([0.0, 0.02, 0.0, 0.0, 0.0, 0.0])
    for _ in range(100):
        sensor.read()
    assert arm.state().twist[1] == pytest.approx(0.02, abs=1e-3)
    arm.stop()
    for _ in range(100):
        sensor.read()
    y = arm.state().pose[1]
    assert np.max(np.abs(arm.state().twist)) < 1e-3         # only the mount's light ringing left
    for _ in range(100):
        sensor.read()
    assert arm.state().pose[1] == pytest.approx(y, abs=2e-5)


def test_lifecycle_errors_are_clear():
    sensor, arm, _ = open_sim(seed=0)
    with pytest.raises(DriverError, match="before start"):
        sensor.read()
    sensor.start()
    with pytest.raises(ValueError, match="timeout"):
        sensor.read(timeout=-1)
    sensor.close()
    with pytest.raises(DriverError, match="after close"):
        sensor.read()
    arm.close()
    with pytest.raises(DriverError, match="after close"):
        arm.command_pose(START_POSE)
    with pytest.raises(ValueError, match="World"):
        SimSensor(object())


def test_registry_opens_the_sim_pair_on_one_world():
    sensor = open_sensor("sim", seed=3, rate_hz=200)
    arm = open_arm("sim", sensor=sensor)
    assert isinstance(sensor, SimSensor) and isinstance(arm, SimArm)
    assert arm.world is sensor.world
