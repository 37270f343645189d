"""The executor: runs a task's chart on a sensor and an arm, one control tick at a time
(docs/architecture.md, one tick).

One tick: read the sensor, read the arm, compute the contact wrench, get the skill's (or the
recovery's) set-point, step the controller and command the arm, call the plugins, record the row,
then turn the skill's completion test and the plugins' events into chart events. A sensor timeout,
a sample with a nonzero status or a value that is not finite (NaN, inf; an arm state likewise),
the force watchdog, a driver error or an exception in user code (skills, plugins, recoveries) stop
the arm and end the trial as "failure" with the reason in the result and the recording. A sensor
whose time stamps disagree with the control rate, at the start or later, stops it too, as
"aborted" (`PeriodCheck`).
"""
from __future__ import annotations

import gc
import inspect
import math
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controllers import ForceLimitExceeded, HybridController, Setpoint
from drivers import DriverError, SensorFault, SensorTimeout
from fsm.chart import build_chart
from fsm.observation import Observation
from fsm.plugins import Event
from fsm.recovery import RecoveryContext, RecoveryRegistry
from fsm.scheduler import Lockstep


ZERO_SETTLE_S = 0.02  # samples read and dropped after the sensor's tare
# The sensor's sample spacing may differ from the control period by this factor either way (the
# common rates lie a factor 1.25 or more apart); checked over each block of PERIOD_CHECK_SAMPLES
# ticks (the first finds a misconfigured rate, the later ones a sensor that changes its rate
# mid-trial, before most of the recording is at another rate), each window of PERIOD_WINDOW
# samples averaged (a driver that stamps arrival times drains a
# backlog in bursts) and the median taken over the windows (it ignores a stall or a few drops).
# Measured on the JR3 emulators on a loaded host: within 12% of the period at 200 samples. The
# trial format checks a recording the same way (introspection.datasets.trial.sample_period).
PERIOD_TOLERANCE = 1.2
PERIOD_WINDOW = 20
PERIOD_CHECK_SAMPLES = 200


WRENCH_NAMES = ("fx", "fy", "fz", "mx", "my", "mz")
POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


def _not_finite(values, names) -> str:
    """The values that are not finite, named: "fz = nan, mx = inf"."""
    return ", ".join(f"{n} = {v}" for n, v in zip(names, np.asarray(values, float).tolist()) if not np.isfinite(v))


class UserCodeError(RuntimeError):
    """User code (a skill, plugin or recovery) raised; the message names where."""


class TrialInterrupted(KeyboardInterrupt):
    """Ctrl-C during a trial, raised once the trial has ended aborted; `result` is what it did."""

    def __init__(self, result: "TrialResult"):
        super().__init__("the trial was interrupted")
        self.result = result


class RateMismatch(RuntimeError):
    """The sensor's samples are not spaced at the control period: the controller's gains, the
    skills' speeds and the recording's rate would all be wrong."""


class PeriodCheck:
    """Collects sample times in blocks of PERIOD_CHECK_SAMPLES and raises RateMismatch, naming
    both rates, if a block's spacing does not match `rate_hz`."""

    def __init__(self, rate_hz: float):
        self.rate_hz = rate_hz
        self.times: list = []
        self.checked = 0  # samples in the blocks that passed

    def add(self, t: float) -> None:
        """Note one sample's time."""
        self.times.append(t)
        if len(self.times) >= PERIOD_CHECK_SAMPLES:
            self._check()

    def finish(self) -> None:
        """Check the samples of the last, incomplete block too, if there are enough of them."""
        if len(self.times) > 2 * PERIOD_WINDOW:
            self._check()

    def _check(self) -> None:
        t = np.asarray(self.times)
        self.times = []
        period = float(np.median((t[PERIOD_WINDOW:] - t[:-PERIOD_WINDOW]) / PERIOD_WINDOW))
        if not 1 / PERIOD_TOLERANCE <= period * self.rate_hz <= PERIOD_TOLERANCE:
            if not period > 0:
                raise RateMismatch(f"the sensor's time stamps do not increase over {PERIOD_WINDOW} samples "
                                   "(WrenchSample.t must be seconds on the driver's clock)")
            sensor, loop = f"{1 / period:.4g}", f"{self.rate_hz:g} Hz ({1e3 / self.rate_hz:.4g} ms)"
            if self.checked:
                raise RateMismatch(f"the sensor changed its rate mid-trial: its samples are {period * 1e3:.4g} ms "
                                   f"apart ({sensor} Hz) after sample {self.checked}, but the control loop "
                                   f"ticks at {loop}")
            raise RateMismatch(f"the sensor's samples are {period * 1e3:.4g} ms apart ({sensor} Hz) but the "
                               f"control loop ticks at {loop}: "
                               f"give the sensor's rate (--rate {sensor}; rate_hz={sensor} in run_trial)")
        self.checked += len(t)


@dataclass
class TrialLog:
    """The trial's events so far and the recording (a TrialWriter, or None when not recording)."""

    writer: object = None
    events: list = field(default_factory=list)

    def add(self, t: float, event: str, skill: str | None, **info) -> None:
        self.events.append({"t": round(float(t), 6), "event": event, "skill": skill, **info})


@dataclass
class TrialResult:
    outcome: str                 # "success" | "failure" | "aborted"
    reason: str | None           # why it failed, None on success
    final_state: str             # the chart's last state
    skills: list                 # [(name, start_tick, end_tick)], recoveries as "recovering"
    events: list                 # TrialLog.events
    anomalies: int               # anomaly events acted on
    recoveries: int              # recoveries that ended in a retry
    ticks: int
    duration_s: float            # trial time on the sensor clock
    tick_us: np.ndarray          # wall time of each tick from the sensor read on (the scheduler's
                                 # wait excluded; a streaming sensor's read includes its wait)
    work_us: np.ndarray          # the same from the sample's arrival on (controller, plugins,
                                 # recording, chart)
    overruns: int                # ticks released late by a FixedRate scheduler
    late_ticks: int              # ticks whose work took longer than the control period
    path: Path | None = None
    t0: float = 0.0              # the first sample's time on the driver's clock (trial t = 0)

    def tick_percentile_us(self, q: float) -> float:
        return _percentile(self.tick_us, q)

    def summary(self) -> dict:
        return {"outcome": self.outcome, "reason": self.reason, "final_state": self.final_state,
                "skills": [list(s) for s in self.skills], "anomalies": self.anomalies,
                "recoveries": self.recoveries, "ticks": self.ticks, "duration_s": self.duration_s,
                "tick_us": {"p50": self.tick_percentile_us(50), "p99": self.tick_percentile_us(99)},
                "work_us": {"p50": _percentile(self.work_us, 50), "p99": _percentile(self.work_us, 99)},
                "overruns": self.overruns, "late_ticks": self.late_ticks, "events": self.events,
                "path": None if self.path is None else str(self.path)}


def _path(writer):
    path = getattr(writer, "path", None)
    return None if path is None else Path(path)


def _percentile(values, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def _call(where, fn, *args):
    """fn(*args), an exception in it turned into UserCodeError naming `where`: a string, or
    (template, owner) formatted only then, since most calls are per tick and never fail."""
    try:
        return fn(*args)
    except (SensorTimeout, ForceLimitExceeded, DriverError, UserCodeError, KeyboardInterrupt):
        raise
    except Exception as exc:  # user code: name the culprit, the trial fails safe
        if not isinstance(where, str):
            template, owner = where
            where = template.format(getattr(owner, "name", owner))
        raise UserCodeError(f"exception in {where}: {type(exc).__name__}: {exc}") from exc


def _plugin_values(plugin):
    """`plugin.values()`, one value per column of its own (a dict in its column order); an
    exception in it, or another count of values, is a UserCodeError naming the plugin."""
    values = _call(("plugin {}.values", plugin), plugin.values)
    if isinstance(values, dict):
        values = [values.get(c, math.nan) for c in plugin.columns]
    try:
        count = len(values)
    except TypeError:
        count = None
    if count != len(plugin.columns):
        got = f"{count} values" if count is not None else repr(values)
        raise UserCodeError(f"plugin {plugin.name}.values() returned {got} for its {len(plugin.columns)} "
                            f"columns {tuple(plugin.columns)}: one value per column")
    return values


def _sendable(sp) -> bool:
    """A Setpoint whose pose (and wrench) are finite: what the controller may act on."""
    return (isinstance(sp, Setpoint) and bool(np.isfinite(sp.pose).all())
            and (sp.wrench is None or bool(np.isfinite(sp.wrench).all())))


def _setpoint_problem(sp) -> str:
    if not isinstance(sp, Setpoint):
        return f"{sp!r} where a controllers.Setpoint goes"
    field = "pose" if not np.isfinite(sp.pose).all() else "wrench"
    return f"a Setpoint whose {field} is not finite ({np.asarray(getattr(sp, field)).tolist()})"


def _check_plugin_rates(plugins, rate_hz: float) -> None:
    """Refuse, before the arm moves, a plugin made for another tick rate (its `rate_hz`): an
    introspector of a 200 Hz library fed 1 kHz ticks counts five times the frames, and its
    skills run over their overtime."""
    for p in plugins:
        rate = getattr(p, "rate_hz", None)
        if rate is not None and abs(float(rate) - rate_hz) > 1e-9 * rate_hz:
            raise ValueError(f"plugin {p.name} is made for ticks at {float(rate):g} Hz, the trial runs at "
                             f"{rate_hz:g} Hz: run the trial at {float(rate):g} Hz, or give it a plugin made for "
                             f"{rate_hz:g} Hz (an introspector: of a library trained on trials recorded at that rate)")


class Executor:
    """Runs one trial; see `run_trial` for the arguments."""

    def __init__(self, sensor, arm, task, plugins=(), recorder=None, controller=None,
                 recoveries=None, scheduler=None, rate_hz=1000.0, max_duration_s=None,
                 read_timeout=0.1, meta=None, anomaly=None, zero_sensor=True, ground_truth=None):
        self.sensor, self.arm, self.task = sensor, arm, task
        self.plugins = list(plugins)
        self.rate_hz = float(rate_hz)
        self.controller = controller or HybridController(period_s=1.0 / self.rate_hz)
        self.recoveries = recoveries or RecoveryRegistry()
        self.recoveries.check_task(task)
        self.recoveries.check_kinds(self.plugins)
        _check_plugin_rates(self.plugins, self.rate_hz)
        for p in self.plugins:
            check = getattr(p, "check_task", None)   # a plugin need not subclass fsm.Plugin
            if check is not None:
                check(task)
        self.scheduler = scheduler or Lockstep(self.rate_hz)
        self.max_duration_s = max_duration_s
        self.read_timeout = read_timeout
        self.recorder = recorder
        self.meta = dict(meta or {})
        self.anomaly = anomaly        # ground truth label (kind, onset_s) for the recording
        self.zero_sensor = zero_sensor
        self.ground_truth = ground_truth

    # --- set-up ----------------------------------------------------------------------------------
    def _open_writer(self):
        if self.recorder is None:
            return None
        columns = [c for p in self.plugins for c in p.columns]
        if len(set(columns)) != len(columns):
            raise ValueError(f"plugins declare repeated recording columns: {columns}")
        meta = {"task": self.task.name, **self.task.meta, **self.meta}
        w = self.recorder(self.rate_hz, extra_columns=columns, meta=meta)
        if self.anomaly is not None:
            w.set_anomaly(*self.anomaly)
        return w

    def run(self) -> TrialResult:
        chart = build_chart(self.task)
        self.chart = chart
        self.log = TrialLog(self._open_writer())
        self._recorded = [p for p in self.plugins if p.columns]   # plugins with recorded columns
        self._segments: list = []
        self._attempts: dict = {}
        self._anomalies = 0
        self._recoveries = 0
        # doubles, 8 bytes a tick each (a list's float objects took 32: 230 MB an hour at 1 kHz)
        self._tick_us = array("d")
        self._work_us = array("d")
        self._index = 0
        self._t0 = None
        self._t = 0.0
        outcome, reason = "aborted", None
        # the loop makes no reference cycles; a collector pass would stall a tick for milliseconds
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            outcome, reason = self._loop()
        except (SensorTimeout, ForceLimitExceeded, DriverError, UserCodeError) as exc:
            outcome = "failure"
            reason = (f"sensor timeout: {exc}" if isinstance(exc, SensorTimeout)
                      else f"driver error: {exc}" if isinstance(exc, DriverError) else str(exc))
        except RateMismatch as exc:   # the loop was misconfigured: the trial says nothing of the task
            outcome, reason = "aborted", str(exc)
        except BaseException as exc:  # KeyboardInterrupt or a bug: stop, record, re-raise
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            self._fail_safe("aborted", reason)
            result = self._result("aborted", reason)   # the plugins' trial ends too (e.g. a telemetry file closed)
            if isinstance(exc, KeyboardInterrupt):
                raise TrialInterrupted(result) from exc
            raise
        finally:
            if gc_was_enabled:
                gc.enable()
        if outcome != "success":
            self._fail_safe(outcome, reason)
        else:
            self._close(outcome, None)
        return self._result(outcome, reason)

    # --- the loop --------------------------------------------------------------------------------
    def _loop(self):
        self.sensor.start()
        if self.zero_sensor:
            self.sensor.zero()
            # a streaming driver may still hold samples taken before the tare: drop them
            for _ in range(int(round(ZERO_SETTLE_S * self.rate_hz))):
                self.sensor.read(timeout=self.read_timeout)
        self.controller.reset()
        self.scheduler.start()
        period_check = PeriodCheck(self.rate_hz)
        previous = None
        self._skill = self.task.skills[0]
        self._phase, self._recovery, self._rctx, self._t_phase = "start", None, None, 0.0
        self._recovery_name = None   # "recovery NAME of SKILL", for the messages of a failing one
        while True:
            self.scheduler.wait()
            tick_start = time.perf_counter()
            sample = self.sensor.read(timeout=self.read_timeout)
            read_end = time.perf_counter()
            if sample.status:  # the device says this reading is not a measurement: never use it
                raise SensorFault(f"sensor sample {sample.seq} carries status 0x{sample.status:08x} "
                                  "(the device flags it: saturated, not ready or in error)")
            if not np.isfinite(sample.wrench).all():   # a dropped frame some drivers report as NaN
                raise SensorFault(f"sensor sample {sample.seq} holds {_not_finite(sample.wrench, WRENCH_NAMES)}: "
                                  "no measurement to control from")
            if previous is not None and sample.t - previous.t > self.read_timeout:
                # nothing controlled the arm meanwhile, and the skills' clock jumps by the gap
                raise SensorTimeout(f"samples {previous.seq} and {sample.seq} are {sample.t - previous.t:.3g} s "
                                    f"apart, more than the read timeout ({self.read_timeout:g} s): the loop "
                                    "stalled and the stream's queue dropped what it took meanwhile")
            previous = sample
            period_check.add(sample.t)
            ended = self._tick(sample)
            tick_end = time.perf_counter()
            self._tick_us.append((tick_end - tick_start) * 1e6)
            self._work_us.append((tick_end - read_end) * 1e6)
            if ended is None and self.max_duration_s is not None and self._t >= self.max_duration_s:
                self._send("failed", self._skill.name, reason="trial timeout")
                ended = "failure", f"trial not done within {self.max_duration_s} s"
            if ended is not None:
                period_check.finish()
                return ended

    def _tick(self, sample):
        """One tick after the sensor read; (outcome, reason) once the trial has ended, else None."""
        ctrl, writer, skill = self.controller, self.log.writer, self._skill
        state = self.arm.state()
        if not np.isfinite(state.pose).all():
            raise DriverError(f"arm state holds {_not_finite(state.pose, POSE_NAMES)}: no measured pose "
                              "to control from")
        if self._t0 is None:
            self._t0 = sample.t
        t = self._t = sample.t - self._t0
        wrench = ctrl.contact_wrench(sample, state)
        if self._phase == "start":  # (re)entering a skill on this tick
            obs = Observation(self._index, t, 0.0, sample, state, wrench, skill.name, "skill")
            _call(f"{skill.name}.start", skill.start, obs)
            ctrl.begin(sample, state, tare=skill.tare)
            if skill.tare:
                wrench = obs.wrench = ctrl.contact_wrench(sample, state)
            self._start_segment(skill.name)
            for p in self.plugins:
                _call(f"plugin {p.name}.on_skill_start", p.on_skill_start, skill.name, obs)
            self._phase, self._t_phase = "skill", t
        in_skill = self._phase == "skill"
        obs = Observation(self._index, t, t - self._t_phase, sample, state, wrench,
                          skill.name if in_skill else None, self._phase)
        finished, result = False, None
        if in_skill:
            sp = _call(("{}.setpoint", skill), skill.setpoint, obs)
        else:
            self._rctx.obs = obs
            sp, result, finished = self._advance_recovery(self._recovery)
        if not finished:
            if not _sendable(sp):
                where = f"{skill.name}.setpoint" if in_skill else self._recovery_name
                raise UserCodeError(f"{where} gave {_setpoint_problem(sp)}; the arm is stopped instead")
            obs.command = ctrl.step(sample, state, sp, wrench)
            ctrl.send(self.arm, obs.command)
        events = []
        for p in self.plugins:
            ev = _call(("plugin {}.on_tick", p), p.on_tick, obs)
            if ev is not None:
                if not isinstance(ev, Event):
                    raise UserCodeError(f"plugin {p.name}.on_tick returned {ev!r}, not an Event or None")
                events.append(ev)
        if writer is not None:
            writer.append(t, sample.wrench, state.pose, self._recorded_values())
        self._index += 1
        return self._decide(obs, events, finished, result)

    def _recorded_values(self):
        """The plugins' recorded values of this tick; one plugin's pass as they are (the writer
        reuses the text of a tuple it has just written)."""
        rec = self._recorded
        if not rec:
            return None
        if len(rec) == 1:
            return _plugin_values(rec[0])
        return [v for p in rec for v in _plugin_values(p)]

    def _decide(self, obs, events, finished, result):
        """Turn this tick's completion test, plugin events and recovery result into chart events."""
        task, skill = self.task, self._skill
        failed = anomaly = None
        if events:
            failed = next((e for e in events if e.name == "failed"), None)
            # an anomaly that names its kind wins over one that does not (it selects the recovery)
            anomalies = sorted((e for e in events if e.name == "anomaly"), key=lambda e: e.kind is None)
            anomaly = anomalies[0] if anomalies else None
        if failed is not None:
            self._send("failed", skill.name, reason=failed.reason, source=failed.source)
            return "failure", f"{failed.source}: {failed.reason}"
        if self._phase == "skill":
            if _call(("{}.done", skill), skill.done, obs):
                self._send("done", skill.name)
                if self.chart.state_id == "success":
                    return "success", None
                self._skill, self._phase = task.skill(self.chart.state_id), "start"
            elif anomaly is not None:
                return self._start_recovery(obs, anomaly)
            elif obs.t_skill > skill.timeout_s:
                self._send("failed", skill.name, reason="timeout")
                return "failure", f"skill {skill.name} not done within {skill.timeout_s} s"
        elif finished:
            if result is False:
                self._send("failed", skill.name, reason="recovery gave up")
                return "failure", f"{self._recovery_name} gave up"
            resume = skill.name if result is True or result is None else result
            if resume not in task.skill_names:
                raise UserCodeError(f"{self._recovery_name} returned {result!r}: not True, "
                                    f"False, None or a skill of {task.skill_names}")
            self.chart.resume = resume
            self._recoveries += 1
            self._send("recovered", skill.name, resume=resume)
            self._skill, self._phase = task.skill(resume), "start"
        return None

    def _start_recovery(self, obs, anomaly):
        skill, task = self._skill, self.task
        attempt = self._attempts.get(skill.name, 0) + 1
        self._attempts[skill.name] = attempt
        self._anomalies += 1
        fn = self.recoveries.lookup(skill.name, anomaly.kind) if attempt <= task.max_retries else None
        # the event names the recovery the anomaly's skill and kind chose
        self._send("anomaly", skill.name, kind=anomaly.kind, reason=anomaly.reason, source=anomaly.source,
                   attempt=attempt, recovery=None if fn is None else getattr(fn, "__name__", repr(fn)))
        if fn is None:
            self._send("failed", skill.name, reason="retries exhausted")
            return "failure", (f"anomaly in {skill.name} persisted after {task.max_retries} "
                               f"recoveries: {anomaly.reason}")
        start_pose = getattr(skill, "start_pose", None)
        if start_pose is None:   # a skill's own start() that skipped Skill.start
            raise UserCodeError(f"skill {skill.name} has no start_pose to recover to: its start(obs) must "
                                "call Skill.start(obs) (super().start(obs))")
        self._rctx = RecoveryContext(self.sensor, self.arm, self.controller, skill, anomaly,
                                     attempt, self.log, obs, task, np.array(start_pose, float))
        self._recovery_name = f"recovery {getattr(fn, '__name__', fn)} of {skill.name}"
        self._recovery = _call(self._recovery_name, fn, self._rctx)
        self.controller.begin(obs.sample, obs.state)
        self._start_segment("recovering")
        self._phase, self._t_phase = "recovering", obs.t
        return None

    def _advance_recovery(self, recovery):
        """(set-point, result, finished) for one recovery tick."""
        if not inspect.isgenerator(recovery):
            return None, recovery, True
        try:
            return next(recovery), None, False
        except StopIteration as stop:
            return None, stop.value, True
        except (SensorTimeout, ForceLimitExceeded, DriverError, UserCodeError):
            raise
        except Exception as exc:
            raise UserCodeError(f"exception in {self._recovery_name}: "
                                f"{type(exc).__name__}: {exc}") from exc

    # --- bookkeeping -----------------------------------------------------------------------------
    def _send(self, event: str, skill: str, **info) -> None:
        self.log.add(self._t, event, skill, **{k: v for k, v in info.items() if v is not None})
        self.chart.send(event)

    def _start_segment(self, name: str) -> None:
        if self._segments:
            self._segments[-1][2] = self._index
        self._segments.append([name, self._index, None])
        if self.log.writer is not None:
            self.log.writer.update_meta(events=self.log.events)
            self.log.writer.start_skill(name)

    def _fail_safe(self, outcome: str, reason: str) -> None:
        try:
            self.arm.stop()
        except Exception as exc:  # still record what happened
            reason = f"{reason}; arm.stop raised {type(exc).__name__}: {exc}"
        if getattr(self.chart, "state_id", None) not in ("success", "failure"):
            try:
                self.log.add(self._t, "failed", self.chart.state_id, reason=reason)
                self.chart.send("failed")
            except Exception:  # the chart may already be final
                pass
        self._close(outcome, reason)

    def _close(self, outcome: str, reason: str | None) -> None:
        w = self.log.writer
        if w is not None:
            if self.ground_truth is not None:
                try:
                    truth = dict(self.ground_truth(0.0 if self._t0 is None else self._t0))
                    if truth.get("anomaly") is not None:
                        w.set_anomaly(*truth["anomaly"])
                    w.update_meta(ground_truth=truth)
                except Exception as exc:  # the trial's own outcome still gets recorded
                    w.update_meta(ground_truth_error=f"{type(exc).__name__}: {exc}")
            w.update_meta(events=self.log.events, failure_reason=reason, ticks=self._index,
                          anomalies=self._anomalies, recoveries=self._recoveries,
                          sensor_stats=_safe_stats(self.sensor), arm_stats=_safe_stats(self.arm))
            w.finish(outcome)

    def _result(self, outcome, reason) -> TrialResult:
        if self._segments:
            self._segments[-1][2] = self._index
        work = np.array(self._work_us)
        res = TrialResult(outcome, reason, self.chart.state_id, [tuple(s) for s in self._segments],
                          self.log.events, self._anomalies, self._recoveries, self._index, self._t,
                          np.array(self._tick_us), work, self.scheduler.overruns,
                          int(np.sum(work > 1e6 / self.rate_hz)),
                          _path(self.log.writer),
                          0.0 if self._t0 is None else float(self._t0))
        for p in self.plugins:
            try:
                p.on_trial_end(res)
            except Exception as exc:
                res.events.append({"t": self._t, "event": "plugin_error", "skill": None,
                                   "reason": f"{p.name}.on_trial_end: {type(exc).__name__}: {exc}"})
        return res


def _safe_stats(sensor) -> dict:
    try:
        return dict(sensor.stats)
    except Exception:
        return {}


def run_trial(sensor, arm, task, plugins=(), recorder=None, controller=None, recoveries=None,
              scheduler=None, rate_hz=1000.0, max_duration_s=None, read_timeout=0.1, meta=None,
              anomaly=None, zero_sensor=True, ground_truth=None) -> TrialResult:
    """Run `task` once on `sensor` and `arm` and return what happened.

    plugins: per-tick Plugin objects (e.g. IntrospectionPlugin); recorder: None for no recording,
    or a callable `recorder(rate_hz, extra_columns=[...], meta={...})` that opens the trial's
    writer (append, start_skill, set_anomaly, update_meta, finish and a `path`), e.g.
    `functools.partial(introspection.datasets.TrialWriter, folder)`; controller: a
    HybridController (default gains at `rate_hz`); recoveries: a RecoveryRegistry (default: back off
    and retry); scheduler: Lockstep (default, simulation) or FixedRate (real time);
    max_duration_s: fail the trial if not done by then; read_timeout: seconds the sensor may stay
    silent; meta: extra metadata for the recording; anomaly: (kind, onset_s) ground-truth label;
    zero_sensor: tare the sensor before the first tick and drop the next 20 ms of samples (the
    recording then starts near zero);
    ground_truth: a callable(t0) -> dict called as the trial ends, recorded in meta["ground_truth"],
    its "anomaly" (kind, onset_s on the trial's clock; t0 is the first sample's driver time)
    setting the recording's anomaly label.
    The arm is stopped on every failure; the sensor is started but not closed.
    """
    return Executor(sensor, arm, task, plugins, recorder, controller, recoveries, scheduler,
                    rate_hz, max_duration_s, read_timeout, meta, anomaly, zero_sensor,
                    ground_truth).run()
