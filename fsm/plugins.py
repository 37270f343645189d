"""Per-tick plugins: the executor calls every plugin at each skill start, each tick and at the end.

A plugin may answer a tick with an `Event` ("anomaly" starts a recovery, "failed" ends the trial)
and may add columns to the recording (`columns`, then `values()` after each tick).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fsm.recovery import UNKNOWN_KIND

EVENTS = ("anomaly", "failed")


@dataclass(frozen=True)
class Event:
    """A decision a plugin hands to the chart. kind: the anomaly kind if known (selects a
    recovery registered for it); reason: free text for the log; verdict: the evidence; skill:
    the skill the anomaly struck in, when known (it may have ended while the kind was decided)."""

    name: str
    kind: str | None = None
    reason: str = ""
    verdict: object = None
    source: str = ""
    skill: str | None = None

    def __post_init__(self):
        if self.name not in EVENTS:
            raise ValueError(f"Event name must be one of {EVENTS}, got {self.name!r}")


class Plugin:
    """Base class; override what you need. `columns` names extra recorded columns;
    `anomaly_kinds` the kinds its anomaly events can name (None: any, unknown beforehand; ():
    none, it raises no anomaly or only kind-less ones), which lets the executor refuse a recovery
    registered for a kind nothing reports; `rate_hz` the tick rate it is made for (None: any), which
    lets the executor refuse a trial at another rate."""

    columns: tuple = ()
    anomaly_kinds: tuple | None = None
    rate_hz: float | None = None   # the tick rate the plugin is made for (None: any); run_trial checks it

    @property
    def name(self) -> str:
        return type(self).__name__

    def on_skill_start(self, skill: str, obs) -> None:
        """A skill starts (again, after a recovery)."""

    def on_tick(self, obs) -> Event | None:
        """Every tick, skill or recovery phase (`obs.phase`), after the controller ran."""
        return None

    def values(self):
        """The values of `columns` for this tick (a sequence or a dict)."""
        return ()

    def on_trial_end(self, result) -> None:
        """The trial ended; `result` is the TrialResult."""

    def check_task(self, task) -> None:
        """Raise a ValueError, naming why, for a task this plugin cannot serve; `run_trial` calls
        it before the arm moves. The base serves any task."""


class IntrospectionPlugin(Plugin):
    """Live introspection: feeds each skill tick's raw wrench and pose to an `Introspector`
    (`reset(skill)`, `update(row, skill=...) -> verdict`) and raises an "anomaly" event after
    `consecutive` anomalous verdicts in a row (fresh ones: the models advance once per block of
    ticks; by default the introspector's own `consecutive`, the operating point its threshold was
    calibrated for, else 1). Recovery ticks are not fed (the model knows only
    skills). Records the columns `anomaly`, `loglik` (of the running skill), `threshold` and, if
    `skills` are given, `loglik_<skill>` for each. `history` keeps (t, skill, verdict) per tick
    of the trial when `keep_history` is set. With `watch_retries=False` a skill run again after a
    recovery is still scored and recorded but raises no event (a retry starts where no training
    trial did, which models with pose features may score as anomalous whatever happens).

    Learned anomaly kinds (`learned_kinds`, where the introspector has kind models: its `kinds`
    attribute is not None): at the alarm the plugin calls the introspector's `mark_alarm()` and
    holds the event until a verdict carries the kind (a bounded wait: the introspector decides
    within its kinds' hold time, or when the skill ends; the skill runs meanwhile), then raises it
    with that kind, "unknown" included. `alarms` lists (alarm time, decision time, kind) of the
    trial. One plugin may serve trial after trial: `history` and `alarms` hold the latest trial's
    (cleared at the next trial's first skill start, so they can be read after `run_trial`). With
    `learned_kinds=False` the event carries no kind (the task's own diagnosis names it)."""

    def __init__(self, introspector, consecutive: int | None = None, skills=(), keep_history: bool = False,
                 watch_retries: bool = True, learned_kinds: bool = True):
        if consecutive is None:
            consecutive = getattr(introspector, "consecutive", 1)
        if int(consecutive) != consecutive or consecutive < 1:
            raise ValueError(f"IntrospectionPlugin: consecutive must be an integer >= 1, got {consecutive!r}")
        self.watch_retries = watch_retries
        self._started: set = set()
        self._quiet = False
        self.introspector = introspector
        self.consecutive = int(consecutive)
        self.skills = tuple(skills)
        self.columns = ("anomaly", "loglik", "threshold") + tuple(f"loglik_{s}" for s in self.skills)
        self.keep_history = keep_history
        self.history: list = []
        self.verdict = None
        self._streak = 0
        self._nan = (math.nan,) * len(self.columns)
        self._values = self._nan
        self.learned_kinds = bool(learned_kinds) and getattr(introspector, "kinds", None) is not None
        self.alarms: list = []
        self._held = None       # (alarm time, skill, reason) of an alarm awaiting its kind
        self._decided = None    # a kind decided as its skill ended: raised on the next skill tick

    @property
    def rate_hz(self) -> float | None:
        """The introspector's tick rate, if it says."""
        return getattr(self.introspector, "rate_hz", None)

    @property
    def anomaly_kinds(self) -> tuple | None:
        """The learned kinds and "unknown" with `learned_kinds` (None for an introspector whose
        kinds do not list their `models`); none otherwise (its events then carry no kind)."""
        if not self.learned_kinds:
            return ()
        models = getattr(self.introspector.kinds, "models", None)
        return None if models is None else (*models, UNKNOWN_KIND)

    def check_task(self, task) -> None:
        """Refuse a task with a skill the introspector has no model of (its `names`, the library's
        skills): the trial would fail when that skill starts, after the arm has moved."""
        modelled = getattr(self.introspector, "names", None)
        if modelled is None:
            return
        missing = [s for s in task.skill_names if s not in modelled]
        if missing:
            raise ValueError(f"plugin {self.name}: the introspector's library has no model of "
                             f"{', '.join(missing)} (its skills: {', '.join(modelled)}), which task "
                             f"{task.name!r} runs (its skills: {', '.join(task.skill_names)}): train a "
                             "library on nominal trials of this task, every skill kept")

    def on_skill_start(self, skill, obs):
        if not self._started:   # a trial's first skill: what the plugin kept of the last trial goes
            self.history, self.alarms, self.verdict = [], [], None
        # a frame of the previous skill may still be spreading its work over ticks: finish it
        flush = getattr(self.introspector, "flush", None)
        if flush is not None and self.verdict is not None:
            v = flush()
            if v is not self.verdict:
                if self.keep_history:
                    self.history.append((obs.t, v.skill, v))
                self.verdict = v   # the finished skill's last verdict, for whoever watches it
            if self._held is not None and getattr(v, "kind", None) is not None:
                self._decided = v
        self.introspector.reset(skill)
        self._streak = 0
        self._quiet = not self.watch_retries and skill in self._started
        self._started.add(skill)

    def on_trial_end(self, result):
        self._started.clear()
        self._held = self._decided = None

    def _why(self, v, ll: float) -> str:
        """What raised the alarm, in the terms the introspector offers (an introspector need not
        have the frame score or an overtime)."""
        if getattr(v, "overtime", False):
            return "the skill ran over its overtime"
        score, k = getattr(v, "score", None), getattr(self.introspector, "k", None)
        if score is not None and k is not None:
            return f"frame score {score:.1f} above {k:.1f} for {self.consecutive} frames (log-likelihood {ll:.2f})"
        return f"log-likelihood {ll:.2f} below threshold {v.threshold:.2f}"

    def on_tick(self, obs):
        if obs.phase != "skill":
            self._values = self._nan
            return None
        v = self.introspector.update(obs.row, skill=obs.skill)
        if self.keep_history:
            self.history.append((obs.t, obs.skill, v))
        ll = v.loglik.get(obs.skill, math.nan)
        if v is not self.verdict or self._values is self._nan:   # the same verdict: same values
            self._values = (float(v.anomaly), ll, v.threshold) + tuple(
                v.loglik.get(s, math.nan) for s in self.skills)
        self.verdict = v
        # verdicts change only when the models advance (once per block of ticks): count those
        fresh = getattr(v, "fresh", True)
        if fresh:
            self._streak = self._streak + 1 if v.anomaly else 0
        if self._held is not None:
            decided, self._decided = self._decided, None
            if getattr(v, "kind", None) is not None:
                decided = v
            return None if decided is None else self._kind_event(obs, decided)
        if fresh and self._streak == self.consecutive and not self._quiet:
            reason = f"introspection in {obs.skill}: {self._why(v, ll)} (identified {v.identified})"
            if not self.learned_kinds:
                self.alarms.append((obs.t, obs.t, None))
                return Event("anomaly", verdict=v, source=self.name, reason=reason, skill=obs.skill)
            self._held = (obs.t, obs.skill, reason)
            now = self.introspector.mark_alarm()
            if now is not None:
                return self._kind_event(obs, now)
        return None

    def _kind_event(self, obs, v):
        t_alarm, skill, reason = self._held
        self._held = None
        self.alarms.append((t_alarm, obs.t, v.kind))
        top = max(v.kind_posterior.values()) if v.kind_posterior else float("nan")
        return Event("anomaly", kind=v.kind, verdict=v, source=self.name, skill=skill,
                     reason=f"{reason}; kind {v.kind} (posterior {top:.2f}) decided "
                            f"{1e3 * (obs.t - t_alarm):.0f} ms after the alarm in {skill}")

    def values(self):
        return self._values
