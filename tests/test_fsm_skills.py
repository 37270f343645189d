"""The skills' completion tests on synthetic observations."""
from types import SimpleNamespace

import numpy as np
import pytest

from fsm import HoldForce, PushUntilSnap, RotateInContact
from fsm.observation import Observation


def obs_at(t, push=0.0, pose=(0, 0, 0.2, 0, 0.0, 0), torque=(0, 0, 0)):
    wrench = np.array([0.0, 0.0, push, *torque])
    state = SimpleNamespace(pose=np.array(pose, float))
    return Observation(int(t * 200), t, t, None, state, wrench, "s", "skill")


def run_until_done(skill, observations):
    skill.start(observations[0])
    for i, o in enumerate(observations):
        if skill.done(o):
            return i
    return None


def test_push_until_snap_ends_on_the_force_drop_after_the_peak():
    profile = [5, 10, 18, 26, 33, 31, 25, 19, 12, 20, 30]  # rises, snaps (drops), then seats
    skill = PushUntilSnap("insert", force=60.0, min_peak=15.0, drop=0.4)
    i = run_until_done(skill, [obs_at(k * 0.005, f) for k, f in enumerate(profile)])
    assert i == 7 and skill.peak == 33  # 19 N <= 0.6 * 33 N
    # below the minimum peak a drop is noise, not a snap
    low = PushUntilSnap("insert", force=60.0, min_peak=15.0, drop=0.4)
    assert run_until_done(low, [obs_at(k * 0.005, f) for k, f in enumerate([5, 12, 6, 12, 5])]) is None


def test_hold_force_needs_the_force_in_band_for_the_whole_hold():
    skill = HoldForce("mate", force=25.0, tolerance=3.0, hold_s=0.5)
    forces = [25.0] * 60 + [20.0] + [25.5] * 120  # leaves the band once at 0.3 s
    i = run_until_done(skill, [obs_at(k * 0.005, f) for k, f in enumerate(forces)])
    assert i == 61 + 100  # 0.5 s after coming back into the band


def test_rotate_in_contact_ends_at_the_angle_after_settling():
    skill = RotateInContact("align", 0.0, angle_index=4, rate=0.2, tolerance=0.01, settle_s=0.1 - 1e-9)  # (float sums of 0.005)
    pitch = np.maximum(0.3 - 0.2 * np.arange(400) * 0.005, 0.0)
    obs = [obs_at(k * 0.005, 8.0, (0, 0, 0.2, 0, p, 0)) for k, p in enumerate(pitch)]
    i = run_until_done(skill, obs)
    reached = int(np.argmax(pitch <= 0.01))
    assert i == reached + 20
    # the set-point turns at `rate` towards the target and presses along the task frame's z
    sp = skill.setpoint(obs[50])
    assert sp.pose[4] == pytest.approx(0.3 - 0.2 * 0.25) and sp.force_axes[2]
    assert sp.wrench[2] == 5.0 and np.allclose(sp.frame[:, 2], (0, 0, 1))
