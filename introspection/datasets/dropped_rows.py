"""A logger's rows on the grid of its nominal rate, with NaN rows where it dropped samples: the
trial format takes rows 1 / rate_hz apart whatever their time stamps say."""
from __future__ import annotations

import numbers

import numpy as np

from introspection.datasets.trial import PERIOD_TOLERANCE


def fill_dropped_rows(t, rate_hz: float, *columns, labels=None, jitter: float = 0.25):
    """Put each row of a logger's table (time stamps `t` in seconds, and `columns`: arrays of
    one row per stamp, e.g. wrench (T, 6) and pose (T, 6)) in its slot of the grid t0 + k /
    `rate_hz` (t0 the first row's time, less the rows' median offset from the grid), and a NaN
    row in every slot no row fills (a dropped sample). `labels` (one skill name per row, for
    `segments_from_labels`) gives a filled slot the label of the row before it: a skill goes on
    through a drop. Returns (grid times, *columns[, labels]).

    A row more than `jitter` periods off its slot, two rows in one slot, or rows a median of more
    than PERIOD_TOLERANCE slots apart (mostly NaN rows between them) is an error naming them: the
    rate is not the logger's, or its clock jitters more than the grid can place."""
    t = np.asarray(t, float)
    if t.ndim != 1 or len(t) < 2 or not np.isfinite(t).all():
        raise ValueError(f"fill_dropped_rows: t must be at least two finite time stamps, got shape {t.shape}")
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"fill_dropped_rows: time stamps not increasing at rows {i} and {i + 1} "
                         f"({t[i]:.6f}, {t[i + 1]:.6f} s): sort the rows, or continue a clock that restarted")
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, numbers.Real) or not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"fill_dropped_rows: rate_hz must be a positive number of Hz, got {rate_hz!r}")
    phase = (t - t[0]) * rate_hz
    origin = t[0] + np.median(phase - np.round(phase)) / rate_hz   # the grid through the rows, not the first alone
    slots = (t - origin) * rate_hz
    index = np.round(slots).astype(np.int64)
    off = np.abs(slots - index)
    if off.max() > jitter:
        i = int(np.flatnonzero(off > jitter)[0])
        raise ValueError(f"fill_dropped_rows: row {i} (t = {t[i] - t[0]:.6f} s from the first) lies {off[i]:.2f} "
                         f"periods off the {rate_hz:g} Hz grid (at most {jitter:g}): is {rate_hz:g} Hz the "
                         f"logger's rate? Its median spacing says {1 / np.median(np.diff(t)):.4g} Hz")
    twice = np.flatnonzero(np.diff(index) == 0)
    if twice.size:
        i = int(twice[0])
        raise ValueError(f"fill_dropped_rows: rows {i} and {i + 1} fall in one slot of the {rate_hz:g} Hz grid: "
                         f"is {rate_hz:g} Hz the logger's rate?")
    gap = float(np.median(np.diff(index)))
    if gap > PERIOD_TOLERANCE:   # most rows a slot or more apart: the rate is not the stamps' own
        hint = " (t in milliseconds? give seconds)" if 1000 / PERIOD_TOLERANCE <= gap <= 1000 * PERIOD_TOLERANCE else ""
        raise ValueError(f"fill_dropped_rows: the rows lie a median {gap:g} slots apart on the {rate_hz:g} Hz grid, "
                         f"which would be mostly NaN rows: is {rate_hz:g} Hz the logger's rate? Its median "
                         f"spacing says {1 / np.median(np.diff(t)):.4g} Hz{hint}")
    index -= index[0]
    n = int(index[-1]) + 1
    out = [origin + np.arange(n) / rate_hz]
    for column in columns:
        column = np.asarray(column, float)
        if len(column) != len(t):
            raise ValueError(f"fill_dropped_rows: a column of {len(column)} rows beside {len(t)} time stamps")
        grid = np.full((n,) + column.shape[1:], np.nan)
        grid[index] = column
        out.append(grid)
    if labels is not None:
        labels = list(labels)
        if len(labels) != len(t):
            raise ValueError(f"fill_dropped_rows: {len(labels)} labels beside {len(t)} time stamps")
        last_row = np.searchsorted(index, np.arange(n), side="right") - 1   # the last row at or before each slot
        out.append([labels[i] for i in last_row])
    return tuple(out)
