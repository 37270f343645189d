"""The anomaly threshold: the statistic a trial is flagged on, and its calibration.

Online, a frame is anomalous when its score z(t) = (mu(t) - c(t)) / sigma(t) exceeds the
library's threshold, and the introspection plugin raises an anomaly after `consecutive` anomalous
frames in a row of one skill segment. The same decision offline: a segment's statistic is the
largest, over its frames past the model order, of the smallest z over `consecutive` frames in a
row ending there; a trial's statistic is the largest over its segments; the trial is flagged when
its statistic exceeds the threshold.

Split-conformal calibration (`conformal_threshold`): given the statistics of n held-out nominal
trials, exchangeable with a new nominal trial, the threshold is their ceil((n + 1)(1 - A))-th
smallest value, and then P(new nominal trial flagged) <= A. With fewer than 1/A - 1 trials that
order statistic does not exist: the threshold is then their largest value, which bounds the rate by
1/(n + 1) (> A), and the calibration says so (`bound`). See docs/algorithm.md for how the held-out
statistics are made and what the guarantee assumes.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

SCHEMES = ("conformal", "paper")


def streak_minimum(z: np.ndarray, consecutive: int) -> np.ndarray:
    """The smallest of each run of `consecutive` values in a row, at the run's last index."""
    z = np.asarray(z, dtype=float)
    if consecutive <= 1 or len(z) < consecutive:
        return z if consecutive <= 1 else np.empty(0)
    return np.lib.stride_tricks.sliding_window_view(z, consecutive).min(axis=1)


def segment_statistic(z: np.ndarray, order: int, consecutive: int) -> float:
    """A segment's statistic from its frame scores z (frame i after i + 1 frames): frames up to
    the model order are conditioned on and never anomalous; -inf when no run of `consecutive`
    scored frames fits."""
    runs = streak_minimum(np.asarray(z, dtype=float)[order:], consecutive)
    return float(runs.max()) if runs.size else -math.inf


def conformal_threshold(statistics, false_alarm_rate: float) -> tuple[float, float]:
    """(threshold, bound on the false-alarm rate) from held-out nominal statistics."""
    s = np.sort(np.asarray(list(statistics), dtype=float))
    if not s.size:
        raise ValueError("conformal_threshold: no held-out statistic to calibrate on")
    if not 0 < false_alarm_rate < 1:
        raise ValueError(f"false_alarm_rate must lie in (0, 1), got {false_alarm_rate!r}")
    n = len(s)
    rank = math.ceil((n + 1) * (1 - false_alarm_rate))
    if rank <= n:
        return float(s[rank - 1]), float(false_alarm_rate)
    return float(s[-1]), 1.0 / (n + 1)


@dataclass
class Calibration:
    """A library's operating point.

    scheme: "conformal" (threshold from held-out trial statistics at `false_alarm_rate`) or
    "paper" (mu(t) - k sigma(t)); threshold: the z above which a frame is anomalous; bound: the
    false-alarm rate the calibration guarantees per nominal trial (None for "paper"); scores:
    per skill, the held-out statistic of each calibration trial (by trial name).
    """

    scheme: str
    threshold: float
    consecutive: int
    false_alarm_rate: float | None = None
    bound: float | None = None
    n_trials: int = 0
    scores: dict = field(default_factory=dict)

    def trial_statistics(self) -> dict[str, float]:
        """Each calibration trial's statistic: the largest over the skills it was held out for."""
        out: dict[str, float] = {}
        for per_trial in self.scores.values():
            for name, value in per_trial.items():
                out[name] = max(out.get(name, -math.inf), value)
        return out

    @classmethod
    def fit(cls, scheme: str, scores: dict, consecutive: int, false_alarm_rate: float,
            k: float) -> "Calibration":
        if scheme not in SCHEMES:
            raise ValueError(f"threshold scheme {scheme!r}: choose from {', '.join(SCHEMES)}")
        cal = cls(scheme, float(k), int(consecutive), scores={s: dict(v) for s, v in scores.items()})
        stats = cal.trial_statistics()
        cal.n_trials = len(stats)
        if scheme == "conformal":
            if not stats:
                raise ValueError("conformal calibration needs held-out trials: train on two trials or more")
            cal.threshold, cal.bound = conformal_threshold(stats.values(), false_alarm_rate)
            cal.false_alarm_rate = float(false_alarm_rate)
        return cal

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Calibration":
        try:
            return cls(**d)
        except TypeError as exc:
            raise ValueError(f"calibration: bad fields ({exc})") from None
