"""The hybrid controller on the simulated snap-assembly world (compliant servoed arm, JR3 model)."""
import numpy as np

from controllers import ForceWatchdog, Gains, HybridController, Limits
from fsm import GuardedMove, HoldForce, Plugin, Task, run_trial
from fsm.snap import SnapAssembly
from sim_drivers.backends import open_sim
from sim_drivers.scenario import Scenario

RATE = 200.0
# the controller against the arm's own compliance: the structure's slow mode made stiff and quiet
# (it rings for seconds after any force step, which no gain setting of this loop can damp)
RIGID = Scenario(vary=False, overrides={"mode_freq": 30.0, "mode_excitation": 0.0})


class Trace(Plugin):
    def __init__(self):
        self.rows = []

    def on_tick(self, obs):
        c = obs.command
        self.rows.append((obs.t, obs.skill, float(obs.wrench[2]), c.saturated if c else False,
                          np.linalg.norm(c.twist[:3]) if c else 0.0))


def press_trial(target, controller, seed=0, hold_timeout=1.5):
    """Approach until contact, then ask for `target` N (a step: no ramp) and hold."""
    task = Task("step", [
        GuardedMove("approach", (0, 0, -1), speed=0.01, contact_force=3.0, max_travel=0.06),
        HoldForce("press", force=target, tolerance=0.1, hold_s=100.0, timeout_s=hold_timeout)])
    sensor, arm, world = open_sim(RIGID, seed=seed, rate_hz=RATE)
    trace = Trace()
    res = run_trial(sensor, arm, task, plugins=[trace], controller=controller, rate_hz=RATE)
    return res, trace, world


def step_controller(**limits):
    kit = SnapAssembly()
    return HybridController(period_s=1 / RATE, gains=Gains(force_p=1e-3, force_i=2e-3),
                            limits=Limits(max_force_rate=1e6, **limits), tool=kit.tool,
                            watchdog=ForceWatchdog(max_force=90.0))


def test_force_step_on_the_part_settles_within_stated_time_and_overshoot():
    """A step to 20 N against the female part with the snap kit's gains at 200 Hz: within 5 % in
    under 0.3 s, overshoot under 15 %, no steady-state error."""
    res, trace, _ = press_trial(20.0, step_controller(max_force=80.0))
    assert res.reason.startswith("skill press not done")  # it held until the timeout
    start = res.skills[1][1]
    t = np.array([r[0] for r in trace.rows[start:]]) - trace.rows[start][0]
    f = np.array([r[2] for r in trace.rows[start:]])
    outside = np.nonzero(np.abs(f - 20.0) > 1.0)[0]
    assert t[outside[-1] + 1] < 0.3
    assert (f.max() - 20.0) / 20.0 < 0.15
    assert abs(f[-40:].mean() - 20.0) < 0.1


def test_speed_limit_holds_in_free_space_and_touchdown_does_not_wind_up():
    """Force control from 10 mm above the part: the twist is clipped to 20 mm/s all the way down
    (the integrator held), and the touchdown overshoot stays bounded."""
    kit = SnapAssembly()
    ctrl = HybridController(period_s=1 / RATE, gains=Gains(force_p=1e-3, force_i=2e-3),
                            limits=Limits(max_speed=0.02, max_force=80.0), tool=kit.tool)

    class LowerTo(GuardedMove):  # a way down to 10 mm above the rim
        def done(self, obs):
            return obs.state.pose[2] < 0.21

    task = Task("fall", [
        LowerTo("lower", (0, 0, -1), speed=0.01, max_travel=0.04, timeout_s=5.0),
        HoldForce("press", force=15.0, tolerance=0.2, hold_s=100.0, timeout_s=3.0)])
    sensor, arm, world = open_sim(RIGID, seed=1, rate_hz=RATE)
    trace = Trace()
    res = run_trial(sensor, arm, task, plugins=[trace], controller=ctrl, rate_hz=RATE)
    start = res.skills[1][1]
    rows = trace.rows[start:]
    f = np.array([r[2] for r in rows])
    # kp * 15 N = 15 mm/s is under the bound, so the output reaches it once the integral has
    # grown (about 0.2 s); from then until just before touchdown it stays clipped
    touch = next(i for i, r in enumerate(rows) if r[2] > 1.0)
    air = rows[int(0.25 * RATE):touch - 2]
    assert len(air) > 40
    assert all(r[3] for r in air) and all(abs(r[4] - 0.02) < 1e-9 for r in air)
    # touching down at 20 mm/s behind a 30 ms servo lag and a 2e4 N/m mount overshoots by about
    # 2e4 * 0.02 * 0.03 = 12 N whatever the control; a wound-up integral (15 N for 0.4 s) would
    # keep pushing at ki * 6 N s = 12 mm/s after the touch and overshoot far more
    assert f.max() < 15.0 + 12.0 + 3.0
    assert abs(f[-40:].mean() - 15.0) < 0.2


def test_watchdog_stops_the_arm_when_the_force_crosses_its_limit():
    ctrl = step_controller(max_force=80.0)
    ctrl.watchdog = ForceWatchdog(max_force=30.0, samples=2)
    res, trace, world = press_trial(60.0, ctrl)
    assert res.outcome == "failure" and res.reason.startswith("force watchdog")
    f = np.array([r[2] for r in trace.rows])
    over = np.nonzero(np.linalg.norm([f], axis=0) > 30.0)[0]
    # the trip comes on the second sample over the limit (|F| includes the small lateral part)
    assert res.ticks - 1 <= over[0] + 2
    assert np.all(f[:over[0]] <= 30.0)
    # the arm was stopped: 0.2 s later the force has not gone on to the 60 N asked for (the
    # controller left running is at 64 N by then; the stopped arm coasts on its 30 ms servo lag)
    for _ in range(40):
        _, wrench, _ = world.step()
    assert wrench[2] < 45.0


def test_wrench_limit_clips_the_set_point():
    ctrl = step_controller(max_force=25.0)
    res, trace, _ = press_trial(60.0, ctrl)
    f = np.array([r[2] for r in trace.rows[res.skills[1][1]:]])
    assert abs(f[-40:].mean() - 25.0) < 0.3
