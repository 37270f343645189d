"""Wrench sources for the emulators: a callable of time or a table of samples, read by index."""
from __future__ import annotations

from typing import Callable

import numpy as np


def as_wrench_source(source) -> Callable[[int, float], np.ndarray]:
    """A function (k, t) returning the wrench (6,) [N, N m] of sample k at source time t [s].

    `source` is either a callable source(t) -> (force3, torque3), or an array (N, 6) of samples
    replayed in a loop (indexed by k).
    """
    if callable(source):
        def from_callable(k: int, t: float) -> np.ndarray:
            force, torque = source(t)
            wrench = np.concatenate([np.asarray(force, float).reshape(-1), np.asarray(torque, float).reshape(-1)])
            if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
                raise ValueError(f"wrench source returned force {force!r}, torque {torque!r} at t={t:g}; "
                                 "expected two finite 3-vectors")
            return wrench
        return from_callable
    table = np.asarray(source, float)
    if table.ndim != 2 or table.shape[1] != 6 or len(table) == 0:
        raise ValueError(f"wrench source array must have shape (N, 6) with N >= 1, got {table.shape}")
    if not np.all(np.isfinite(table)):
        raise ValueError("wrench source array holds non-finite values")
    return lambda k, t: table[k % len(table)]
