"""The in-memory trial: signals at a fixed rate, skill segments, outcome, anomaly label, metadata."""
from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from introspection.features import POSE_NAMES, WRENCH_NAMES

OUTCOMES = ("success", "failure", "aborted")
# the segment name under which the executor records a recovery behaviour; it is no skill
RECOVERY_SEGMENT = "recovering"
# The time stamps' spacing may differ from 1/rate_hz by this factor either way: the common rates
# (100, 125, 200, 250, 500, 1000 Hz) lie a factor 1.25 or more apart, and a driver that stamps
# arrival times on a busy host or drops a few samples stays within a few percent (sample_period).
PERIOD_TOLERANCE = 1.2
PERIOD_WINDOW = 20  # samples averaged per window in sample_period
# No force [N], torque [N m] or pose [m, rad] a robot records comes near this, in any unit it might
# be recorded in (a pose in nanometres is 1e9 per metre): a finite value beyond it is a corrupted
# sample (byte order, a garbled field), and one would swamp its channel's standardisation
IMPLAUSIBLE = 1e12


def implausible_values(values: np.ndarray, columns, first: int = 0) -> str | None:
    """The first finite value of a (T, 6) signal beyond IMPLAUSIBLE, as "fz = 1e+30 at sample
    130", and how many samples hold one; None when there is none (NaN and inf mark missing samples)."""
    values = np.asarray(values, float)
    with np.errstate(invalid="ignore"):
        big = np.isfinite(values) & (np.abs(values) > IMPLAUSIBLE)
    if not big.any():
        return None
    i, j = np.argwhere(big)[0]
    count = int(big.any(axis=1).sum())
    return (f"{columns[j]} = {values[i, j]:g} at sample {first + i}"
            + (f" ({count} samples hold such values)" if count > 1 else "")
            + ": no measurement (a corrupted sample?); correct it, or mark it missing with NaN")


def sample_period(t: np.ndarray) -> float:
    """The recording's sample spacing [s]: the median over windows of PERIOD_WINDOW samples of
    their mean spacing. Averaging over a window absorbs the bursts of a driver that drains a
    backlog (time stamps microseconds apart after a stall); the median ignores the windows that
    hold a stall or dropped samples. The executor checks a live stream the same way."""
    k = min(PERIOD_WINDOW, len(t) - 1)
    return float(np.median((t[k:] - t[:-k]) / k))


def refuse_implausible(trial, seg, with_pose: bool) -> None:
    """A ValueError naming the trial, skill, channel and sample where a segment's wrench (or, with
    `with_pose`, pose) holds an implausible value (`implausible_values`)."""
    for signal, columns in ((trial.wrench, WRENCH_NAMES), (trial.pose, POSE_NAMES))[:2 if with_pose else 1]:
        why = implausible_values(signal[seg.slice], columns, seg.start)
        if why:
            raise ValueError(f"trial {trial.name!r}: skill {seg.name!r}: {why}")


class TrialError(ValueError):
    """A trial (folder, file or field) that cannot be read or is inconsistent."""


def read_json(path: Path, missing: str = "file missing"):
    """A JSON file's document; a missing or broken file is a TrialError naming it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TrialError(f"{path}: {missing}") from None
    except json.JSONDecodeError as exc:
        raise TrialError(f"{path}: not valid JSON ({exc})") from None


@dataclass(frozen=True)
class Segment:
    """One skill of a trial: samples ``start`` (inclusive) to ``end`` (exclusive)."""

    name: str
    start: int
    end: int

    def __len__(self) -> int:
        return self.end - self.start

    @property
    def slice(self) -> slice:
        return slice(self.start, self.end)


def segments_from_labels(labels) -> list[Segment]:
    """The skill segments of a per-row skill column (a logger's table): one Segment per run of
    equal names; rows whose label is no name ("", None, NaN: an empty cell) belong to no skill. A
    label of another type (a number, bytes) is a TypeError."""
    segments, start = [], 0
    labels = list(labels)
    for i, label in enumerate(labels):
        if not (isinstance(label, str) or label is None or (isinstance(label, float) and label != label)):
            raise TypeError(f"segments_from_labels: row {i}'s label is {_described(label)}, not a skill name: "
                            "give names as text (decode bytes, map numeric codes to names), empty where none")
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            if isinstance(labels[start], str) and labels[start]:
                segments.append(Segment(str(labels[start]), start, i))
            start = i
    return segments


@dataclass
class Trial:
    name: str
    rate_hz: float
    t: np.ndarray                 # (T,) seconds
    wrench: np.ndarray            # (T, 6) fx fy fz mx my mz
    pose: np.ndarray              # (T, 6) x y z roll pitch yaw (all NaN where not recorded)
    skills: list[Segment] = field(default_factory=list)
    outcome: str = "success"
    anomaly: dict | None = None   # {"kind": str, "onset_s": float} or None
    meta: dict = field(default_factory=dict)
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    source: Path | None = None

    def __len__(self) -> int:
        return len(self.t)

    @property
    def skill_names(self) -> list[str]:
        return [s.name for s in self.skills]

    def segments(self, name: str) -> list[Segment]:
        """Every segment of the skill ``name`` (a recovery may run a skill more than once)."""
        return [s for s in self.skills if s.name == name]

    def segment(self, name: str) -> slice:
        """The sample slice of the skill ``name``; raises KeyError if absent, ValueError if repeated."""
        found = self.segments(name)
        if not found:
            raise KeyError(f"trial {self.name!r} has no skill {name!r} (has {self.skill_names})")
        if len(found) > 1:
            raise ValueError(f"trial {self.name!r} runs skill {name!r} {len(found)} times; "
                             "use segments(name)")
        return found[0].slice

    def skill_arrays(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, wrench, pose) of the skill ``name``."""
        sl = self.segment(name)
        return self.t[sl], self.wrench[sl], self.pose[sl]

    def first(self, seconds: float) -> "Trial":
        """The trial as if its recording had ended ``seconds`` after its first sample: the samples
        before then, each skill cut there, the skills that start later dropped."""
        if not seconds > 0:
            raise ValueError(f"trial {self.name!r}: a window of {seconds!r} s holds no sample; give a positive length")
        end = int(np.searchsorted(self.t - self.t[0], seconds, side="left")) if len(self.t) else 0
        skills = [Segment(s.name, s.start, min(s.end, end)) for s in self.skills if s.start < end]
        extra = {k: v[:end] for k, v in self.extra.items()}
        return replace(self, t=self.t[:end], wrench=self.wrench[:end], pose=self.pose[:end],
                       skills=skills, extra=extra)

    @property
    def periods_without_rows(self) -> int:
        """Sample periods that `t` spans beyond its rows: samples dropped without a NaN row left in
        their place (the models and onsets count rows, `first` and the length-matched AUC read t)."""
        if len(self.t) < 2:
            return 0
        return max(int(round((self.t[-1] - self.t[0]) * self.rate_hz)) - (len(self.t) - 1), 0)

    def without_short_skills(self, min_samples: int) -> "Trial":
        """A copy without the skills shorter than ``min_samples`` (HIRO's one-sample align)."""
        return replace(self, skills=[s for s in self.skills if len(s) >= min_samples])

    @property
    def not_nominal(self) -> str | None:
        """Why the trial is no nominal recording (an anomaly label, an outcome other than
        success), or None when it is one."""
        reasons = [f"outcome {self.outcome}"] if self.outcome != "success" else []
        if self.anomaly:
            reasons.append(f"labelled anomalous: {self.anomaly.get('kind')}")
        return ", ".join(reasons) or None

    @property
    def has_pose(self) -> bool:
        return bool(len(self.pose)) and bool(np.isfinite(self.pose).all())

    def validate(self, where: str | None = None) -> "Trial":
        """Check types, shapes, the time axis against the rate, skill indices, outcome and anomaly;
        return self. NaN rows in the wrench or pose are allowed (a dropped or unrecorded sample); a
        finite value beyond IMPLAUSIBLE is not."""
        where = where or f"trial {self.name!r}"
        self.check_arrays(where)
        for label, arr, columns in (("wrench", self.wrench, WRENCH_NAMES), ("pose", self.pose, POSE_NAMES)):
            why = implausible_values(arr, columns)
            if why:
                raise TrialError(f"{where}: {label} {why}")
        n = len(self.t)
        rate = self.rate_hz
        if isinstance(rate, bool) or not isinstance(rate, numbers.Real) or not (np.isfinite(rate) and rate > 0):
            raise TrialError(f"{where}: rate_hz must be a positive number, got {rate!r}")
        if n and not np.isfinite(self.t).all():
            raise TrialError(f"{where}: t holds non-finite values (a dropped sample keeps its time; its "
                             "wrench and pose are NaN)")
        if n > 1:
            bad = np.flatnonzero(np.diff(self.t) <= 0)
            if bad.size:
                before, after = float(self.t[bad[0]]), float(self.t[bad[0] + 1])
                raise TrialError(f"{where}: t is not increasing at sample {bad[0] + 1} ({before!r} s then "
                                 f"{after!r} s): rows out of order (sort them), or a clock that restarted "
                                 "(shift the later times to run on from the earlier ones)")
            self._check_period(where)
        if not isinstance(self.skills, list):
            raise TrialError(f"{where}: skills must be a list of Segment, got {_described(self.skills)}")
        prev_end = 0
        for i, s in enumerate(self.skills):
            if not isinstance(s, Segment):
                raise TrialError(f"{where}: skills[{i}] must be a Segment(name, start, end), got {_described(s)}")
            if not isinstance(s.name, str) or not s.name:
                raise TrialError(f"{where}: skills[{i}] needs a non-empty name, got {s.name!r}")
            if not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in (s.start, s.end)):
                raise TrialError(f"{where}: skills[{i}] ({s.name}) needs whole-number sample indices, "
                                 f"got start={s.start!r}, end={s.end!r}")
            if not (0 <= s.start <= s.end <= n):
                raise TrialError(f"{where}: skills[{i}] ({s.name}) has start={s.start}, end={s.end}, "
                                 f"outside 0..{n} or reversed")
            if s.start < prev_end:
                raise TrialError(f"{where}: skills[{i}] ({s.name}) starts at {s.start}, before the "
                                 f"previous skill ends ({prev_end})")
            prev_end = s.end
        if self.outcome not in OUTCOMES:
            raise TrialError(f"{where}: outcome {self.outcome!r} is not one of {OUTCOMES}")
        if self.anomaly is not None:
            if not isinstance(self.anomaly, dict) or not isinstance(self.anomaly.get("kind"), str):
                raise TrialError(f"{where}: anomaly must be null or {{'kind': str, 'onset_s': number}}, "
                                 f"got {self.anomaly!r}")
            onset = self.anomaly.get("onset_s")
            if onset is not None and (isinstance(onset, bool) or not isinstance(onset, (int, float))):
                raise TrialError(f"{where}: anomaly.onset_s must be a number or null, got {onset!r}")
            if onset is not None and not (math.isfinite(onset) and onset >= 0):
                raise TrialError(f"{where}: anomaly.onset_s must be seconds from the trial's first sample "
                                 f"(0 or more), got {onset!r}")
        return self

    def check_arrays(self, where: str | None = None) -> "Trial":
        """Check that the name is text and t, wrench, pose and the extra columns numpy arrays of
        numbers of the trial's shapes (the part of `validate` that training and evaluation need);
        return self."""
        where = where or f"trial {self.name!r}"
        if not isinstance(self.name, str) or not self.name:   # results and libraries are keyed by it
            raise TrialError(f"{where}: the name must be non-empty text, got {_described(self.name)}")
        if not isinstance(self.t, np.ndarray) or self.t.ndim != 1:
            raise TrialError(f"{where}: t must be a 1-D numpy array of seconds, got {_described(self.t)}")
        n = len(self.t)
        arrays = [("wrench", self.wrench, (n, 6)), ("pose", self.pose, (n, 6))]
        if not isinstance(self.extra, dict):
            raise TrialError(f"{where}: extra must be a dict of column name to array, got {_described(self.extra)}")
        arrays += [(f"extra column {col!r}", arr, (n,)) for col, arr in self.extra.items()]
        for label, arr, shape in arrays:
            if not isinstance(arr, np.ndarray):
                what = " (all NaN where not recorded)" if label == "pose" else ""
                raise TrialError(f"{where}: {label} must be a numpy array of shape {shape}{what}, "
                                 f"got {_described(arr)}")
            if arr.shape != shape:
                named = {"wrench": f" ({' '.join(WRENCH_NAMES)})",
                         "pose": f" ({' '.join(POSE_NAMES)}: convert a quaternion to roll, pitch, yaw)"}
                raise TrialError(f"{where}: {label} has shape {arr.shape}, expected {shape}"
                                 f"{named.get(label, '')}")
            if arr.dtype.kind not in "fiu":   # text or objects: the writer and the models read floats
                raise TrialError(f"{where}: {label} must hold numbers, got dtype {arr.dtype}: convert it "
                                 "with .astype(float)")
        if self.t.dtype.kind not in "fiu":
            raise TrialError(f"{where}: t must hold numbers, got dtype {self.t.dtype}: convert it with .astype(float)")
        return self

    def _check_period(self, where: str) -> None:
        """Refuse time stamps whose spacing does not match rate_hz (`sample_period`): the rate
        turns sample counts into seconds everywhere (features, labels, onsets)."""
        period, expected = sample_period(self.t), 1.0 / self.rate_hz
        ratio = period / expected
        if 1 / PERIOD_TOLERANCE <= ratio <= PERIOD_TOLERANCE:
            return
        if 1000 / PERIOD_TOLERANCE <= ratio <= 1000 * PERIOD_TOLERANCE:
            cause = "t looks like milliseconds: give it in seconds"
        else:
            cause = (f"the recording's rate is about {1 / period:.4g} Hz: set rate_hz to it, or correct "
                     "the time stamps")
        raise TrialError(f"{where}: rate_hz is {self.rate_hz:g} (samples {expected * 1e3:.4g} ms apart) but "
                         f"t is spaced {period * 1e3:.4g} ms: {cause}")


def _described(value) -> str:
    """A value for an error message: its type, and the value itself when short."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    text = repr(value)
    return f"{type(value).__name__} {text}" if len(text) <= 40 else type(value).__name__


def checked_trials(trials, what: str = "trials") -> list[Trial]:
    """`trials` as a list of Trial, their arrays checked (`Trial.check_arrays`); a folder, one Trial or
    anything else that is no collection of them is a TypeError saying what to pass."""
    if isinstance(trials, (str, Path)):
        raise TypeError(f"{what}: a list of Trial is needed, got the path {str(trials)!r}: read it with "
                        "introspection.datasets.load_trials(folder)")
    if isinstance(trials, Trial):
        raise TypeError(f"{what}: a list of Trial is needed, got one Trial ({trials.name!r}): pass [trial]")
    try:
        trials = list(trials)
    except TypeError:
        raise TypeError(f"{what}: a list of Trial is needed, got {_described(trials)}") from None
    for i, trial in enumerate(trials):
        if not isinstance(trial, Trial):
            raise TypeError(f"{what}[{i}] is {_described(trial)}, not a Trial (introspection.datasets.Trial)")
        trial.check_arrays()
    return trials


def not_nominal(trials) -> list[str]:
    """Each of `trials` that is no nominal recording, as "NAME (why)" (`Trial.not_nominal`)."""
    return [f"{t.name} ({t.not_nominal})" for t in trials if t.not_nominal]
