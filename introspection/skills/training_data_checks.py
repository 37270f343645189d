"""Warnings about training recordings that would train poor models without failing outright: a
channel that reads one value throughout, and a handful of samples that set a channel's scale."""
from __future__ import annotations

import warnings

import numpy as np

from introspection.features import POSE_NAMES, WRENCH_NAMES

# A channel's standard deviation over the training samples sets its standardisation. When its
# SCALE_SHARE of samples farthest from its median widen it more than SCALE_FACTOR-fold, they,
# not the task, set it. On the HIRO recordings and the simulated world they widen no channel by
# more than 1.32-fold; one sample of 1e4 N among HIRO 2012's 170,972 widens fz 2.6-fold.
SCALE_SHARE = 1e-3
SCALE_FACTOR = 2.0


def warn_of_constant_channels(wrench: np.ndarray) -> None:
    """Warn of wrench channels that read one value in every training frame (a disconnected axis):
    no model learns anything of them, and a live signal there online is an anomaly."""
    still = [f"{name} (always {col[0]:g})" for name, col in zip(WRENCH_NAMES, wrench.T) if np.ptp(col) == 0]
    if still:
        warnings.warn(f"wrench channel(s) {', '.join(still)} read one value in every training frame: a "
                      "disconnected channel? The models learn nothing of it, and a signal there online "
                      "will score as an anomaly")


def warn_of_scale_setting_samples(trials, skills, with_pose: bool) -> None:
    """Warn of each channel whose scale over the training skills' samples a few samples set (a
    corrupted sample, a glitch of the logger), naming the largest of them: the standardisation
    would squeeze every other frame of that channel, and the models would learn little of it.
    One channel at a time: the training trials' samples are gigabytes for long recordings."""
    columns = WRENCH_NAMES + (POSE_NAMES if with_pose else ())
    owners, rows = [], []                   # the trials holding training skills, and their rows
    for index, trial in enumerate(trials):
        mine = [np.arange(s.start, s.end) for s in trial.skills if s.name in skills]
        if mine:
            owners.append(index)
            rows.append(np.concatenate(mine))
    if not owners:
        return
    starts = np.cumsum([0] + [len(r) for r in rows])
    for c, name in enumerate(columns):
        values = np.concatenate([_channel(trials[i], c)[r] for i, r in zip(owners, rows)])
        finite = np.flatnonzero(np.isfinite(values))
        x = values[finite]
        k = int(np.ceil(SCALE_SHARE * len(x)))
        if len(x) - k < 2:
            continue
        distance = np.abs(x - np.median(x))
        order = np.argsort(distance)
        spread, rest = x.std(), x[order[:-k]].std()
        if not spread > SCALE_FACTOR * rest:
            continue
        far = finite[order[-1]]
        at = int(np.searchsorted(starts, far, side="right")) - 1
        trial, row = trials[owners[at]], int(rows[at][far - starts[at]])
        skill = next(s.name for s in trial.skills if s.name in skills and s.start <= row < s.end)
        warnings.warn(f"channel {name}: its {k} training samples farthest from its median widen its standard "
                      f"deviation from {rest:.3g} to {spread:.3g}; the farthest, {name} = {values[far]:g} at "
                      f"sample {row} of trial {trial.name!r} (skill {skill!r}): a corrupted sample? Correct it "
                      "or mark it missing with NaN: the standardisation would squeeze the rest of the channel "
                      f"{spread / rest:.3g}-fold")


def _channel(trial, c: int) -> np.ndarray:
    """Channel c of the wrench and pose side by side, as floats."""
    return np.asarray(trial.wrench[:, c] if c < 6 else trial.pose[:, c - 6], float)
