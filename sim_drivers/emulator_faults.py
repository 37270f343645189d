"""Faults the protocol emulators inject into their streams, by sample index.

drop: the sample is not sent. reorder: the sample is sent after the next one. corrupt: one of
its packets or frames is sent malformed (wrong length or unknown identifier), so the sample is lost.
silent_from: from this sample on the device sends nothing at all. not_ready: the device reports
it is not ready (JR3 CAN: "not initialised" acknowledgements and no stream; RDT: a nonzero status).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FaultPlan:
    drop: frozenset[int] = field(default_factory=frozenset)
    reorder: frozenset[int] = field(default_factory=frozenset)
    corrupt: frozenset[int] = field(default_factory=frozenset)
    silent_from: int | None = None
    not_ready: bool = False
    ignore_starts: int = 0  # RDT: the first start requests are "lost"

    def __post_init__(self):
        for name in ("drop", "reorder", "corrupt"):
            value = frozenset(getattr(self, name))
            if any(not isinstance(k, (int, np.integer)) or k < 0 for k in value):
                raise ValueError(f"FaultPlan.{name} must hold non-negative sample indices, got {sorted(value)!r}")
            object.__setattr__(self, name, frozenset(int(k) for k in value))
        if self.drop & self.reorder or self.drop & self.corrupt or self.reorder & self.corrupt:
            raise ValueError("FaultPlan: a sample index may carry only one of drop, reorder, corrupt")
        if self.silent_from is not None and self.silent_from < 0:
            raise ValueError(f"FaultPlan.silent_from must be >= 0, got {self.silent_from!r}")
        if self.ignore_starts < 0:
            raise ValueError(f"FaultPlan.ignore_starts must be >= 0, got {self.ignore_starts!r}")

    @classmethod
    def sampled(cls, rng: np.random.Generator, n: int, drop: int = 0, reorder: int = 0,
                corrupt: int = 0, first: int = 10, spacing: int = 4, **rest) -> "FaultPlan":
        """Given numbers of each fault at random indices in [first, n), at least `spacing` apart,
        so that every fault is observable on its own."""
        total = drop + reorder + corrupt
        slots = (n - first) // spacing
        if total > slots:
            raise ValueError(f"FaultPlan.sampled: {total} faults do not fit {spacing} apart in samples {first}..{n}")
        chosen = first + spacing * rng.choice(slots, size=total, replace=False)
        chosen = [int(k) for k in rng.permutation(chosen)]
        return cls(drop=frozenset(chosen[:drop]), reorder=frozenset(chosen[drop:drop + reorder]),
                   corrupt=frozenset(chosen[drop + reorder:]), **rest)
