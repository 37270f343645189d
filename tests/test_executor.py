"""The executor end to end on the fake spring floor: recording, recovery, failures, crash."""
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from controllers import ForceWatchdog, HybridController, Setpoint
from drivers import WrenchSample
from fsm import IntrospectionPlugin, Plugin, RecoveryRegistry, Skill, Task, run_trial
from fsm_helpers import FakeIntrospector, RaisingPlugin, floor_task
from fake_world import FakeArm, FakeSensor, FakeWorld, fake_rig
from introspection.datasets import read_trial, trial_recorder

START = (0, 0, 0.004, 0, 0, 0)


def test_nominal_trial_succeeds_and_recording_matches_result(tmp_path):
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05)
    intro = FakeIntrospector()
    plugin = IntrospectionPlugin(intro)
    res = run_trial(sensor, arm, floor_task(), plugins=[plugin],
                    recorder=trial_recorder(tmp_path / "t"),
                    meta={"seed": 0})
    assert res.outcome == "success" and res.reason is None and res.final_state == "success"
    assert [s[0] for s in res.skills] == ["approach", "press"]
    assert intro.resets == ["approach", "press"]
    assert abs(world.contact_force_base()[2] - 8.0) < 0.5
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "success"
    assert [(s.name, s.start, s.end) for s in trial.skills] == [tuple(s) for s in res.skills]
    assert len(trial.t) == res.ticks == len(res.tick_us) == res.skills[-1][2]
    assert trial.meta["seed"] == 0 and trial.meta["task"] == "floor_press"
    assert np.all(np.isfinite(res.tick_us)) and res.tick_percentile_us(99) > 0


def test_anomaly_runs_default_recovery_and_retries_the_skill(tmp_path):
    world, sensor, arm = fake_rig(start_pose=START)
    intro = FakeIntrospector(skill="press", anomalous_calls=(20,))
    res = run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(intro)],
                    recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "success"
    assert [s[0] for s in res.skills] == ["approach", "press", "recovering", "press"]
    assert res.anomalies == 1 and res.recoveries == 1
    assert [e["event"] for e in res.events] == ["done", "anomaly", "recovered", "done"]
    assert res.events[1]["recovery"] == "back_off_and_retry"   # the recovery its skill and kind chose
    assert intro.resets == ["approach", "press", "press"]
    trial = read_trial(tmp_path / "t")
    assert [s.name for s in trial.skills] == ["approach", "press", "recovering", "press"]
    # the recovery lifted the tool off the floor before going back to the start of "press"
    rec = trial.skills[2]
    z = trial.pose[rec.start:rec.end, 2]
    assert z.max() > trial.pose[rec.start, 2] + 0.004


def test_retries_exhausted_fail_safe_with_arm_stopped():
    world, sensor, arm = fake_rig(start_pose=START)
    intro = FakeIntrospector(skill="press", anomalous_calls=tuple(range(0, 100000, 10)))
    res = run_trial(sensor, arm, floor_task(max_retries=1), plugins=[IntrospectionPlugin(intro)])
    assert res.outcome == "failure" and res.final_state == "failure"
    assert "persisted after 1 recoveries" in res.reason
    assert res.anomalies == 2 and res.recoveries == 1
    anomalies = [e for e in res.events if e["event"] == "anomaly"]
    assert "recovery" in anomalies[0] and "recovery" not in anomalies[1]   # the second ran none
    assert world.stopped


def test_exception_in_recovery_hook_fails_safe_and_is_recorded(tmp_path):
    world, sensor, arm = fake_rig(start_pose=START)
    registry = RecoveryRegistry()

    @registry.register(skill="press")
    def broken(ctx):
        yield from ctx.hold(0.01)
        raise KeyError("gripper")

    intro = FakeIntrospector(skill="press", anomalous_calls=(3,))
    res = run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(intro)],
                    recoveries=registry, recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure"
    assert res.reason == "exception in recovery broken of press: KeyError: 'gripper'"
    assert world.stopped
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "failure" and trial.meta["failure_reason"] == res.reason
    assert trial.skills[-1].name == "recovering"
    assert trial.meta["events"][-1]["event"] == "failed"


@pytest.mark.parametrize("result, reason", [
    (False, "recovery wiggle of press gave up"),
    (42, "recovery wiggle of press returned 42: not True, False, None or a skill of"),
])
def test_a_recovery_that_gives_up_or_returns_nonsense_fails_safe_naming_it(result, reason):
    world, sensor, arm = fake_rig(start_pose=START)
    registry = RecoveryRegistry()

    @registry.register(skill="press")
    def wiggle(ctx):
        yield from ctx.hold(0.01)
        return result

    intro = FakeIntrospector(skill="press", anomalous_calls=(3,))
    res = run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(intro)], recoveries=registry)
    assert res.outcome == "failure" and res.reason.startswith(reason)
    assert world.stopped


def test_a_skill_whose_start_skips_skill_start_fails_safe_at_its_recovery_naming_it(tmp_path):
    class Hover(Skill):
        name = "hover"

        def start(self, obs):
            self.pose = obs.state.pose.copy()   # Skill.start(obs) not called: no start_pose

        def setpoint(self, obs):
            return Setpoint(pose=self.pose)

        def done(self, obs):
            return obs.t_skill >= 1.0

    task = Task("hover", [Hover()])
    world, sensor, arm = fake_rig(start_pose=START)
    intro = FakeIntrospector(skill="hover", anomalous_calls=(3,))
    res = run_trial(sensor, arm, task, plugins=[IntrospectionPlugin(intro)],
                    recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure" and world.stopped
    assert res.reason == ("skill hover has no start_pose to recover to: its start(obs) must call "
                          "Skill.start(obs) (super().start(obs))")
    assert read_trial(tmp_path / "t").meta["failure_reason"] == res.reason


def test_a_recovery_for_a_skill_the_task_does_not_have_is_refused_before_the_trial_starts():
    world, sensor, arm = fake_rig(start_pose=START)
    registry = RecoveryRegistry()

    @registry.register(skill="pres", kind="wedged")
    def lift(ctx):
        return True

    with pytest.raises(ValueError, match=r"^recovery lift is registered for skill 'pres', which task 'floor_press' "
                                         r"does not have \(its skills: approach, press\)$"):
        run_trial(sensor, arm, floor_task(), recoveries=registry)
    assert world.t == 0.0


def test_a_plugin_made_for_another_tick_rate_is_refused_before_the_arm_moves():
    """An introspector of a 200 Hz library in a 1 kHz loop counted five frames for one: every
    approach ran over its overtime, and the trial failed after three recoveries."""
    world, sensor, arm = fake_rig(start_pose=START)
    intro = FakeIntrospector()
    intro.rate_hz = 200.0
    with pytest.raises(ValueError, match=r"^plugin IntrospectionPlugin is made for ticks at 200 Hz, the trial runs "
                                         r"at 1000 Hz: run the trial at 200 Hz, or give it a plugin made for 1000 Hz"):
        run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(intro)], rate_hz=1000.0)
    assert world.t == 0.0
    intro.rate_hz = 1000.0
    assert run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(intro)], rate_hz=1000.0).outcome == "success"


@pytest.mark.parametrize("step, why", [
    (5, "recovery wobble of press gave 5 where a controllers.Setpoint goes; the arm is stopped instead"),
    (Setpoint(pose=np.full(6, np.nan)), "recovery wobble of press gave a Setpoint whose pose is not finite "
                                        "([nan, nan, nan, nan, nan, nan]); the arm is stopped instead"),
])
def test_a_recovery_that_yields_no_usable_setpoint_fails_safe_before_it_is_sent(tmp_path, step, why):
    """It raised an AttributeError from inside the controller, or sent the arm a NaN pose (the
    next sample then read NaN, reported as a driver error)."""
    world, sensor, arm = fake_rig(start_pose=START)
    registry = RecoveryRegistry()

    @registry.register(skill="press")
    def wobble(ctx):
        yield step
        return True

    intro = FakeIntrospector(skill="press", anomalous_calls=(20,))
    res = run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(intro)], recoveries=registry,
                    recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure" and res.reason == why and world.stopped
    assert np.isfinite(world.pose).all()
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "failure" and len(trial.t) == res.ticks


def test_a_skill_whose_setpoint_is_no_setpoint_fails_safe_naming_it():
    world, sensor, arm = fake_rig(start_pose=START)
    task = floor_task()
    task.skills[0].setpoint = lambda obs: None
    res = run_trial(sensor, arm, task)
    assert res.outcome == "failure" and world.stopped and world.commands == 0
    assert res.reason == "approach.setpoint gave None where a controllers.Setpoint goes; the arm is stopped instead"


def test_exception_in_a_plugin_names_it():
    world, sensor, arm = fake_rig(start_pose=START)
    res = run_trial(sensor, arm, floor_task(), plugins=[RaisingPlugin(at_tick=50)])
    assert res.outcome == "failure" and world.stopped
    assert res.reason == "exception in plugin RaisingPlugin.on_tick: ZeroDivisionError: boom"
    assert res.ticks == 50


class _Columns(Plugin):
    """Records `columns`: `values` until tick `from_tick`, then what `late()` returns."""

    def __init__(self, columns, values, late=None, from_tick=0):
        self.columns, self._values, self._late, self._from, self._tick = columns, values, late, from_tick, 0

    def on_tick(self, obs):
        self._tick = obs.index

    def values(self):
        return self._late() if self._late is not None and self._tick >= self._from else self._values


def test_plugin_values_as_a_dict_beside_another_plugins_are_recorded_by_column(tmp_path):
    world, sensor, arm = fake_rig(start_pose=START)
    plugins = [_Columns(("a", "b"), {"b": 2.0, "a": 1.0}), _Columns(("c",), (3.0,))]
    res = run_trial(sensor, arm, floor_task(), plugins=plugins, recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "success"
    trial = read_trial(tmp_path / "t")
    assert [trial.extra[c][0] for c in "abc"] == [1.0, 2.0, 3.0]


def _boom():
    raise ZeroDivisionError("boom")


@pytest.mark.parametrize("late, why", [
    (lambda: (1.0, 2.0, 3.0),
     "plugin _Columns.values() returned 3 values for its 2 columns ('a', 'b'): one value per column"),
    (lambda: None, "plugin _Columns.values() returned None for its 2 columns ('a', 'b'): one value per column"),
    (_boom, "exception in plugin _Columns.values: ZeroDivisionError: boom"),
])
def test_plugin_values_that_do_not_fit_its_columns_fail_safe_naming_it(tmp_path, late, why):
    world, sensor, arm = fake_rig(start_pose=START)
    plugins = [_Columns(("a", "b"), (1.0, 2.0), late=late, from_tick=50), _Columns(("c",), (3.0,))]
    res = run_trial(sensor, arm, floor_task(), plugins=plugins, recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure" and world.stopped
    assert res.reason == why
    trial = read_trial(tmp_path / "t")   # the ticks before it are kept
    assert trial.outcome == "failure" and len(trial.t) == 50


def test_sensor_falling_silent_mid_trial_fails_safe(tmp_path):
    world, sensor, arm = fake_rig(start_pose=START, silent_after=140)
    res = run_trial(sensor, arm, floor_task(), recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure" and res.reason.startswith("sensor timeout: ")
    assert world.stopped and res.ticks == 120  # 20 reads went to settling after the tare
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "failure" and len(trial.t) == 120
    assert "sensor timeout" in trial.meta["failure_reason"]


def test_force_watchdog_fails_safe_with_reason():
    world, sensor, arm = fake_rig(start_pose=START)
    ctrl = HybridController(watchdog=ForceWatchdog(max_force=30.0))
    task = floor_task()

    class Shove(RaisingPlugin):
        def on_tick(self, obs):
            if obs.index == self.at_tick:
                world.extra_force[:] = (40.0, 0, 0)

    res = run_trial(sensor, arm, task, plugins=[Shove(at_tick=150)], controller=ctrl)
    assert res.outcome == "failure" and world.stopped
    assert res.reason.startswith("force watchdog") and "limit 30 N" in res.reason
    assert res.ticks == 153  # three samples over the limit


class NanAtRead(FakeSensor):
    """The fake sensor, reporting `value` in `channel` on its `at`-th read (a dropped frame some
    drivers report as NaN)."""

    def __init__(self, world, at, value=np.nan, channel=2):
        super().__init__(world)
        self.at, self.value, self.channel = at, value, channel

    def read(self, timeout=0.1):
        sample = super().read(timeout)
        if self.reads != self.at:
            return sample
        wrench = np.array(sample.wrench)
        wrench[self.channel] = self.value
        return WrenchSample.from_wrench(sample.t, wrench, sample.seq)


class ArmWatch(FakeArm):
    def __init__(self, world):
        super().__init__(world)
        self.poses = []

    def command_pose(self, pose):
        self.poses.append(np.array(pose, float))
        super().command_pose(pose)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_sample_that_is_not_finite_stops_the_arm_names_the_channel_and_is_not_recorded(tmp_path, value):
    """Mid-press, a force-controlled skill: the controller would integrate the NaN into every
    command after it."""
    world = FakeWorld(start_pose=START)
    sensor, arm = NanAtRead(world, at=320, value=value), ArmWatch(world)
    res = run_trial(sensor, arm, floor_task(hold_s=1.0), recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure" and world.stopped
    assert res.reason == f"driver error: sensor sample 320 holds fz = {value}: no measurement to control from"
    assert [s[0] for s in res.skills] == ["approach", "press"]
    assert all(np.isfinite(p).all() for p in arm.poses)
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "failure" and len(trial.t) == res.ticks == 299   # 20 reads settled the tare
    assert np.isfinite(trial.wrench).all() and trial.meta["failure_reason"] == res.reason


def test_an_arm_state_that_is_not_finite_stops_the_arm_naming_the_axis():
    world = FakeWorld(start_pose=START)

    class LostPose(ArmWatch):
        def state(self):
            state = super().state()
            if len(self.poses) == 250:
                state.pose[4] = np.nan
            return state

    arm = LostPose(world)
    res = run_trial(FakeSensor(world), arm, floor_task(hold_s=1.0))
    assert res.outcome == "failure" and world.stopped and res.ticks == 250
    assert res.reason == "driver error: arm state holds pitch = nan: no measured pose to control from"
    assert all(np.isfinite(p).all() for p in arm.poses)


def test_skill_timeout_fails():
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.2, 0, 0, 0))  # the floor is out of reach
    res = run_trial(sensor, arm, floor_task())
    assert res.outcome == "failure" and "approach not done within 5.0 s" in res.reason


CRASH = textwrap.dedent("""
    import os, sys
    sys.path[:0] = [{tests!r}, {root!r}]
    from fake_world import fake_rig
    from fsm import Plugin, run_trial
    from introspection.datasets import trial_recorder
    from fsm_helpers import floor_task

    class Crash(Plugin):
        def on_tick(self, obs):
            if obs.index == 400:
                os._exit(3)  # dies like a killed process: no cleanup, no finally

    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.004, 0, 0, 0))
    run_trial(sensor, arm, floor_task(hold_s=5.0), plugins=[Crash()], recorder=trial_recorder({out!r}))
""")


def test_crash_mid_trial_leaves_a_readable_recording(tmp_path):
    tests = Path(__file__).resolve().parent
    code = CRASH.format(tests=str(tests), root=str(tests.parent), out=str(tmp_path / "t"))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 3, proc.stderr
    trial = read_trial(tmp_path / "t")
    assert trial.outcome == "aborted" and trial.meta["finished"] is False
    assert [s.name for s in trial.skills] == ["approach", "press"]
    assert 390 <= len(trial.t) <= 400  # at most the last 10 ms of rows is lost
    assert trial.skills[-1].end == len(trial.t)


def test_one_introspection_plugin_over_two_trials_keeps_only_the_latest_trials_alarms_and_history():
    intro = FakeIntrospector(skill="press", anomalous_calls=(20,))   # calls count over both trials
    plugin = IntrospectionPlugin(intro, keep_history=True)
    first = run_trial(*fake_rig(start_pose=START)[1:], floor_task(), plugins=[plugin])
    assert first.anomalies == 1 and len(plugin.alarms) == 1
    second = run_trial(*fake_rig(start_pose=START)[1:], floor_task(), plugins=[plugin])
    assert second.outcome == "success" and second.anomalies == 0
    assert plugin.alarms == []
    skill_ticks = sum(end - start for name, start, end in second.skills if name != "recovering")
    assert len(plugin.history) == skill_ticks and plugin.history[0][0] == 0.0
