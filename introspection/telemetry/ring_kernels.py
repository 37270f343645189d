"""The per-tick writes into the ring, compiled: half the cost of numpy slice assignments (the
control loop pays them every tick). Layout as in `ring`; the count advances after the row."""
from __future__ import annotations

from numba import njit


@njit(cache=True)
def _fill(row, t, wrench, pose):
    row[0] = t
    for k in range(6):
        row[1 + k] = wrench[k]
        row[7 + k] = pose[k]


@njit(cache=True)
def write_tick(rows, count, n, t, wrench, pose):
    """Row n (mod the capacity): a tick without a fresh verdict."""
    row = rows[n % rows.shape[0]]
    _fill(row, t, wrench, pose)
    row[13] = 0.0
    count[0] = n + 1


@njit(cache=True)
def write_verdict_tick(rows, count, n, t, wrench, pose, skill, identified, confidence, loglik,
                       threshold, anomaly, kind, score, overtime, limit):
    """Row n (mod the capacity): a tick with a fresh verdict (names as ring codes)."""
    row = rows[n % rows.shape[0]]
    _fill(row, t, wrench, pose)
    row[13] = 1.0
    row[14] = skill
    row[15] = identified
    row[16] = confidence
    row[17] = loglik
    row[18] = threshold
    row[19] = anomaly
    row[20] = kind
    row[21] = score
    row[22] = overtime
    row[23] = limit
    count[0] = n + 1
