"""The snap assembly: its four skills, a physical guard that names anomaly kinds, and recoveries.

    kit = SnapAssembly()
    run_trial(sensor, arm, kit.task, plugins=[kit.guard, IntrospectionPlugin(intro)],
              recoveries=kit.recoveries, controller=kit.controller(rate_hz))

The guard must be among the plugins (the recoveries read the rim height and the contact force it
keeps); `SnapAssembly(detect=False)` keeps it from raising anomalies itself.

Geometry and levels follow the simulated part (see the `sim_drivers` documentation): the tool
starts `contact_distance` above the female part's rim at a 22.5 deg pitch, approaches straight
down, rotates the pitch to 0 in contact, pushes until the snaps release (peak about 30 to 40 N)
and holds the mating force. The rim height is taken from where the first approach of a trial
starts (`rim_z`), so the task does not depend on absolute coordinates.

Recoveries by kind (what the world needs). The kind comes with the anomaly event: from the learned
kind models through the introspection plugin, or from the guard; `diagnose` names it only for an
event that carries none (`--kinds-from guard`). An event of kind "unknown" gets the registry's
unknown policy (stop, fail safe, logged why).
- misaligned: the front snaps sat on the lead-in, off the slots: lift, go back to the start pose
  shifted by the contact height plus the slot clearance along the lateral contact force, and
  approach again;
- wedged: back off until the hooks are out of the slots (3 mm above the rim), go back to the start
  pose and approach, align and insert again (the jam does not recur);
- collision: hold still until the wrench has settled, then resume the interrupted skill (the one
  the anomaly struck in, when the event names it: an impact can end a guarded approach early, as
  a contact, before the anomaly's kind is decided);
- missing_part, slip: not recoverable: give up (the trial fails safe, arm stopped).
"""
from __future__ import annotations

import math

import numpy as np

from controllers import ForceWatchdog, Gains, HybridController, Limits, ToolLoad
from fsm.plugins import Event, Plugin
from fsm.recovery import RecoveryRegistry
from fsm.skills import GuardedMove, HoldForce, PushUntilSnap, RotateInContact
from fsm.task import Task

APPROACH_PITCH = np.deg2rad(22.5)
UNRECOVERABLE = ("missing_part", "slip")


class SnapGuard(Plugin):
    """Physical monitors that raise kind-labelled anomalies (a rule-based detector, independent of
    the learned models): misaligned (contact more than `high_contact` m above the rim for
    `high_hold_s` s), wedged
    (push above `wedge_force` N in insert), collision (the horizontal contact force jumps by more
    than `jump_force` N from its running level, time constant `level_tau` s), missing_part (the
    approach passes the rim by `overtravel` m without contact; a contact counts as misaligned only
    below `lead_in_band` m above the rim), slip (insert travels more than
    `slip_travel` m without a snap; the collision check is off during the insertion, whose snap
    releases jolt the part sideways; `seated_depth` m below the rim the part is through). Keeps the
    trial's first start pose, `rim_z` and the lateral force at the last contact,
    which the recoveries use; with `detect=False` it only keeps those and raises nothing (when
    another plugin, e.g. the introspector, is to be the only detector)."""

    def __init__(self, contact_distance=0.05, high_contact=0.001, wedge_force=55.0, jump_force=12.0,
                 level_tau=0.05, overtravel=0.004, slip_travel=0.004, lead_in_band=0.008,
                 seated_depth=0.0022, high_hold_s=0.1, detect=True):
        self.detect, self.seated_depth, self.high_hold_s = detect, seated_depth, high_hold_s
        self.contact_distance, self.high_contact = contact_distance, high_contact
        self.lead_in_band = lead_in_band
        self.wedge_force, self.jump_force, self.level_tau = wedge_force, jump_force, level_tau
        self.overtravel, self.slip_travel = overtravel, slip_travel
        self.rim_z = None
        self._new_trial()

    def _new_trial(self):
        self.rim_z = None
        self.start_pose = None
        self.lateral = np.zeros(2)
        self._level = None
        self._skill_start = None
        self._prev_t = None
        self._high_since = None

    def on_trial_end(self, result):
        self._new_trial()

    def on_skill_start(self, skill, obs):
        if self.rim_z is None and skill == "approach":
            self.start_pose = np.array(obs.state.pose, float)
            self.rim_z = float(obs.state.pose[2]) - self.contact_distance
        self._skill_start = np.array(obs.state.pose, float)
        self._level = None

    def _resting_high(self, skill: str, push: float, z: float, t: float) -> bool:
        """In contact above the rim for `high_hold_s` (a collision's push is shorter)."""
        if skill not in ("approach", "align") or push <= 2.0 or not self._high(z):
            self._high_since = None
            return False
        if self._high_since is None:
            self._high_since = t
        return t - self._high_since >= self.high_hold_s

    def _high(self, z: float) -> bool:
        """In the band where the snaps rest on the lead-in (higher up, a contact is no landing)."""
        return self.high_contact < z - self.rim_z < self.lead_in_band

    def on_tick(self, obs):
        if obs.phase != "skill" or self.rim_z is None:
            return None
        w, z = obs.wrench, float(obs.state.pose[2])
        fx, fy, push = float(w[0]), float(w[1]), float(w[2])
        if push > 2.0:
            self.lateral = np.array([fx, fy])
        dt = 0.0 if self._prev_t is None else obs.t - self._prev_t
        self._prev_t = obs.t
        if self._level is None:
            self._level = [fx, fy]
        lx, ly = self._level
        jump = math.hypot(fx - lx, fy - ly)
        gain = min(1.0, dt / self.level_tau)
        self._level = [lx + (fx - lx) * gain, ly + (fy - ly) * gain]
        kind, why = None, ""
        # the snaps' release rattles the part sideways: no collision check during the insertion
        if jump > self.jump_force and obs.skill != "insert":
            kind, why = "collision", f"horizontal force jumped by {jump:.1f} N"
        elif self._resting_high(obs.skill, push, z, obs.t):
            kind, why = "misaligned", f"contact {1e3 * (z - self.rim_z):.1f} mm above the rim"
        elif obs.skill == "insert" and push > self.wedge_force:
            kind, why = "wedged", f"insertion force {push:.1f} N without a snap"
        elif obs.skill == "approach" and z < self.rim_z - self.overtravel:
            kind, why = "missing_part", f"no contact {1e3 * (self.rim_z - z):.1f} mm below the rim"
        elif obs.skill == "insert" and self._skill_start[2] - z > self.slip_travel:
            kind, why = "slip", f"insert travelled {1e3 * (self._skill_start[2] - z):.1f} mm without a snap"
        if kind is None or not self.detect:
            return None
        return Event("anomaly", kind=kind, reason=f"{kind}: {why}", source=self.name)


def diagnose(ctx, guard: SnapGuard) -> str:
    """The anomaly kind from the current signals, for an anomaly raised without one."""
    obs, rim, skill = ctx.obs, guard.rim_z, ctx.skill.name
    z, push = float(obs.state.pose[2]), float(obs.wrench[2])
    if rim is None:
        return "collision"
    if skill in ("approach", "align") and push > 2.0 and guard._high(z):
        return "misaligned"
    if skill == "approach" and z < rim - guard.overtravel:
        return "missing_part"
    if skill == "insert":
        if ctx.start_pose[2] - z > guard.slip_travel:
            return "slip"
        if z > rim - guard.seated_depth:  # not through yet: stuck on the way in
            return "wedged"
    return "collision"


def snap_recoveries(task: Task, guard: SnapGuard, lift=0.005, speed=0.005, travel_speed=0.02,
                    settle_s=0.5):
    """The snap assembly's recovery registry (see the module docstring). A retried approach starts
    from the trial's first start pose, so that it looks like a first one to the introspector."""
    reg = RecoveryRegistry()
    approach = task.skill("approach")

    def restart(ctx, shift=(0.0, 0.0)):
        """Lift clear of the part (slowly, in contact), travel to the start pose + shift and wait
        there until the arm's mount has stopped ringing, as at the start of a trial."""
        up = np.array(ctx.obs.state.pose, float)
        up[2] = max(up[2], guard.rim_z + 0.003) + lift
        yield from ctx.move_to(up, speed)
        start = guard.start_pose.copy()
        start[:2] += shift
        yield from ctx.move_to(start, travel_speed)
        yield from ctx.hold(settle_s, start)
        return approach.name

    @reg.register(kind="misaligned")
    def shift_and_reapproach(ctx):
        height = max(float(ctx.obs.state.pose[2]) - guard.rim_z, 0.0)
        lateral = guard.lateral
        norm = float(np.linalg.norm(lateral))
        shift = (0.0008 + height) * lateral / norm if norm > 0.2 else np.zeros(2)
        return (yield from restart(ctx, shift))

    @reg.register(kind="wedged")
    def back_off_and_reinsert(ctx):
        return (yield from restart(ctx))

    @reg.register(kind="collision")
    def settle_and_resume(ctx):
        yield from ctx.hold(settle_s)
        return getattr(ctx.event, "skill", None) or True

    for kind in UNRECOVERABLE:
        reg.add(lambda ctx: ctx.give_up(f"{ctx.kind} is not recoverable"), kind=kind)

    def by_diagnosis(ctx):
        kind = diagnose(ctx, guard)
        ctx.log.add(ctx.obs.t, "diagnosed", ctx.skill.name, kind=kind)
        return reg.lookup(ctx.skill.name, kind)(ctx)

    reg.default = by_diagnosis
    return reg


class SnapInsert(PushUntilSnap):
    """The insertion: done on the snap (force drop) or, as a backstop for a release the force
    missed, once the tool is the guard's `seated_depth` m below the rim it measured (past every
    release, about 1.6 to 1.9 mm, short of the seat, about 2.4 mm) after the force has built up
    to `snap_peak` N (the snaps push back 30 to 40 N; a part sliding in a weak grip, 14 to 20 N,
    goes as deep)."""

    def __init__(self, guard: SnapGuard, snap_peak=25.0, **kwargs):
        super().__init__("insert", **kwargs)
        self.guard, self.snap_peak = guard, snap_peak

    def done(self, obs):
        if super().done(obs):
            return True
        rim = self.guard.rim_z
        return (rim is not None and self.peak >= self.snap_peak
                and float(obs.state.pose[2]) <= rim - self.guard.seated_depth)


class SnapAssembly:
    """The snap-assembly task with its guard, recoveries and a controller tuned for the part."""

    def __init__(self, contact_distance=0.05, approach_speed=0.01, align_force=8.0,
                 insert_force=60.0, insert_speed=0.004, mate_force=25.0, mate_hold_s=1.0,
                 max_retries=3, tool_mass=0.62, tool_com=(0.0, 0.0, -0.04), detect=True):
        self.guard = SnapGuard(contact_distance=contact_distance, detect=detect)
        self.task = Task("snap_assembly", [
            GuardedMove("approach", (0, 0, -1), speed=approach_speed, contact_force=3.0,
                        max_travel=contact_distance + 0.01, timeout_s=15.0),
            RotateInContact("align", 0.0, angle_index=4, rate=np.deg2rad(10.0),
                            press_force=align_force, tolerance=np.deg2rad(0.5), settle_s=0.5,
                            timeout_s=10.0),
            SnapInsert(self.guard, force=insert_force, min_peak=15.0, drop=0.4, speed=insert_speed,
                       timeout_s=8.0),
            HoldForce("mate", force=mate_force, tolerance=3.0, hold_s=mate_hold_s, timeout_s=8.0),
        ], max_retries=max_retries, meta={"task_params": {
            "contact_distance": contact_distance, "approach_speed": approach_speed,
            "align_force": align_force, "insert_force": insert_force, "insert_speed": insert_speed,
            "mate_force": mate_force, "mate_hold_s": mate_hold_s}})
        self.recoveries = snap_recoveries(self.task, self.guard)
        self.tool = ToolLoad(tool_mass, tuple(tool_com))

    def controller(self, rate_hz: float) -> HybridController:
        # admittance gains for a compliant position-servoed arm (about 2e4 N/m at the tool)
        return HybridController(period_s=1.0 / rate_hz, gains=Gains(force_p=1e-3, force_i=2e-3),
                                limits=Limits(max_force=80.0), tool=self.tool,
                                watchdog=ForceWatchdog(max_force=90.0, max_torque=8.0))
