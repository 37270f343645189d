"""The chart, its diagrams, skills and tasks, the plugins and the scheduler."""
import asyncio
import threading
import time

import numpy as np
import pytest

from controllers import HybridController
from fsm import (Event, FixedRate, GuardedMove, IntrospectionPlugin, Observation, Plugin, RecoveryRegistry,
                 SnapAssembly, Task, UNKNOWN_KIND, back_off_and_retry, build_chart, stop_safely, to_dot, to_mermaid,
                 write_diagram)
from fsm_helpers import FakeIntrospector, floor_task
from fake_world import fake_rig


def test_chart_walks_skills_recovers_to_the_named_skill_and_fails():
    chart = build_chart(floor_task())
    assert chart.state_id == "approach"
    chart.send("done")
    assert chart.state_id == "press"
    chart.send("anomaly")
    assert chart.state_id == "recovering"
    chart.resume = "approach"
    chart.send("recovered")
    assert chart.state_id == "approach"
    chart.send("done")
    chart.send("done")
    assert chart.state_id == "success"
    other = build_chart(floor_task())
    other.send("anomaly")
    other.send("failed")
    assert other.state_id == "failure"


def test_the_chart_runs_in_a_thread_after_asyncio_run_and_inside_a_running_event_loop():
    """Where a trial may be run from: a worker thread, a process that ran asyncio before (the
    live view's server), a notebook's running event loop (python-statemachine before 2.3.2 started
    its charts through asyncio and failed in these)."""
    def walk():
        chart = build_chart(floor_task())
        chart.send("done")
        return chart.state_id

    async def nothing():
        pass

    async def in_a_running_loop():
        return walk()

    asyncio.run(nothing())
    assert walk() == "press"
    in_thread = []
    worker = threading.Thread(target=lambda: in_thread.append(walk()))
    worker.start()
    worker.join()
    assert in_thread == ["press"]
    assert asyncio.run(in_a_running_loop()) == "press"


def _walked_transitions(task):
    """(source, target, event) of every transition the running chart takes: from each state it
    reaches, send each event (`recovered` with each resume target) and see where it lands."""
    from statemachine.exceptions import TransitionNotAllowed

    moves = [("done", None), ("anomaly", None), ("failed", None)]
    moves += [("recovered", n) for n in task.skill_names]

    def replay(path):
        chart = build_chart(task)
        for event, resume in path:
            chart.resume = resume
            chart.send(event)
        return chart

    found, paths, queue = set(), {task.skill_names[0]: []}, [[]]
    while queue:
        path = queue.pop(0)
        source = replay(path).state_id
        for event, resume in moves:
            chart = replay(path)
            chart.resume = resume
            try:
                chart.send(event)
            except TransitionNotAllowed:
                continue
            found.add((source, chart.state_id, event))
            if chart.state_id not in paths:
                paths[chart.state_id] = path + [(event, resume)]
                queue.append(paths[chart.state_id])
    return found


def test_mermaid_and_dot_show_exactly_the_transitions_the_chart_takes(tmp_path):
    task = floor_task()
    walked = _walked_transitions(task)
    assert ("recovering", "approach", "recovered") in walked and len(walked) == 9
    text = to_mermaid(task)
    lines = text.splitlines()
    assert lines[:2] == ["stateDiagram-v2", "    [*] --> approach"]
    assert lines[-2:] == ["    success --> [*]", "    failure --> [*]"]
    drawn = {tuple(line.strip().replace(" --> ", " ").replace(" : ", " ").split()) for line in lines[2:-2]}
    assert drawn == walked
    assert len(lines) - 4 == len(walked)  # no transition drawn twice
    dot = {line.strip() for line in to_dot(task).splitlines() if "label=" in line}
    assert dot == {f'{a} -> {b} [label="{e}"];' for a, b, e in walked}
    out = write_diagram(task, tmp_path / "chart.mmd")
    assert out.read_text() == text
    assert not list(tmp_path.glob(".*tmp"))
    with pytest.raises(ValueError, match="chart.gif"):
        write_diagram(task, tmp_path / "chart.gif")


def test_task_rejects_bad_skill_names_and_retries():
    g = lambda n: GuardedMove(n, (0, 0, -1))
    with pytest.raises(ValueError, match="repeat"):
        Task("t", [g("a"), g("a")])
    with pytest.raises(ValueError, match="'recovering'"):
        Task("t", [g("recovering")])
    with pytest.raises(ValueError, match="max_retries"):
        Task("t", [g("a")], max_retries=-1)
    with pytest.raises(ValueError, match="direction"):
        GuardedMove("a", (0, 0, 0))


def test_guarded_move_stops_on_contact_not_before():
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.003, 0, 0, 0))
    ctrl = HybridController()
    skill = GuardedMove("approach", (0, 0, -1), speed=0.02, contact_force=2.0)
    s = sensor.read()
    obs = Observation(0, 0.0, 0.0, s, arm.state(), ctrl.contact_wrench(s, arm.state()), "approach", "skill")
    skill.start(obs)
    ctrl.begin(s, arm.state(), tare=True)
    for i in range(1, 2000):
        s = sensor.read()
        st = arm.state()
        obs = Observation(i, i * 1e-3, i * 1e-3, s, st, ctrl.contact_wrench(s, st), "approach", "skill")
        ctrl.send(arm, ctrl.step(s, st, skill.setpoint(obs)))
        if skill.done(obs):
            break
    assert world.contact_force_base()[2] > 2.0
    assert 0.1 < i * 1e-3 < 0.3  # 3 mm at 20 mm/s, plus the arm's lag


def test_recovery_registry_lookup_order():
    reg = RecoveryRegistry()
    assert reg.lookup("insert", "wedged") is back_off_and_retry

    @reg.register(kind="wedged")
    def by_kind(ctx): return True

    @reg.register(skill="insert")
    def by_skill(ctx): return True

    @reg.register(skill="insert", kind="wedged")
    def both(ctx): return True

    assert reg.lookup("insert", "wedged") is both
    assert reg.lookup("insert", "collision") is by_skill
    assert reg.lookup("insert", None) is by_skill
    assert reg.lookup("mate", "wedged") is by_kind
    assert reg.lookup("mate", None) is back_off_and_retry
    with pytest.raises(TypeError):
        reg.add(3, skill="x")


def test_an_unknown_kind_gets_only_the_unknown_policy():
    reg = RecoveryRegistry()
    reg.register(skill="insert")(lambda ctx: True)
    # neither the default nor a recovery for the skill's other anomalies fits an unknown kind
    assert reg.lookup("insert", UNKNOWN_KIND) is stop_safely
    assert reg.lookup("mate", UNKNOWN_KIND) is stop_safely

    @reg.register(kind=UNKNOWN_KIND)
    def ask_an_operator(ctx): return False

    @reg.register(skill="mate", kind=UNKNOWN_KIND)
    def in_mate(ctx): return False

    assert reg.lookup("insert", UNKNOWN_KIND) is ask_an_operator
    assert reg.lookup("mate", UNKNOWN_KIND) is in_mate
    custom = RecoveryRegistry(unknown=in_mate)
    assert custom.lookup("approach", UNKNOWN_KIND) is in_mate
    with pytest.raises(TypeError, match="unknown policy"):
        RecoveryRegistry(unknown="stop")
    with pytest.raises(TypeError, match=r"^RecoveryRegistry: default policy None is not callable$"):
        RecoveryRegistry(default=None)   # else the first anomaly failed the trial on 'NoneType' not callable


def test_a_recovery_for_a_kind_nothing_reports_is_refused():
    kit = SnapAssembly()
    plain = IntrospectionPlugin(FakeIntrospector())   # no kind models: kind-less events
    assert plain.anomaly_kinds == ()
    kit.recoveries.check_kinds([kit.guard, plain])   # the kit's own kinds are the guard's
    kit.recoveries.register(kind="wedge")(lambda ctx: True)
    with pytest.raises(ValueError, match=r"^recovery <lambda> is registered for anomaly kind 'wedge', which no plugin "
                                         r"reports \(they report: collision, misaligned, missing_part, slip, "
                                         r"unknown, wedged\)$"):
        kit.recoveries.check_kinds([kit.guard, plain])
    kit.recoveries.check_kinds([kit.guard, plain, Plugin()])   # a plugin that may report any kind
    kit.recoveries.check_kinds([plain])   # no plugin names a kind: only the default's diagnosis can


def test_introspection_plugin_resets_feeds_raw_rows_and_debounces():
    intro = FakeIntrospector(skill="press", anomalous_calls=(3, 5, 6))
    plugin = IntrospectionPlugin(intro, consecutive=2, skills=("press", "other"))
    world, sensor, arm = fake_rig()
    plugin.on_skill_start("press", None)
    events = []
    for i in range(8):
        s, st = sensor.read(), arm.state()
        obs = Observation(i, i * 1e-3, i * 1e-3, s, st, np.zeros(6), "press", "skill")
        events.append(plugin.on_tick(obs))
        vals = plugin.values()
        assert len(vals) == len(plugin.columns) == 5
        assert np.array_equal(intro.rows[-1], np.concatenate([s.wrench, st.pose]))
    assert intro.resets == ["press"]
    assert [i for i, e in enumerate(events) if e is not None] == [6]
    assert events[6].name == "anomaly" and "press" in events[6].reason
    rec = Observation(9, 0.01, 0.0, s, st, np.zeros(6), None, "recovering")
    assert plugin.on_tick(rec) is None and len(intro.rows) == 8
    assert all(np.isnan(plugin.values()))
    with pytest.raises(ValueError, match="Event name"):
        Event("explode")


def test_fixed_rate_scheduler_keeps_period_and_counts_an_overrun():
    sched = FixedRate(1000.0)
    sched.start()
    stamps = []
    for i in range(40):
        sched.wait()
        stamps.append(time.perf_counter())
    before = sched.overruns
    time.sleep(0.005)  # one tick takes five periods
    sched.wait()
    assert sched.overruns == before + 1
    assert abs(np.median(np.diff(stamps)) - 1e-3) < 3e-4


def test_diagram_image_needs_graphviz(tmp_path):
    import shutil
    task = floor_task()
    if shutil.which("dot") is None:
        with pytest.raises(ValueError, match="chart.png: rendering .png needs Graphviz's 'dot'"):
            write_diagram(task, tmp_path / "chart.png")
    else:
        out = write_diagram(task, tmp_path / "chart.png")
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_introspection_plugin_can_leave_retried_skills_unwatched():
    intro = FakeIntrospector(skill="press", anomalous_calls=tuple(range(100)))
    plugin = IntrospectionPlugin(intro, watch_retries=False)
    world, sensor, arm = fake_rig()
    s, st = sensor.read(), arm.state()
    obs = Observation(0, 0.0, 0.0, s, st, np.zeros(6), "press", "skill")
    plugin.on_skill_start("press", obs)
    assert plugin.on_tick(obs) is not None  # the first run is watched
    plugin.on_skill_start("press", obs)
    assert plugin.on_tick(obs) is None and plugin.values()[0] == 1.0  # scored, no event
    plugin.on_trial_end(None)
    plugin.on_skill_start("press", obs)
    assert plugin.on_tick(obs) is not None  # a new trial watches again
