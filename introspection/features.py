"""Feature vectors: wrench (6) and its causal first derivative (6) = 12, "+pose" adds the pose (18).

The derivative is a backward difference times the rate, 0 at the first frame of the sequence given
(a skill segment, or the samples since ``FeatureStream.reset``). A frame with a non-finite wrench
value gives a row of NaN and is skipped: the next finite frame differences against the last finite
one, divided by the number of periods between them. ``FeatureStream`` reproduces ``features`` row by
row exactly (same floating-point operations), so online and offline scores agree.
"""
from __future__ import annotations

import math

import numpy as np

WRENCH_NAMES = ("fx", "fy", "fz", "mx", "my", "mz")
POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


def feature_names(with_pose: bool = False) -> list[str]:
    names = list(WRENCH_NAMES) + ["d" + n for n in WRENCH_NAMES]
    return names + list(POSE_NAMES) if with_pose else names


def feature_dim(with_pose: bool = False) -> int:
    return 18 if with_pose else 12


def _check(name: str, arr, width: int) -> np.ndarray:
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"features: {name} must have shape (T, {width}), got {arr.shape}")
    return arr


def features(wrench, rate_hz: float, pose=None) -> np.ndarray:
    """(T, 12) rows [wrench, d wrench / dt], or (T, 18) with the pose appended when given."""
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"features: rate_hz must be a positive number, got {rate_hz!r}")
    w = _check("wrench", wrench, 6)
    n = len(w)
    if pose is not None:
        p = _check("pose", pose, 6)
        if len(p) != n:
            raise ValueError(f"features: pose has {len(p)} rows, wrench {n}")
        if not np.isfinite(p).all():
            raise ValueError("features: pose holds non-finite values (not recorded for this trial?); "
                             "use a wrench-only configuration")
    out = np.full((n, 18 if pose is not None else 12), np.nan)
    good = np.isfinite(w).all(axis=1)
    idx = np.flatnonzero(good)
    out[idx, :6] = w[idx]
    if idx.size:
        deriv = np.zeros((idx.size, 6))
        if idx.size > 1:
            gap = np.diff(idx)
            diff = w[idx[1:]] - w[idx[:-1]]
            one = gap == 1
            deriv[1:][one] = diff[one] * rate_hz
            deriv[1:][~one] = diff[~one] * rate_hz / gap[~one, None]
        out[idx, 6:12] = deriv
    if pose is not None:
        out[good, 12:] = p[good]
    return out


class FeatureStream:
    """Per-tick features: ``reset()`` at a skill start, then ``update(wrench, pose)`` each tick."""

    def __init__(self, rate_hz: float, with_pose: bool = False):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"FeatureStream: rate_hz must be a positive number, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.with_pose = bool(with_pose)
        self.dim = feature_dim(with_pose)
        self.reset()

    def reset(self) -> None:
        self._prev: list[float] | None = None
        self._gap = 0

    @staticmethod
    def _values(name: str, x) -> list[float]:
        if not (isinstance(x, np.ndarray) and x.dtype == np.float64):
            x = np.asarray(x, dtype=float)
        if x.shape != (6,):
            raise ValueError(f"FeatureStream: {name} must have 6 values, got shape {x.shape}")
        return x.tolist()

    def update(self, wrench, pose=None) -> np.ndarray:
        """The feature row of this tick (a new array); all NaN if the wrench is not finite."""
        # plain Python floats: far cheaper than numpy calls on 6 values, and the same IEEE
        # operations in the same order as the vectorised `features`, so the rows are identical
        w = self._values("wrench", wrench)
        if self.with_pose:
            if pose is None:
                raise ValueError("FeatureStream: this stream includes the pose, pass pose=")
            p = self._values("pose", pose)
        self._gap += 1
        if not all(map(math.isfinite, w)):
            return np.full(self.dim, np.nan)
        rate, prev, gap = self.rate_hz, self._prev, self._gap
        if prev is None:
            d = [0.0] * 6
        elif gap == 1:
            d = [(a - b) * rate for a, b in zip(w, prev)]
        else:
            d = [(a - b) * rate / gap for a, b in zip(w, prev)]
        if self.with_pose:
            if not all(map(math.isfinite, p)):
                raise ValueError(f"FeatureStream: pose holds non-finite values {p}")
            d += p
        self._prev = w
        self._gap = 0
        return np.array(w + d)


def trial_features(trial, skill: str | None = None, with_pose: bool = False) -> np.ndarray:
    """Features of a whole trial, or of its one segment of ``skill`` (derivative restarting there)."""
    if skill is None:
        sl = slice(None)
    else:
        sl = trial.segment(skill)
    pose = trial.pose[sl] if with_pose else None
    if with_pose and not np.isfinite(pose).all():
        raise ValueError(f"trial {trial.name!r}: pose is missing or non-finite, cannot build pose features")
    return features(trial.wrench[sl], trial.rate_hz, pose)


class Standardizer:
    """Per-column mean and standard deviation fitted on training rows; a constant column gets std 1."""

    def __init__(self, mean, std):
        self.mean = np.asarray(mean, dtype=float).copy()
        self.std = np.asarray(std, dtype=float).copy()
        if self.mean.ndim != 1 or self.mean.shape != self.std.shape:
            raise ValueError(f"Standardizer: mean {self.mean.shape} and std {self.std.shape} must be "
                             "1-D of the same length")
        if not (np.isfinite(self.mean).all() and np.isfinite(self.std).all() and (self.std > 0).all()):
            raise ValueError("Standardizer: mean must be finite and std finite and positive")

    @classmethod
    def fit(cls, data) -> "Standardizer":
        """Fit on an array (T, d) or a list of them; rows holding NaN (skipped frames) are ignored."""
        arrays = [np.asarray(a, dtype=float) for a in (data if isinstance(data, (list, tuple)) else [data])]
        if not arrays or any(a.ndim != 2 for a in arrays) or len({a.shape[1] for a in arrays}) != 1:
            raise ValueError("Standardizer.fit: expected 2-D arrays with the same number of columns")
        x = np.concatenate(arrays)
        x = x[~np.isnan(x).any(axis=1)]
        if not len(x):
            raise ValueError("Standardizer.fit: no finite rows to fit on")
        if not np.isfinite(x).all():
            raise ValueError("Standardizer.fit: data holds infinite values")
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        # a (numerically) constant column: dividing by ~0 would blow up, leave it unscaled
        const = std <= 1e-12 * np.maximum(1.0, np.abs(mean))
        std[const] = 1.0
        return cls(mean, std)

    def transform(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != len(self.mean):
            raise ValueError(f"Standardizer: data has {x.shape[-1]} columns, fitted on {len(self.mean)}")
        return (x - self.mean) / self.std

    def inverse_transform(self, z) -> np.ndarray:
        return np.asarray(z, dtype=float) * self.std + self.mean

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Standardizer":
        if not isinstance(d, dict) or "mean" not in d or "std" not in d:
            raise ValueError(f"Standardizer.from_dict: expected keys 'mean' and 'std', got {d!r:.80}")
        return cls(d["mean"], d["std"])


def skill_features(trials, skill: str, with_pose: bool = False, min_samples: int = 1) -> list[np.ndarray]:
    """Feature arrays of every segment of ``skill`` in ``trials`` (each restarts the derivative),
    leaving out segments shorter than ``min_samples``."""
    out = []
    for trial in trials:
        for seg in trial.segments(skill):
            if len(seg) < min_samples:
                continue
            pose = trial.pose[seg.slice] if with_pose else None
            if with_pose and not np.isfinite(pose).all():
                raise ValueError(f"trial {trial.name!r}: pose is missing or non-finite, "
                                 "cannot build pose features")
            out.append(features(trial.wrench[seg.slice], trial.rate_hz, pose))
    return out
