"""The snap assembly: its four skills, a physical guard that names anomaly kinds, and recoveries.

    kit = SnapAssembly()
    run_trial(sensor, arm, kit.task, plugins=[kit.guard, IntrospectionPlugin(intro)],
              recoveries=kit.recoveries, controller=kit.controller(rate_hz))

The guard must be among the plugins (the recoveries read the rim height and the contact force it
keeps); `SnapAssembly(detect=False)` keeps it from raising anomalies itself.

Two protocols, after the HIRO 2012 recordings: `protocol=1` (the default) approaches at a 22.5 deg
pitch from 50 mm above the rim, rotates to 0 in contact (align) and pushes until the snaps release
(insert); `protocol=2`, HIRO's second 2012 protocol (S-22 on), approaches at HIRO's 16.75 deg from
55 mm at 10.5 mm/s (about 5.2 s, as HIRO), hands over from align to insert on align's first tick
(HIRO's one-sample rotation), rotates in contact at 3 deg/s inside a long insert (about 6 s) that
then pushes until the snaps release, and mates at 20 N (HIRO's level). The world must start at
the protocol's pose (`sim_drivers.geometry.start_pose(protocol)`).

Geometry and levels follow the simulated part (see the `sim_drivers` documentation): the tool
starts `contact_distance` above the female part's rim at a 22.5 deg pitch, approaches straight
down, rotates the pitch to 0 in contact, pushes until the snaps release (peak about 30 to 40 N)
and holds the mating force. The push complies sideways (`insert_compliance`: its two lateral axes
force-controlled to zero): the female part's offset and the part's own lateral error can add up
past the slots' clearance and press a hook on its slot wall, and a push held at its start
position would drive the hook along that wall. The rim height is taken from where the first
approach of a trial starts (`rim_z`), so the task does not depend on absolute coordinates.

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
from collections import deque

import numpy as np

from controllers import ForceWatchdog, Gains, HybridController, Limits, Setpoint, ToolLoad
from fsm.plugins import Event, Plugin
from fsm.recovery import RecoveryRegistry
from fsm.skills import GuardedMove, HoldForce, PushUntilSnap, RotateInContact, Skill
from fsm.task import Task

APPROACH_PITCH = np.deg2rad(22.5)
# protocol: contact distance [m], approach speed [m/s], mating force [N] (HIRO's S-22 on mate
# at about 20 N, S-01..21 at about 28 N)
PROTOCOLS = {1: (0.05, 0.01, 25.0), 2: (0.055, 0.0105, 20.0)}
UNRECOVERABLE = ("missing_part", "slip")
GUARD_KINDS = ("collision", "misaligned", "wedged", *UNRECOVERABLE)   # what the guard and `diagnose` name
_PUSH_ONLY = (False, False, True, False, False, False)


class SnapGuard(Plugin):
    """Physical monitors that raise kind-labelled anomalies (a rule-based detector, independent of
    the learned models): misaligned (contact more than `high_contact` m above the rim for
    `high_hold_s` s), wedged
    (push above `wedge_force` N in insert), collision (the horizontal contact force jumps by more
    than `jump_force` N from its running level, time constant `level_tau` s), missing_part (the
    approach passes the rim by `overtravel` m without contact; a contact counts as misaligned only
    below `lead_in_band` m above the rim), slip (insert travels more than
    `slip_travel` m without a snap; the collision check is off while the insertion pushes
    (`pushing`) and in the first `release_quiet_s` s of the mate: the snaps' release jolts the
    part sideways and sets the arm ringing; `seated_depth` m below the rim the part is through).
    Keeps the
    trial's first start pose, `rim_z` and the lateral force at the last contact,
    which the recoveries use; with `detect=False` it only keeps those and raises nothing (when
    another plugin, e.g. the introspector, is to be the only detector)."""

    anomaly_kinds = GUARD_KINDS   # also what `diagnose` names when it does not detect

    def __init__(self, contact_distance=0.05, high_contact=0.001, wedge_force=45.0, jump_force=12.0,
                 level_tau=0.05, overtravel=0.004, slip_travel=0.004, lead_in_band=0.008,
                 seated_depth=0.0022, high_hold_s=0.1, release_quiet_s=0.3, detect=True):
        self.detect, self.seated_depth, self.high_hold_s = detect, seated_depth, high_hold_s
        self.release_quiet_s = release_quiet_s
        self.contact_distance, self.high_contact = contact_distance, high_contact
        self.lead_in_band = lead_in_band
        self.wedge_force, self.jump_force, self.level_tau = wedge_force, jump_force, level_tau
        self.overtravel, self.slip_travel = overtravel, slip_travel
        self.rim_z = None
        self.pushing = lambda: True   # is the insertion pushing for the snap? (set by the kit)
        self._new_trial()

    def _new_trial(self):
        self.rim_z = None
        self.start_pose = None
        self.lateral = np.zeros(2)
        self._level = None
        self._skill_start = None
        self._skill_t0 = None
        self._prev_t = None
        self._high_since = None

    def on_trial_end(self, result):
        self._new_trial()

    def on_skill_start(self, skill, obs):
        if self.rim_z is None and skill == "approach":
            self.start_pose = np.array(obs.state.pose, float)
            self.rim_z = float(obs.state.pose[2]) - self.contact_distance
        self._skill_start = np.array(obs.state.pose, float)
        self._skill_t0 = obs.t
        self._level = None

    def _resting_high(self, skill: str, push: float, z: float, t: float) -> bool:
        """In contact above the rim for `high_hold_s` (a collision's push is shorter)."""
        if skill not in ("approach", "align", "insert") or push <= 2.0 or not self.on_lead_in(z):
            self._high_since = None
            return False
        if self._high_since is None:
            self._high_since = t
        return t - self._high_since >= self.high_hold_s

    def on_lead_in(self, z: float) -> bool:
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
        # the snaps' release rattles the part sideways: no collision check around it
        releasing = (obs.skill == "insert" and self.pushing()) or (
            obs.skill == "mate" and obs.t - self._skill_t0 < self.release_quiet_s)
        if jump > self.jump_force and not releasing:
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
    if skill in ("approach", "align", "insert") and push > 2.0 and guard.on_lead_in(z):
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

    def not_recoverable(ctx):
        return ctx.give_up(f"{ctx.kind} is not recoverable")

    for kind in UNRECOVERABLE:
        reg.add(not_recoverable, kind=kind)

    def by_diagnosis(ctx):
        kind = diagnose(ctx, guard)
        ctx.log.add(ctx.obs.t, "diagnosed", ctx.skill.name, kind=kind)
        return reg.lookup(ctx.skill.name, kind)(ctx)

    reg.default = by_diagnosis
    return reg


class SnapInsert(PushUntilSnap):
    """The insertion: done on the snap, a force drop by `drop` of the largest force of the last
    `release_s` s once that has exceeded `min_peak` N (a release drops the force within a tick or
    two; the arm's structure makes the force swing as much, but over a few hundred ms, and in a
    jam it would otherwise pass for a snap), or, as a backstop for a release the force missed,
    once the tool is the guard's `seated_depth` m below the rim it measured (past every release,
    about 1.6 to 1.9 mm, short of the seat, about 2.4 mm) after the force has built up to
    `snap_peak` N (the snaps push back 25 to 35 N; a part sliding in a weak grip, 14 to 20 N,
    goes as deep)."""

    def __init__(self, guard: SnapGuard, snap_peak=25.0, release_s=0.05, **kwargs):
        super().__init__("insert", **kwargs)
        self.guard, self.snap_peak, self.release_s = guard, snap_peak, release_s

    def start(self, obs):
        super().start(obs)
        self._recent = deque()

    def done(self, obs):
        push = -float(obs.wrench[:3] @ self.direction)
        self.peak = max(self.peak, push)
        recent = self._recent
        recent.append((obs.t, push))
        while obs.t - recent[0][0] > self.release_s:
            recent.popleft()
        top = max(f for _, f in recent)
        if top >= self.min_peak and push <= (1.0 - self.drop) * top:
            return True
        rim = self.guard.rim_z
        return (rim is not None and self.peak >= self.snap_peak
                and float(obs.state.pose[2]) <= rim - self.guard.seated_depth)


class HandOver(Skill):
    """A skill that is done on its first tick, holding the pose it started at (HIRO's second 2012
    protocol switches from its rotation to the insertion at once: a one-sample align)."""

    def __init__(self, name):
        self.name, self.timeout_s = name, 1.0

    def setpoint(self, obs):
        return Setpoint(pose=self.start_pose)

    def done(self, obs):
        return True


class RotateAndInsert(SnapInsert):
    """The long insertion of HIRO's second 2012 protocol: rotate `angle_index` to 0 at `rate` rad/s
    while pressing with `press_force` N, hold `settle_s` once within `tolerance`, then push until
    the snaps release (a SnapInsert: the snap is looked for only after the rotation)."""

    def __init__(self, guard, rate, press_force, tolerance, settle_s, angle_index=4, **kwargs):
        super().__init__(guard, **kwargs)
        self.rate, self.press_force, self.tolerance = rate, press_force, tolerance
        self.settle_s, self.angle_index = settle_s, angle_index

    def start(self, obs):
        super().start(obs)
        self._upright_since = None
        self._t = obs.t

    def _rotating(self, t) -> bool:
        return self._upright_since is None or t - self._upright_since < self.settle_s

    def setpoint(self, obs):
        pose = self.start_pose.copy()
        a0 = pose[self.angle_index]
        pose[self.angle_index] = a0 - np.sign(a0) * min(abs(a0), self.rate * obs.t_skill)
        rotating = self._rotating(obs.t)
        force = self.press_force if rotating else self.force
        # the rotation holds its lateral position: HIRO's long inserts carry 2.4 to 3.3 N of lateral
        # force spread, which a rotation complying sideways would give away
        return Setpoint(pose=pose, wrench=np.array([0, 0, force, 0, 0, 0.0]),
                        force_axes=_PUSH_ONLY if rotating else self.force_axes, frame=self.frame,
                        push_speed=None if rotating else self.speed)

    def pushing(self) -> bool:
        return self._upright_since is not None and not self._rotating(self._t)

    def done(self, obs):
        self._t = obs.t
        if self._rotating(obs.t):
            if self._upright_since is None and abs(obs.state.pose[self.angle_index]) <= self.tolerance:
                self._upright_since = obs.t
            self.peak = 0.0      # the rotation's contact force is no snap
            self._recent.clear()
            return False
        return super().done(obs)


class SnapAssembly:
    """The snap-assembly task with its guard, recoveries and a controller tuned for the part;
    `protocol` 1 or 2 (see the module docstring; contact distance, approach speed and mating
    force default to the protocol's); `insert_compliance=False` holds the insert's lateral position
    instead of complying sideways (the stiff insert of commits before 41cfde3)."""

    def __init__(self, contact_distance=None, approach_speed=None, align_force=8.0,
                 insert_force=60.0, insert_speed=0.004, insert_compliance=True, mate_force=None,
                 mate_hold_s=1.0, max_retries=3, tool_mass=0.62, tool_com=(0.0, 0.0, -0.04),
                 detect=True, protocol=1):
        if protocol not in PROTOCOLS:
            raise ValueError(f"SnapAssembly: protocol {protocol!r}, expected one of {sorted(PROTOCOLS)}")
        default_distance, default_speed, default_mate = PROTOCOLS[protocol]
        contact_distance = default_distance if contact_distance is None else contact_distance
        approach_speed = default_speed if approach_speed is None else approach_speed
        mate_force = default_mate if mate_force is None else mate_force
        self.protocol = protocol
        self.guard = SnapGuard(contact_distance=contact_distance, detect=detect)
        approach = GuardedMove("approach", (0, 0, -1), speed=approach_speed, contact_force=3.0,
                               max_travel=contact_distance + 0.01, timeout_s=15.0)
        insert = dict(force=insert_force, min_peak=20.0, drop=0.4, speed=insert_speed,
                      comply_laterally=insert_compliance)
        mate = HoldForce("mate", force=mate_force, tolerance=5.0, hold_s=mate_hold_s, timeout_s=8.0)
        if protocol == 1:
            skills = [approach,
                      RotateInContact("align", 0.0, angle_index=4, rate=np.deg2rad(10.0),
                                      press_force=align_force, tolerance=np.deg2rad(0.5),
                                      settle_s=0.5, timeout_s=10.0),
                      SnapInsert(self.guard, timeout_s=8.0, **insert), mate]
        else:
            skills = [approach, HandOver("align"),
                      RotateAndInsert(self.guard, rate=np.deg2rad(3.0), press_force=align_force,
                                      tolerance=np.deg2rad(0.5), settle_s=0.5, timeout_s=15.0,
                                      **insert), mate]
            # the collision check stays on while the long insertion rotates
            self.guard.pushing = skills[2].pushing
        self.task = Task("snap_assembly", skills, max_retries=max_retries, meta={"task_params": {
            "protocol": protocol, "contact_distance": contact_distance,
            "approach_speed": approach_speed, "align_force": align_force,
            "insert_force": insert_force, "insert_speed": insert_speed,
            "insert_compliance": insert_compliance, "mate_force": mate_force,
            "mate_hold_s": mate_hold_s}})
        self.recoveries = snap_recoveries(self.task, self.guard)
        self.tool = ToolLoad(tool_mass, tuple(tool_com))

    def controller(self, rate_hz: float) -> HybridController:
        # admittance gains for a compliant position-servoed arm (about 2e4 N/m at the tool)
        return HybridController(period_s=1.0 / rate_hz, gains=Gains(force_p=1e-3, force_i=2e-3),
                                limits=Limits(max_force=80.0), tool=self.tool,
                                watchdog=ForceWatchdog(max_force=90.0, max_torque=8.0))
