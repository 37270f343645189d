"""A two-skill task on the fake spring floor, and a fake introspector, for the fsm tests."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fsm import GuardedMove, HoldForce, Plugin, Task


def floor_task(max_retries=2, hold_s=0.2):
    return Task("floor_press", [
        GuardedMove("approach", direction=(0, 0, -1), speed=0.02, contact_force=2.0, max_travel=0.05,
                    timeout_s=5.0),
        HoldForce("press", force=8.0, tolerance=0.5, hold_s=hold_s, timeout_s=5.0),
    ], max_retries=max_retries)


@dataclass
class Verdict:
    anomaly: bool
    identified: str
    confidence: float
    loglik: dict
    threshold: float


@dataclass
class FakeIntrospector:
    """Flags an anomaly in `skill` on the ticks listed in `anomalous_calls` (counting update calls
    made in that skill since the trial began). It has no kind models: the plugin's events carry
    no kind (learned kinds are tested with the real Introspector, test_executor_kinds.py)."""

    skill: str = "press"
    anomalous_calls: tuple = ()
    resets: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    calls: int = 0

    def reset(self, skill):
        self.resets.append(skill)

    def update(self, row, skill):
        self.rows.append(np.asarray(row))
        hit = False
        if skill == self.skill:
            hit = self.calls in self.anomalous_calls
            self.calls += 1
        return Verdict(hit, skill, 0.9, {skill: -1.0 if hit else 1.0, "other": -5.0}, 0.0)


class RaisingPlugin(Plugin):
    def __init__(self, at_tick, exc=ZeroDivisionError("boom")):
        self.at_tick, self.exc = at_tick, exc

    def on_tick(self, obs):
        if obs.index == self.at_tick:
            raise self.exc
