"""Which frames of a long training segment the chains model: at most a budget of frames, in
contiguous chunks spread evenly from the segment's start to its end, each its own sequence."""
from __future__ import annotations

import numpy as np


def spread_chunks(y: np.ndarray, budget: int, chunk: int) -> list[np.ndarray]:
    """[y] if `y` has at most `budget` frames; else n = max(1, budget // chunk) contiguous chunks
    of budget // n frames (each at least `chunk` long when budget >= chunk), the first starting
    where `y` starts, the last ending where it ends, the others evenly between, so that late
    behaviour of a long segment is modelled too. One chunk is the first `budget` frames."""
    if int(budget) != budget or int(chunk) != chunk or budget < 1 or chunk < 1:
        raise ValueError(f"budget and chunk must be whole numbers >= 1, not {budget!r} and {chunk!r}")
    if len(y) <= budget:
        return [y]
    n = max(1, int(budget) // int(chunk))
    length = int(budget) // n
    starts = np.round(np.linspace(0, len(y) - length, n)).astype(int)
    return [y[s:s + length] for s in starts]
