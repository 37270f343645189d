"""The in-memory trial: signals at a fixed rate, skill segments, outcome, anomaly label, metadata."""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

OUTCOMES = ("success", "failure", "aborted")
# the segment name under which the executor records a recovery behaviour; it is no skill
RECOVERY_SEGMENT = "recovering"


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
        """Check shapes, the time axis, skill indices, outcome and anomaly; return self."""
        where = where or f"trial {self.name!r}"
        n = len(self.t)
        if self.t.ndim != 1:
            raise TrialError(f"{where}: t must be 1-D, got shape {self.t.shape}")
        for label, arr in (("wrench", self.wrench), ("pose", self.pose)):
            if arr.shape != (n, 6):
                raise TrialError(f"{where}: {label} has shape {arr.shape}, expected ({n}, 6)")
        for col, arr in self.extra.items():
            if arr.shape != (n,):
                raise TrialError(f"{where}: extra column {col!r} has shape {arr.shape}, expected ({n},)")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise TrialError(f"{where}: rate_hz must be a positive number, got {self.rate_hz!r}")
        if n and not np.isfinite(self.t).all():
            raise TrialError(f"{where}: t holds non-finite values")
        if n > 1:
            bad = np.flatnonzero(np.diff(self.t) <= 0)
            if bad.size:
                raise TrialError(f"{where}: t is not increasing at sample {bad[0] + 1} "
                                 f"({self.t[bad[0]]!r} then {self.t[bad[0] + 1]!r})")
        prev_end = 0
        for i, s in enumerate(self.skills):
            if not s.name:
                raise TrialError(f"{where}: skills[{i}] has an empty name")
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
        return self


def not_nominal(trials) -> list[str]:
    """Each of `trials` that is no nominal recording, as "NAME (why)" (`Trial.not_nominal`)."""
    return [f"{t.name} ({t.not_nominal})" for t in trials if t.not_nominal]
