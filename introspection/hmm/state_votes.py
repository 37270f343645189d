"""The segmentation estimate of a chain: per frame, the state it held most often after burn-in,
not the last sweep's draw alone (docs/algorithm.md section 2)."""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


class StateVotes:
    """Per-frame counts of the states of the sweeps added. Each sweep's labels are first matched
    one-to-one to the previous sweep's (the matching that keeps the most frames in their state),
    so that a state the sampler relabels keeps its votes. `mode()` is in the labels of the last
    sweep added, those of the chain's final parameters."""

    def __init__(self, frames: int, states: int):
        self.L = int(states)
        self.counts = np.zeros((int(frames), self.L), dtype=np.int32)
        self.rows = np.arange(int(frames))
        self.previous = None                 # the last sweep, in the first sweep's labels
        self.to_last = np.arange(self.L)     # first-sweep label -> the last sweep's label

    def add(self, z: np.ndarray) -> None:
        z = np.asarray(z)
        if z.shape != self.rows.shape:
            raise ValueError(f"StateVotes: {z.shape[0]} states for {len(self.rows)} frames")
        mapping = np.arange(self.L)
        if self.previous is not None:
            shared = np.bincount(z * self.L + self.previous, minlength=self.L * self.L).reshape(self.L, self.L)
            rows, cols = linear_sum_assignment(-shared)
            mapping[rows] = cols
        aligned = mapping[z]
        self.counts[self.rows, aligned] += 1
        self.previous = aligned
        self.to_last = np.argsort(mapping)

    def mode(self) -> np.ndarray:
        """Per frame, its most frequent state, in the last sweep's labels."""
        if self.previous is None:
            raise ValueError("StateVotes: no sweep added")
        return self.to_last[self.counts.argmax(axis=1)]
