"""The snap kit's own skills on synthetic observations: the insertion's snap test against the
arm's slow force swing, the one-sample hand-over and the long insertion of protocol 2."""
import math
from types import SimpleNamespace

import numpy as np

from fsm.observation import Observation
from fsm.snap import HandOver, RotateAndInsert, SnapGuard, SnapInsert

RATE = 200.0


def obs_at(k, push, pitch=0.0):
    t = k / RATE
    state = SimpleNamespace(pose=np.array([0.4, -0.15, 0.2, 0.0, pitch, 0.0]))
    return Observation(k, t, t, None, state, np.array([0.0, 0.0, push, 0, 0, 0]), "insert", "skill")


def first_done(skill, observations):
    skill.start(observations[0])
    for i, o in enumerate(observations):
        if skill.done(o):
            return i
    return None


def test_a_slow_swing_is_no_snap_a_sudden_drop_is():
    # a jam under a ringing arm: 30 to 50 N at 1.5 Hz, a 40 % fall from each peak in 0.3 s
    swing = [40.0 + 10.0 * math.sin(2 * math.pi * 1.5 * k / RATE) for k in range(600)]
    insert = SnapInsert(SnapGuard(), force=60.0, min_peak=20.0, drop=0.4)
    assert first_done(insert, [obs_at(k, f) for k, f in enumerate(swing)]) is None
    release = [25.0 + 0.02 * k for k in range(100)] + [7.0, 5.0, 20.0]   # the snap: one tick
    assert first_done(insert, [obs_at(k, f) for k, f in enumerate(release)]) == 100


def test_hand_over_is_done_on_its_first_tick():
    skill = HandOver("align")
    o = obs_at(0, 3.0, pitch=0.3)
    skill.start(o)
    assert skill.done(o) and np.array_equal(skill.setpoint(o).pose, o.state.pose)


def test_long_insert_rotates_before_it_looks_for_the_snap():
    skill = RotateAndInsert(SnapGuard(), rate=math.radians(3.0), press_force=8.0,
                            tolerance=math.radians(0.5), settle_s=0.5, force=60.0, min_peak=20.0,
                            drop=0.4)
    pitch0 = math.radians(16.75)
    skill.start(obs_at(0, 8.0, pitch0))
    # while it rotates a contact spike and its drop do not end it, and it presses lightly
    for k, f in enumerate([8.0] * 50 + [30.0, 8.0] + [8.0] * 50):
        o = obs_at(k, f, pitch0 - math.radians(3.0) * k / RATE)
        sp = skill.setpoint(o)
        assert not skill.done(o)
        assert sp.wrench[2] == 8.0 and not skill.pushing()
    assert sp.pose[4] < pitch0                                # the pitch target ramps down
    # upright and settled: it pushes for the snap and ends on the drop
    k0 = 1200
    for k in range(k0, k0 + 101):                            # 0.5 s upright
        skill.done(obs_at(k, 8.0, 0.0))
    assert skill.pushing()
    assert skill.setpoint(obs_at(k0 + 101, 10.0, 0.0)).wrench[2] == 60.0
    pushes = [26.0, 28.0, 30.0, 9.0]
    ends = [skill.done(obs_at(k0 + 102 + i, f, 0.0)) for i, f in enumerate(pushes)]
    assert ends == [False, False, False, True]
