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

from numba import njit

from introspection.features import POSE_NAMES, WRENCH_NAMES, Standardizer, features


def decimation(rate_hz: float, model_rate_hz: float) -> int:
    """Ticks per block that bring `rate_hz` down to about `model_rate_hz` (0: keep the rate)."""
    if model_rate_hz <= 0 or model_rate_hz >= rate_hz:
        return 1
    return max(1, int(round(rate_hz / model_rate_hz)))


def block_average(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of q rows over their finite rows; an incomplete tail is dropped."""
    n = len(x) // q
    blocks = x[: n * q].reshape(n, q, x.shape[1])  # n may be 0: a segment shorter than a block
    finite = np.isfinite(blocks).all(axis=2)
    counts = finite.sum(axis=1)
    sums = np.where(finite[:, :, None], blocks, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = sums / counts[:, None]
    out[counts == 0] = np.nan
    return out


def pose_missing(pose: np.ndarray) -> bool:
    """True when no tick of a segment holds a whole pose: the pose was not recorded. A NaN pose
    beside recorded ones is a missing sample (a dropped frame), left out as the online features
    leave out such a tick."""
    return not np.isfinite(pose).all(axis=1).any()


def missing_samples(wrench: np.ndarray, pose: np.ndarray | None = None) -> str:
    """What is missing of a segment's signals, for an error: the channels that hold no finite
    value (a disconnected channel), else how many samples are not finite."""
    signal = np.asarray(wrench, float) if pose is None else np.hstack([wrench, pose])
    finite = np.isfinite(signal)
    dead = [n for n, ok in zip(WRENCH_NAMES + POSE_NAMES, finite.any(axis=0)) if not ok]
    if dead:
        return f"{', '.join(dead)} {'is' if len(dead) == 1 else 'are'} NaN or infinite in every sample"
    return f"{int((~finite.all(axis=1)).sum())} of its {len(signal)} samples hold NaN or infinite values"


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


@njit(cache=True)
def _push_tick(row, width, q, relative, rate, mean, std, acc, origin, prev, counters, out):
    """One tick into the running block; see TickFeatures.push. counters: finite ticks in the
    block, ticks in the block, origin set, previous block set, blocks since the previous one."""
    finite = True
    for i in range(width):
        if not math.isfinite(row[i]):
            finite = False
    if finite:
        if relative and counters[2] == 0:
            for i in range(6):
                origin[i] = row[6 + i]
            counters[2] = 1
        for i in range(6):
            acc[i] += row[i]
        for i in range(6, width):
            v = row[i]
            if relative:
                v -= origin[i - 6]
                if i >= 9:  # angles: wrap the difference to (-pi, pi] as relative_to does
                    v = -((-v + math.pi) % (2.0 * math.pi)) + math.pi
            acc[i] += v
        counters[0] += 1
    counters[1] += 1
    if counters[1] < q:
        return 0
    counters[4] += 1
    n = counters[0]
    counters[0] = 0
    counters[1] = 0
    if n == 0:
        return 2
    for i in range(width):
        acc[i] /= n
    gap = counters[4]
    for i in range(6):
        w = acc[i]
        if counters[3] == 0:
            d = 0.0
        elif gap == 1:
            d = (w - prev[i]) * rate
        else:
            d = (w - prev[i]) * rate / gap
        out[i] = (w - mean[i]) / std[i]
        out[6 + i] = (d - mean[6 + i]) / std[6 + i]
        prev[i] = w
    for i in range(6, width):
        out[i + 6] = (acc[i] - mean[i + 6]) / std[i + 6]
    counters[3] = 1
    counters[4] = 0
    for i in range(width):
        acc[i] = 0.0
    return 1


class TickFeatures:
    """The per-tick twin of `raw_features` plus standardisation, compiled: feed ticks, get a
    standardised row per full block."""

    def __init__(self, rate_hz: float, q: int, with_pose: bool, standardizer: Standardizer,
                 relative_pose: bool = False):
        self.q, self.with_pose, self.relative = q, with_pose, with_pose and relative_pose
        self.width = 12 if with_pose else 6
        # the kernel reads row[:width] unchecked: the shapes a row may have (a wrench-only model
        # reads the wrench of the usual 12-value row, or a row of the wrench alone)
        self._shapes = ((12,),) if with_pose else ((12,), (6,))
        self.rate = float(rate_hz) / q
        self.mean = np.ascontiguousarray(standardizer.mean, dtype=float)
        self.std = np.ascontiguousarray(standardizer.std, dtype=float)
        self._out = np.empty(self.width + 6)
        self.missing = np.full(self.width + 6, np.nan)  # the row returned for a block with no finite tick
        self.reset()

    def reset(self) -> None:
        self._acc = np.zeros(self.width)
        self._origin = np.zeros(6)
        self._prev = np.zeros(6)
        self._counters = np.zeros(5, dtype=np.int64)

    def push(self, row: np.ndarray):
        """Add one tick (12 raw values: wrench then pose; the 6 of the wrench alone also do
        without the pose). Returns the standardised feature row (a buffer reused by the next
        block) when a block completes, None otherwise, or an all-NaN row for a block with no
        finite tick. A row of another shape raises ValueError."""
        try:
            row = np.asarray(row, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"a tick row holds numbers: {exc}") from None
        if row.shape not in self._shapes:
            raise ValueError(self._bad_row(row.shape))
        code = _push_tick(row, self.width, self.q, self.relative, self.rate, self.mean, self.std,
                          self._acc, self._origin, self._prev, self._counters, self._out)
        if code == 0:
            return None
        return self._out if code == 1 else self.missing

    def _bad_row(self, shape: tuple) -> str:
        got = f"{shape[0]}" if len(shape) == 1 else f"an array of shape {shape}"
        wanted = "12 values (fx, fy, fz, mx, my, mz, x, y, z, roll, pitch, yaw)"
        if not self.with_pose:
            wanted += " or the wrench's 6 (fx, fy, fz, mx, my, mz)"
        return f"a tick row holds {wanted}, got {got}"
