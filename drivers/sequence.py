"""Classify wrapping sequence numbers of a sample stream: new, late (out of order) or repeated.

A sample that arrives after a newer one is discarded (consumers expect increasing `seq`), but it
is moved from the dropped count to the out-of-order count, so `dropped` means "never arrived".
"""
from __future__ import annotations

from collections import deque


class SequenceTracker:
    """Unwraps counters modulo `modulus` and counts dropped, out-of-order and duplicate samples.

    `window` bounds how far back a late sample is still recognised as one that was counted lost.
    """

    def __init__(self, modulus: int, window: int = 1024):
        if modulus < 4 or window < 1:
            raise ValueError(f"SequenceTracker: bad modulus {modulus!r} or window {window!r}")
        self.modulus = modulus
        self.window = window
        self.last: int | None = None
        self.dropped = 0
        self.out_of_order = 0
        self.duplicates = 0
        self._missing: set[int] = set()
        self._missing_order: deque[int] = deque()

    def accept(self, counter: int) -> int | None:
        """The unwrapped sequence number if `counter` is newer than every one before, else None."""
        counter %= self.modulus
        if self.last is None:
            self.last = counter
            return counter
        delta = (counter - self.last) % self.modulus
        if delta == 0:
            self.duplicates += 1
            return None
        if delta < self.modulus // 2:
            seq = self.last + delta
            self.dropped += delta - 1
            for lost in range(max(self.last + 1, seq - self.window), seq):
                self._missing.add(lost)
                self._missing_order.append(lost)
            while self._missing_order and self._missing_order[0] < seq - self.window:
                self._missing.discard(self._missing_order.popleft())
            self.last = seq
            return seq
        late = self.last - (self.modulus - delta)
        if late in self._missing:
            self._missing.discard(late)
            self.dropped -= 1
            self.out_of_order += 1
        elif late < self.last - self.window:
            self.out_of_order += 1  # too old to tell; it stays counted as dropped as well
        else:
            self.duplicates += 1
        return None
