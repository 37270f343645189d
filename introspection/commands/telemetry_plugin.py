"""The executor's side of the telemetry: a plugin that hands every tick (raw wrench and pose, as
recorded), the skill on change, the introspection plugin's fresh verdicts, the other plugins'
events and the trial's end to a `Telemetry` (MCAP recording and/or the live view).

    tel = Telemetry(live_port=8765)
    probe = TelemetryPlugin(tel, introspection=intro_plugin, mcap_path=folder / "trial.mcap")
    run_trial(..., plugins=[probe.watch(p) for p in plugins] + [probe])   # probe last

Placed last, it sees each tick after the other plugins; `watch(plugin)` passes a plugin through
unchanged and reports the events it raises. A telemetry that fails (its worker gone) is reported
once on stderr and switched off: it never fails the trial.
"""
from __future__ import annotations

import math
import sys

from fsm.plugins import Plugin

RECOVERING = "recovering"


class WatchedPlugin(Plugin):
    """`plugin` as it is, its events reported to the telemetry probe."""

    def __init__(self, plugin, probe: "TelemetryPlugin"):
        self.plugin, self.probe = plugin, probe
        self.columns = plugin.columns

    @property
    def name(self) -> str:
        return self.plugin.name

    @property
    def anomaly_kinds(self):
        return self.plugin.anomaly_kinds

    @property
    def rate_hz(self):
        return getattr(self.plugin, "rate_hz", None)

    def check_task(self, task) -> None:
        check = getattr(self.plugin, "check_task", None)
        if check is not None:
            check(task)

    def __getattr__(self, attr):   # the wrapped plugin's own attributes (verdict, history, ...)
        if attr == "plugin":       # not set yet (a copy being built): no recursion
            raise AttributeError(attr)
        return getattr(self.plugin, attr)

    def on_skill_start(self, skill, obs):
        self.plugin.on_skill_start(skill, obs)

    def on_tick(self, obs):
        ev = self.plugin.on_tick(obs)
        if ev is not None:
            self.probe.report(obs, ev)
        return ev

    def values(self):
        return self.plugin.values()

    def on_trial_end(self, result):
        self.plugin.on_trial_end(result)


class TelemetryPlugin(Plugin):
    anomaly_kinds = ()

    def __init__(self, telemetry, introspection=None, mcap_path=None):
        self.telemetry = telemetry
        self.introspection = introspection   # an IntrospectionPlugin (its `verdict`), or None
        self.mcap_path = mcap_path
        self.info: dict | None = None        # what end_trial reported: mcap, messages, lost
        self._alive = True
        self._new_trial()

    def _new_trial(self):
        self._started = False
        self._phase = None
        self._verdict = None
        self._running = None   # the skill last started
        self._attempts: dict = {}

    def watch(self, plugin) -> WatchedPlugin:
        return WatchedPlugin(plugin, self)

    def _safely(self, fn, *args, **kw):
        if not self._alive:
            return None
        try:
            return fn(*args, **kw)
        except Exception as exc:   # telemetry is a view: the trial goes on without it
            self._alive = False
            print(f"telemetry off: {type(exc).__name__}: {exc}", file=sys.stderr)
            return None

    def report(self, obs, event) -> None:
        self._safely(self.telemetry.event, obs.t, event=event.name, skill=obs.skill, kind=event.kind,
                     reason=event.reason, source=event.source)

    def on_skill_start(self, skill, obs):
        if not self._started:
            self._started = True
            self._safely(self.telemetry.start_trial, self.mcap_path)
        else:
            self._finished_verdict(obs)
        self._running = skill
        attempt = self._attempts[skill] = self._attempts.get(skill, 0) + 1
        self._phase = "skill"
        self._safely(self.telemetry.skill, obs.t, skill, attempt)
        self._safely(self.telemetry.event, obs.t, event="skill_start", skill=skill, attempt=attempt)

    def _finished_verdict(self, obs) -> None:
        """The verdict the introspection plugin finished as the previous skill ended (its last
        frame, and the kind of an alarm decided then), which no tick of that skill carried."""
        v = getattr(self.introspection, "verdict", None)
        if v is None or v is self._verdict or not (getattr(v, "fresh", True) or getattr(v, "kind", None)):
            return
        self._verdict = v
        skill = self._running
        self._safely(self.telemetry.verdict, obs.t, skill, v.identified, float(v.confidence),
                     float(v.loglik.get(skill, math.nan)), float(v.threshold), bool(v.anomaly),
                     getattr(v, "kind", None), float(getattr(v, "score", math.nan)),
                     bool(getattr(v, "overtime", False)), float(getattr(v, "limit", math.nan)))

    def on_tick(self, obs):
        if not self._alive:
            return None
        if obs.phase != self._phase:      # a recovery started (skill starts come by on_skill_start)
            self._phase = obs.phase
            if obs.phase == RECOVERING:   # its attempt: the how-manyth recovery of the trial
                attempt = self._attempts[RECOVERING] = self._attempts.get(RECOVERING, 0) + 1
                self._safely(self.telemetry.skill, obs.t, RECOVERING, attempt)
        tel = self.telemetry
        if self.introspection is not None and obs.phase == "skill":
            v = self.introspection.verdict
            # a new verdict once per model frame (between frames the introspector repeats a
            # copy marked not fresh)
            if v is not None and v is not self._verdict and getattr(v, "fresh", True):
                self._verdict = v
                code = tel.code
                try:   # a new name goes to the worker by the pipe, which may be gone
                    tel.tick_verdict(obs.t, obs.sample.wrench, obs.state.pose, code(obs.skill),
                                     code(v.identified), float(v.confidence),
                                     float(v.loglik.get(obs.skill, math.nan)), float(v.threshold),
                                     1.0 if v.anomaly else 0.0, code(getattr(v, "kind", None)),
                                     float(getattr(v, "score", math.nan)),
                                     1.0 if getattr(v, "overtime", False) else 0.0,
                                     float(getattr(v, "limit", math.nan)))
                except OSError as exc:
                    self._safely(_raise, exc)
                return None
        tel.tick(obs.t, obs.sample.wrench, obs.state.pose)
        return None

    def on_trial_end(self, result):
        if self._started:
            self.info = self._safely(self.telemetry.end_trial, result.duration_s, outcome=result.outcome,
                                     reason=result.reason, anomalies=result.anomalies,
                                     recoveries=result.recoveries, ticks=result.ticks)
            if self.info and self.info["lost"]:
                print(f"warning: telemetry fell a whole ring behind the loop: {self.info['lost']} of "
                      f"{result.ticks} ticks are missing from the live view"
                      + (f" and {self.info['mcap']}" if self.info["mcap"] else ""), file=sys.stderr)
        self._new_trial()


def _raise(exc):
    raise exc
