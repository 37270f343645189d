"""The hybrid pose-force controller on a fake spring floor (see fake_world.py)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import (ForceLimitExceeded, ForceWatchdog, Gains, HybridController, Limits,
                         Setpoint, ToolLoad, matrix_to_rpy, rotation_matrix, rotation_vector,
                         rpy_to_matrix)
from fake_world import fake_rig

Z_FORCE = (False, False, True, False, False, False)


def run_force(world, sensor, arm, ctrl, target_n, seconds, pose=None):
    pose = world.pose.copy() if pose is None else pose
    sp = Setpoint(pose=pose, wrench=np.array([0, 0, target_n, 0, 0, 0.0]), force_axes=Z_FORCE)
    forces, cmds = [], []
    for _ in range(int(round(seconds / world.period_s))):
        s = sensor.read()
        cmd = ctrl.step(s, arm.state(), sp)
        ctrl.send(arm, cmd)
        forces.append(cmd.wrench[2])
        cmds.append(cmd)
    return np.array(forces), cmds


@given(st.floats(-3.0, 3.0), st.floats(-1.5, 1.5), st.floats(-3.0, 3.0))
@settings(max_examples=50, deadline=None)
def test_rpy_and_rotation_vector_round_trip(r, p, y):
    m = rpy_to_matrix(np.array([r, p, y]))
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.allclose(rpy_to_matrix(matrix_to_rpy(m)), m, atol=1e-9)
    assert np.allclose(rotation_matrix(rotation_vector(m)), m, atol=1e-6)


def test_force_step_settles_within_stated_time_and_overshoot():
    """A 10 N step onto a 20 kN/m floor with the default gains: settles within 2 % in under 0.4 s,
    overshoots by under 8 %."""
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.0, 0, 0, 0))
    ctrl = HybridController(limits=Limits(max_force_rate=1e6))  # no ramp: a true step
    ctrl.begin(sensor.read(), arm.state(), tare=True)
    f, _ = run_force(world, sensor, arm, ctrl, 10.0, 2.0)
    outside = np.nonzero(np.abs(f - 10.0) > 0.2)[0]
    settle_s = (outside[-1] + 1) * world.period_s
    overshoot = (f.max() - 10.0) / 10.0
    assert settle_s < 0.4, settle_s
    assert overshoot < 0.08, overshoot
    assert abs(f[-1] - 10.0) < 0.01  # the integral removes the steady-state error


def test_speed_saturates_in_free_space_and_integrator_does_not_wind_up():
    """Far above the floor the force error is large: the twist is clipped to max_speed and the
    integrator is held, so touching down does not overshoot much."""
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.004, 0, 0, 0))
    ctrl = HybridController(limits=Limits(max_speed=0.02, max_force_rate=1e6))
    ctrl.begin(sensor.read(), arm.state(), tare=True)
    f, cmds = run_force(world, sensor, arm, ctrl, 30.0, 1.0)
    free = cmds[:100]  # 2 mm of travel at 20 mm/s: still in the air
    assert all(c.saturated for c in free)
    assert all(abs(np.linalg.norm(c.twist[:3]) - 0.02) < 1e-9 for c in free)
    assert f.max() < 30.0 * 1.3, f.max()
    assert abs(f[-1] - 30.0) < 0.1


def test_pose_axes_track_target_including_rotation():
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.05, 0, 0, 0))
    ctrl = HybridController()
    ctrl.begin(sensor.read(), arm.state())
    goal = np.array([0.01, -0.005, 0.04, 0.05, -0.2, 0.1])
    for _ in range(1500):
        s = sensor.read()
        ctrl.send(arm, ctrl.step(s, arm.state(), Setpoint(pose=goal)))
    assert np.allclose(world.pose, goal, atol=1e-4)


def test_wrench_setpoint_is_ramped_and_clipped():
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.0, 0, 0, 0))
    ctrl = HybridController(limits=Limits(max_force=25.0, max_force_rate=100.0))
    ctrl.begin(sensor.read(), arm.state(), tare=True)
    _, cmds = run_force(world, sensor, arm, ctrl, 60.0, 0.5)
    ramp = np.array([c.wrench_target[2] for c in cmds])
    assert np.all(np.diff(ramp) <= 100.0 * world.period_s + 1e-12)
    assert ramp[-1] == pytest.approx(25.0)
    assert ramp[49] == pytest.approx(5.0, abs=0.15)


def test_watchdog_trips_after_consecutive_excess_and_ignores_a_spike():
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.01, 0, 0, 0))
    ctrl = HybridController(watchdog=ForceWatchdog(max_force=50.0, samples=3))
    ctrl.begin(sensor.read(), arm.state(), tare=True)
    hold = Setpoint(pose=world.pose.copy())
    world.extra_force[:] = (0, 80.0, 0)
    ctrl.step(sensor.read(), arm.state(), hold)  # one spike
    world.extra_force[:] = 0
    ctrl.step(sensor.read(), arm.state(), hold)
    world.extra_force[:] = (0, 80.0, 0)
    ctrl.step(sensor.read(), arm.state(), hold)
    ctrl.step(sensor.read(), arm.state(), hold)
    with pytest.raises(ForceLimitExceeded, match=r"\|F\| = 80.0 N \(limit 50 N\)"):
        ctrl.step(sensor.read(), arm.state(), hold)


def test_gravity_compensation_keeps_contact_zero_across_orientations():
    world, sensor, arm = fake_rig(tool_mass=1.2, offset=(0.5, -0.3, 2.0, 0.01, 0.02, -0.01),
                                  start_pose=(0, 0, 0.1, 0, 0, 0))
    ctrl = HybridController(tool=ToolLoad(mass=1.2))
    ctrl.begin(sensor.read(), arm.state(), tare=True)
    world.pose[3:] = (0.3, -0.4, 1.0)
    world.target = world.pose.copy()
    w = ctrl.contact_wrench(sensor.read(), arm.state())
    assert np.allclose(w, 0.0, atol=1e-9)
    raw_change = np.linalg.norm(world.reading()[:3] - world.offset[:3] - (0, 0, -1.2 * 9.81))
    assert raw_change > 1.0  # the orientation did change what the sensor reads


def test_gravity_torque_of_an_offset_centre_of_mass_matches_a_hand_computation():
    """A 1.5 kg tool with its centre of mass at c = (0.02, -0.01, 0.05) m in the sensor frame,
    the tool rolled by +90 deg about x. By hand: R = Rx(90) maps sensor y to base z, so the weight
    (0, 0, -m g) in the base is (0, -m g, 0) in the sensor frame, and its torque about the sensor is
    c x F = (-c_z F_y, 0, c_x F_y) = (0.05 m g, 0, -0.02 m g) = (0.735750, 0, -0.294300) N m."""
    from drivers import WrenchSample
    from drivers.interfaces import ArmState

    mg = 1.5 * 9.81
    tool = ToolLoad(mass=1.5, com=(0.02, -0.01, 0.05))
    rolled = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    np.testing.assert_allclose(rpy_to_matrix(np.array([np.pi / 2, 0, 0])), rolled, atol=1e-15)
    np.testing.assert_allclose(tool.wrench(rolled), [0, -mg, 0, 0.735750, 0, -0.294300], atol=1e-12)
    # the controller: tared level (weight along sensor -z, torque c x (0, 0, -m g)), then rolled
    # with a known contact added in the sensor frame; it must return that contact, in the base
    offset = np.array([0.5, -0.3, 2.0, 0.01, 0.02, -0.01])
    level = np.array([0, 0, -mg, -0.01 * -mg, -0.02 * -mg, 0])  # (c_y F_z, -c_x F_z, 0)
    ctrl = HybridController(tool=tool)
    ctrl.begin(WrenchSample.from_wrench(0.0, offset + level, seq=0), ArmState(0.0, np.zeros(6)), tare=True)
    contact = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    raw = offset + np.array([0, -mg, 0, 0.735750, 0, -0.294300]) + contact
    measured = ctrl.contact_wrench(WrenchSample.from_wrench(0.1, raw, seq=1),
                                   ArmState(0.1, np.array([0, 0, 0, np.pi / 2, 0, 0])))
    np.testing.assert_allclose(measured, [1.0, -3.0, 2.0, 0.1, -0.3, 0.2], atol=1e-9)


@pytest.mark.parametrize("kwargs, field", [({"max_speed": -1.0}, "Limits.max_speed"),
                                           ({"max_force_rate": float("nan")}, "Limits.max_force_rate")])
def test_bad_limits_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Limits(**kwargs)


def test_bad_gains_and_tool_name_the_field():
    with pytest.raises(ValueError, match="Gains.force_p"):
        Gains(force_p=-0.1)
    with pytest.raises(ValueError, match="ToolLoad.mass"):
        ToolLoad(mass=-1)
    with pytest.raises(ValueError, match="output"):
        HybridController(output="torque")


def test_a_push_speed_bounds_the_push_alone_and_leaves_a_compliant_side_its_speed():
    """Pushing down with 60 N asked and 0 N felt, and 5 N felt sideways on a force-controlled
    side: push_speed clips the descent to 4 mm/s and the side moves at its own 5 mm/s
    (force_p x 5 N); max_speed would scale both down together, the side to a crawl."""
    from controllers.kernels import hybrid_step
    pose = np.zeros(6)
    wrench = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    gains = np.array([20.0, 10.0, 1e-3, 0.0, 0.05, 0.2])
    limits = Limits().as_array()

    def twist(max_speed, push_speed):
        ramp = np.array([0.0, 0.0, 60.0, 0.0, 0.0, 0.0])   # the ramp already at the target
        _, tw, _, saturated = hybrid_step(pose, pose, 1.0, pose, wrench, np.eye(3),
                                          np.array([True, True, True, False, False, False]),
                                          ramp.copy(), ramp, False, np.zeros(6), gains, limits,
                                          max_speed, push_speed, 0.001)
        return tw[:3], saturated

    side, saturated = twist(max_speed=0.05, push_speed=0.004)
    assert saturated
    assert side == pytest.approx([5e-3, 0.0, -0.004], abs=1e-12)
    scaled, _ = twist(max_speed=0.004, push_speed=0.0)
    assert np.linalg.norm(scaled) == pytest.approx(0.004)
    assert scaled[0] < 0.5e-3


_FIRST_TICK = """
import numpy as np
from controllers import HybridController, Setpoint, rpy_to_matrix
from controllers.kernels import contact_wrench_base, hybrid_step
from drivers.interfaces import ArmState, WrenchSample
kernels = (contact_wrench_base, hybrid_step, rpy_to_matrix)
ctrl = HybridController()
before = [len(k.signatures) for k in kernels]
sample = WrenchSample.from_wrench(0.0, [0.1, 0.2, 5.0, 0.0, 0.01, 0.0], 0)
state = ArmState(0.0, np.array([0.4, -0.15, 0.25, 0.0, 0.39, 0.0]))
wrench = ctrl.contact_wrench(sample, state)
ctrl.begin(sample, state, tare=True)
ctrl.step(sample, state, Setpoint(pose=state.pose.copy(), wrench=np.zeros(6),
                                  force_axes=(False, False, True, False, False, False)), wrench)
after = [len(k.signatures) for k in kernels]
assert all(before) and after == before, (before, after)
"""


def test_a_new_controller_has_its_kernels_ready_for_the_first_tick():
    """Compiling the kernels at the first tick (seconds without numba's cache) stalled a trial's
    first tick while a streaming sensor's queue overflowed and the skills' clock ran ahead: in a
    fresh interpreter, constructing the controller leaves nothing to compile for a tick."""
    import subprocess
    import sys
    done = subprocess.run([sys.executable, "-c", _FIRST_TICK], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
