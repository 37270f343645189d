"""The executor with the real Introspector and learned anomaly kinds on the fake spring floor:
the kind a small library learned from labelled recordings picks the recovery, and a kind it never
met stops the arm safely with the reason logged."""
import numpy as np
import pytest

from fsm import GuardedMove, HoldForce, IntrospectionPlugin, Plugin, RecoveryRegistry, Task, run_trial
from fake_world import fake_rig
from introspection import Introspector, SkillLibrary, TrainingSettings, Verdict
from introspection.commands.telemetry_plugin import TelemetryPlugin
from introspection.datasets import load_trials, read_trial, trial_recorder

START = (0, 0, 0.004, 0, 0, 0)
SETTINGS = TrainingSettings(sweeps=30, folds=2, truncation=6, scoring_samples=2)
PUSH_AT_S = 0.3     # into the press


def press_task():
    return Task("floor_press", [
        GuardedMove("approach", direction=(0, 0, -1), speed=0.02, contact_force=2.0, max_travel=0.05,
                    timeout_s=5.0),
        HoldForce("press", force=8.0, tolerance=0.5, hold_s=1.0, timeout_s=5.0),
    ], max_retries=2)


class Push(Plugin):
    """Pushes the tool in the first press, PUSH_AT_S into it: a 60 ms half-sine of `force` N
    along `axis` (0: x, 1: y). Notes the onset on the trial's clock."""

    def __init__(self, world, axis, force=6.0):
        self.world, self.axis, self.force = world, axis, force
        self.onset = None
        self._done = False

    def on_skill_start(self, skill, obs):
        self._done = self._done or self.onset is not None

    def on_tick(self, obs):
        self.world.extra_force = np.zeros(3)
        if obs.phase == "skill" and obs.skill == "press" and not self._done and obs.t_skill >= PUSH_AT_S:
            if self.onset is None:
                self.onset = obs.t
            phase = (obs.t - self.onset) / 0.06
            if phase <= 1.0:
                self.world.extra_force[self.axis] = self.force * np.sin(np.pi * phase)
        return None


def record(path, seed, push_axis=None):
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05, seed=seed)
    plugins = [] if push_axis is None else [Push(world, push_axis)]
    truth = None if push_axis is None else (lambda t0: {"anomaly": ("push", plugins[0].onset)})
    res = run_trial(sensor, arm, press_task(), plugins=plugins, recorder=trial_recorder(path), ground_truth=truth)
    assert res.outcome == "success"


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    root = tmp_path_factory.mktemp("kinds")
    for seed in range(5):
        record(root / "nominal" / f"{seed}", seed)
    for seed in range(4):
        record(root / "push" / f"{seed}", 100 + seed, push_axis=0)
    lib = SkillLibrary.train(load_trials(root / "nominal"), "shdp-var1-wrench", SETTINGS, progress=False)
    labelled = load_trials(root / "push")
    assert all(t.anomaly["kind"] == "push" and t.anomaly["onset_s"] > 0 for t in labelled)
    lib.add_anomaly_kind("push", labelled)
    return lib


def run_with(library, seed, push_axis, registry, tmp_path):
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05, seed=seed)
    plugin = IntrospectionPlugin(Introspector(library))
    res = run_trial(sensor, arm, press_task(), plugins=[Push(world, push_axis), plugin],
                    recoveries=registry, recorder=trial_recorder(tmp_path / "t"))
    return res, plugin, world


def test_a_learned_kind_picks_its_recovery(library, tmp_path):
    registry = RecoveryRegistry()
    seen = {}

    @registry.register(kind="push")
    def lift_and_restart(ctx):
        seen.update(skill=ctx.skill.name, kind=ctx.kind, attempt=ctx.attempt, verdict=ctx.verdict,
                    events=[e["event"] for e in ctx.log.events])
        goal = ctx.obs.state.pose.copy()
        goal[2] += 0.004
        yield from ctx.move_to(goal, speed=0.02)
        return "approach"

    res, plugin, _ = run_with(library, 7, 0, registry, tmp_path)
    assert res.outcome == "success"
    assert [s[0] for s in res.skills] == ["approach", "press", "recovering", "approach", "press"]
    assert seen["skill"] == "press" and seen["kind"] == "push" and seen["attempt"] == 1
    assert seen["events"] == ["done", "anomaly"]
    v = seen["verdict"]
    assert isinstance(v, Verdict) and v.kind == "push" and v.kind_posterior["push"] > 0.5
    assert set(v.kind_posterior) == {"push", "unknown"}
    # the event waited for the kind: at most the kinds' hold after the alarm, which followed the push
    (t_alarm, t_decided, kind), = plugin.alarms
    assert kind == "push" and PUSH_AT_S < t_alarm - res.skills[1][1] / 1000.0 < PUSH_AT_S + 0.1
    assert 0 < t_decided - t_alarm <= library.kinds.hold_s + 0.01
    event = next(e for e in res.events if e["event"] == "anomaly")
    assert event["kind"] == "push" and event["t"] == pytest.approx(t_decided)
    assert event["recovery"] == "lift_and_restart"


def test_a_kind_never_learned_is_unknown_and_stops_the_arm(library, tmp_path):
    registry = RecoveryRegistry()
    called = []
    registry.register(kind="push")(lambda ctx: called.append(ctx) or True)
    res, plugin, world = run_with(library, 8, 1, registry, tmp_path)   # pushed along y, not x
    assert res.outcome == "failure" and world.stopped and not called
    anomaly, gave_up = [e for e in res.events if e["event"] in ("anomaly", "gave_up")]
    assert anomaly["kind"] == gave_up["kind"] == "unknown" and anomaly["recovery"] == "stop_safely"
    assert "unknown kind" in gave_up["reason"]
    assert res.events[-1]["event"] == "failed"
    assert read_trial(tmp_path / "t").outcome == "failure"


def test_a_nominal_run_raises_nothing(library, tmp_path):
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05, seed=9)
    plugin = IntrospectionPlugin(Introspector(library))
    res = run_trial(sensor, arm, press_task(), plugins=[plugin])
    assert res.outcome == "success" and res.anomalies == 0 and plugin.alarms == []


def test_a_recovery_for_a_kind_no_plugin_reports_is_refused_before_the_arm_moves(library):
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05, seed=10)
    plugin = IntrospectionPlugin(Introspector(library))
    assert plugin.anomaly_kinds == ("push", "unknown")
    registry = RecoveryRegistry()
    registry.register(kind="psuh")(lambda ctx: True)
    with pytest.raises(ValueError, match=r"^recovery <lambda> is registered for anomaly kind 'psuh', which no "
                                         r"plugin reports \(they report: push, unknown\)$"):
        run_trial(sensor, arm, press_task(), plugins=[plugin], recoveries=registry)
    assert world.t == 0.0
    # a plugin that does not say what it reports (Push) may name any kind: nothing is refused
    res = run_trial(sensor, arm, press_task(), plugins=[Push(world, 0, force=0.0), plugin], recoveries=registry)
    assert res.outcome == "success"


def test_a_task_with_a_skill_the_library_has_no_model_of_is_refused_before_the_arm_moves(library):
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05, seed=11)
    plugin = IntrospectionPlugin(Introspector(library))
    task = Task("press_and_hold", [*press_task().skills, HoldForce("hold", force=4.0, timeout_s=5.0)])
    with pytest.raises(ValueError, match=r"^plugin IntrospectionPlugin: the introspector's library has no model of "
                                         r"hold \(its skills: approach, press\), which task 'press_and_hold' runs "
                                         r"\(its skills: approach, press, hold\): train a library"):
        run_trial(sensor, arm, task, plugins=[plugin])
    assert world.t == 0.0


def test_a_plugin_watched_by_the_telemetry_keeps_its_checks(library):
    """The telemetry's wrapper passes the plugin's tick rate and task check on: without them a
    watched introspector of another rate or task would be let run."""
    world, sensor, arm = fake_rig(start_pose=START, noise=0.05, seed=12)
    watched = TelemetryPlugin(telemetry=None).watch(IntrospectionPlugin(Introspector(library)))
    with pytest.raises(ValueError, match=r"^plugin IntrospectionPlugin is made for ticks at 1000 Hz, the trial runs at 200 Hz"):
        run_trial(sensor, arm, press_task(), plugins=[watched], rate_hz=200.0)
    task = Task("hold_only", [HoldForce("hold", force=4.0, timeout_s=5.0)])
    with pytest.raises(ValueError, match=r"^plugin IntrospectionPlugin: the introspector's library has no model of hold"):
        run_trial(sensor, arm, task, plugins=[watched])
    assert world.t == 0.0
