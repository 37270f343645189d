"""From recorded signals to model features: block averaging to the model rate, then features.

Offline (`raw_features`) and per tick (`TickFeatures`) follow the same rules, so a skill segment
gives the same feature rows whichever way it arrives: blocks of q ticks counted from the skill
start are averaged over their finite ticks (a block with none is missing), the features are taken
at the block rate with the derivative restarting at the skill start, and missing rows are skipped
by the scorers. With `relative_pose` the pose is taken relative to the segment's first finite
tick (angles wrapped to (-pi, pi]), so a skill started from a re-localised pose looks like itself.
"""
from __future__ import annotations

import math

import numpy as np

from introspection.features import FeatureStream, Standardizer, features


def decimation(rate_hz: float, model_rate_hz: float) -> int:
    """Ticks per block that bring `rate_hz` down to about `model_rate_hz` (0: keep the rate)."""
    if model_rate_hz <= 0 or model_rate_hz >= rate_hz:
        return 1
    return max(1, int(round(rate_hz / model_rate_hz)))


def block_average(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of q rows over their finite rows; an incomplete tail is dropped."""
    n = len(x) // q
    blocks = x[: n * q].reshape(n, q, -1)
    finite = np.isfinite(blocks).all(axis=2)
    counts = finite.sum(axis=1)
    sums = np.where(finite[:, :, None], blocks, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = sums / counts[:, None]
    out[counts == 0] = np.nan
    return out


def relative_to(pose: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Pose minus an origin pose, with the angle differences wrapped to (-pi, pi]."""
    out = pose - origin
    out[..., 3:] = -np.remainder(-out[..., 3:] + np.pi, 2 * np.pi) + np.pi
    return out


def raw_features(wrench, pose, rate_hz: float, q: int, with_pose: bool,
                 relative_pose: bool = False) -> np.ndarray:
    """Unstandardised features of one segment, at the block rate; missing rows are NaN."""
    signal = np.hstack([wrench, pose]) if with_pose else np.asarray(wrench, dtype=float)
    signal = np.array(signal, dtype=float)
    if with_pose and relative_pose:
        finite = np.flatnonzero(np.isfinite(signal).all(axis=1))
        if finite.size:
            signal[:, 6:] = relative_to(signal[:, 6:], signal[finite[0], 6:].copy())
    blocks = block_average(signal, q)
    return features(blocks[:, :6], rate_hz / q, blocks[:, 6:] if with_pose else None)


class TickFeatures:
    """The per-tick twin of `segment_features`: feed ticks, get a standardised row per full block."""

    def __init__(self, rate_hz: float, q: int, with_pose: bool, standardizer: Standardizer,
                 relative_pose: bool = False):
        self.q, self.with_pose, self.relative = q, with_pose, with_pose and relative_pose
        self.width = 12 if with_pose else 6
        self.stream = FeatureStream(rate_hz / q, with_pose)
        self.mean = np.asarray(standardizer.mean, dtype=float)
        self.std = np.asarray(standardizer.std, dtype=float)
        self.reset()

    def reset(self) -> None:
        self.stream.reset()
        self._sum = np.zeros(self.width)
        self._n = self._ticks = 0
        self._origin = None

    def push(self, row: np.ndarray):
        """Add one tick (12 raw values: wrench then pose). Returns the standardised feature row
        when a block completes, None otherwise, or an all-NaN row for a block with no finite tick."""
        x = row[: self.width]
        if all(map(math.isfinite, x)):
            if self.relative:
                if self._origin is None:
                    self._origin = x[6:].copy()
                x = np.concatenate([x[:6], relative_to(x[6:], self._origin)])
            self._sum += x
            self._n += 1
        self._ticks += 1
        if self._ticks < self.q:
            return None
        if self._n:
            block = self._sum / self._n
            f = self.stream.update(block[:6], block[6:] if self.with_pose else None)
        else:
            f = self.stream.update(np.full(6, np.nan), np.full(6, np.nan) if self.with_pose else None)
        self._sum = np.zeros(self.width)
        self._n = self._ticks = 0
        return (f - self.mean) / self.std
