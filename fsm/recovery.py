"""Recovery behaviours and the registry that picks one for an anomaly.

A recovery is a function `fn(ctx) -> result` or a generator function that yields one `Setpoint`
per tick (the executor runs the controller, records and calls the plugins meanwhile) and returns a
result. Results: True or None -> retry the anomalous skill; a skill name -> resume at that skill;
False -> give up, the trial fails safe (arm stopped).

    registry = RecoveryRegistry()

    @registry.register(kind="wedged")
    def wiggle(ctx):
        yield from ctx.move_to(ctx.start_pose, speed=0.005)
        return "approach"

A recovery registered for a skill the task does not have is refused when the trial starts, and so
is one for a kind none of the trial's plugins reports (`check_kinds`, when they all say which).

Lookup order: (skill, kind), then skill, then kind, then the default (`back_off_and_retry`).
An anomaly of kind "unknown" (`UNKNOWN_KIND`: the detector knows something is wrong, but no
learned kind explains it) gets only what is registered for that kind, (skill, "unknown") then
"unknown", else the registry's `unknown` policy: by default `stop_safely` (give up, the trial fails
safe with the arm stopped, and the why is logged), never a recovery meant for other anomalies.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers import Setpoint


UNKNOWN_KIND = "unknown"


class RecoveryError(RuntimeError):
    """A recovery behaviour could not do its job (e.g. a move did not arrive in time)."""


@dataclass
class RecoveryContext:
    """What a recovery may use. obs is refreshed every tick before the generator resumes."""

    sensor: object
    arm: object
    controller: object
    skill: object           # the Skill object that was anomalous
    event: object           # the plugin Event (with .verdict and .kind)
    attempt: int            # 1 for the first recovery of this skill in this trial
    log: object             # the TrialLog (events so far, the TrialWriter or None)
    obs: object = None
    task: object = None
    start_pose: np.ndarray = None

    @property
    def verdict(self):
        return getattr(self.event, "verdict", None)

    @property
    def kind(self):
        return getattr(self.event, "kind", None)

    def move_to(self, pose, speed: float = 0.01, tolerance: float = 5e-4, timeout_s: float = 10.0):
        """Yield pose set-points along a straight line to `pose` at `speed` m/s, until the arm is
        within `tolerance` m of it; raises RecoveryError after `timeout_s`."""
        goal = np.asarray(pose, float)
        start = np.array(self.obs.state.pose, float)
        t0 = self.obs.t
        dist = max(float(np.linalg.norm(goal[:3] - start[:3])), 1e-9)
        while True:
            frac = min(1.0, speed * (self.obs.t - t0) / dist)
            if frac >= 1.0 and np.linalg.norm(self.obs.state.pose[:3] - goal[:3]) <= tolerance:
                return
            if self.obs.t - t0 > timeout_s:
                raise RecoveryError(f"move_to {np.round(goal[:3], 4).tolist()} did not arrive within "
                                    f"{timeout_s} s (at {np.round(self.obs.state.pose[:3], 4).tolist()})")
            yield Setpoint(pose=start + frac * (goal - start), max_speed=2 * speed)

    def give_up(self, why: str) -> bool:
        """Log why the recovery gives up (a "gave_up" event) and return False (fail safe)."""
        self.log.add(self.obs.t, "gave_up", self.skill.name, kind=self.kind, reason=why)
        return False

    def hold(self, seconds: float, pose=None):
        """Yield set-points that hold `pose` (default: the current one) for `seconds`."""
        pose = np.array(self.obs.state.pose if pose is None else pose, float)
        t0 = self.obs.t
        while self.obs.t - t0 < seconds:
            yield Setpoint(pose=pose)


def back_off_and_retry(ctx: RecoveryContext, clearance: float = 0.005, speed: float = 0.01):
    """The default: lift `clearance` m straight up, go to the skill's start pose (raised by the
    clearance), lower onto it, then retry the skill."""
    up = np.array(ctx.obs.state.pose, float)
    up[2] = max(up[2], ctx.start_pose[2]) + clearance
    yield from ctx.move_to(up, speed)
    above = ctx.start_pose.copy()
    above[2] = up[2]
    yield from ctx.move_to(above, speed)
    yield from ctx.move_to(ctx.start_pose, speed)
    return True


def stop_safely(ctx: RecoveryContext) -> bool:
    """The default policy for an anomaly of unknown kind: no recovery fits, stop and fail safe."""
    reason = getattr(ctx.event, "reason", "")
    return ctx.give_up(f"anomaly of unknown kind in {ctx.skill.name}: no recovery fits it"
                       + (f" ({reason})" if reason else ""))


class RecoveryRegistry:
    def __init__(self, default=back_off_and_retry, unknown=stop_safely):
        for policy, fn in (("default", default), ("unknown", unknown)):
            if not callable(fn):
                raise TypeError(f"RecoveryRegistry: {policy} policy {fn!r} is not callable")
        self.default = default
        self.unknown = unknown
        self._table: dict = {}

    def register(self, skill: str | None = None, kind: str | None = None):
        """Decorator: use the function for anomalies in `skill` and/or of `kind` (with neither, it
        replaces the default)."""
        def deco(fn):
            self.add(fn, skill=skill, kind=kind)
            return fn
        return deco

    def add(self, fn, skill: str | None = None, kind: str | None = None) -> None:
        if not callable(fn):
            raise TypeError(f"RecoveryRegistry: {fn!r} is not callable")
        if skill is None and kind is None:
            self.default = fn
        else:
            self._table[(skill, kind)] = fn

    def check_task(self, task) -> None:
        """Refuse a recovery registered for a skill `task` does not have: a misspelt skill name
        would never be looked up, and its anomalies would get another recovery."""
        for (skill, _), fn in self._table.items():
            if skill is not None and skill not in task.skill_names:
                raise ValueError(f"recovery {getattr(fn, '__name__', fn)} is registered for skill {skill!r}, "
                                 f"which task {task.name!r} does not have (its skills: "
                                 f"{', '.join(task.skill_names)})")

    def check_kinds(self, plugins) -> None:
        """Refuse a recovery registered for a kind that none of `plugins` can report (their
        `anomaly_kinds`): a misspelt kind would never be looked up, and its anomalies would get
        another recovery. Skipped when a plugin does not say which kinds it reports, and when none
        reports any (kinds can then come only from a default recovery's own diagnosis)."""
        reported = [getattr(p, "anomaly_kinds", None) for p in plugins]
        if any(kinds is None for kinds in reported) or not any(reported):
            return
        known = {UNKNOWN_KIND, *(k for kinds in reported for k in kinds)}
        for (_, kind), fn in self._table.items():
            if kind is not None and kind not in known:
                raise ValueError(f"recovery {getattr(fn, '__name__', fn)} is registered for anomaly kind "
                                 f"{kind!r}, which no plugin reports (they report: "
                                 f"{', '.join(sorted(known))})")

    def lookup(self, skill: str, kind: str | None):
        if kind == UNKNOWN_KIND:
            return self._table.get((skill, kind)) or self._table.get((None, kind)) or self.unknown
        for key in ((skill, kind), (skill, None), (None, kind)):
            if key in self._table:
                return self._table[key]
        return self.default
