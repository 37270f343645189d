"""A ring of tick rows in shared memory: the control loop writes, the worker process reads.

One writer, one reader, no lock: the writer fills a row, then advances the count; the reader
reads the count, then the rows before it. A reader that falls a whole ring behind loses the oldest
rows and counts them. Strings (skill names, kinds) travel as codes, their names by the command pipe.
"""
from __future__ import annotations

import sys
from multiprocessing import resource_tracker, shared_memory

import numpy as np

# columns of a row
T, WRENCH, POSE = 0, slice(1, 7), slice(7, 13)
FRESH, SKILL, IDENTIFIED, CONFIDENCE, LOGLIK, THRESHOLD, ANOMALY, KIND, SCORE, OVERTIME, LIMIT = range(13, 24)
WIDTH = 24
NONE = -1.0   # the code of "no name"
CAPACITY = 1 << 16   # 65 s at 1 kHz: the worker reads every 10 ms


def create(capacity: int = CAPACITY) -> shared_memory.SharedMemory:
    """A new shared block for `capacity` rows and the count (the creator unlinks it)."""
    return shared_memory.SharedMemory(create=True, size=8 * (1 + capacity * WIDTH))


def attach(name: str) -> shared_memory.SharedMemory:
    """The block `name`, opened by the worker, which must not unlink it when it exits."""
    if sys.version_info >= (3, 13):
        return shared_memory.SharedMemory(name=name, track=False)
    shm = shared_memory.SharedMemory(name=name)
    resource_tracker.unregister(shm._name, "shared_memory")   # the creator owns the block
    return shm


def views(shm: shared_memory.SharedMemory, capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """numpy views of the block: rows (capacity, WIDTH) and count (1,)."""
    count = np.ndarray((1,), dtype=np.int64, buffer=shm.buf)
    rows = np.ndarray((capacity, WIDTH), dtype=np.float64, buffer=shm.buf, offset=8)
    return rows, count


class RingReader:
    def __init__(self, rows: np.ndarray, count: np.ndarray):
        self.rows, self.count = rows, count
        self.read = 0       # rows consumed
        self.lost = 0       # rows overwritten before they were read

    def available(self) -> int:
        return int(self.count[0])

    def take(self, upto: int) -> np.ndarray:
        """Copies of the rows from the last one read up to row `upto` (exclusive)."""
        cap = len(self.rows)
        if upto - self.read > cap:
            self.lost += upto - self.read - cap
            self.read = upto - cap
        idx = np.arange(self.read, upto) % cap
        self.read = max(self.read, upto)
        return self.rows[idx].copy()
