"""What the executor hands to skills, recoveries and plugins at every tick."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(slots=True)
class Observation:
    """One tick as seen by user code.

    index: tick number in the trial; t: seconds since the trial's first sample; t_skill: seconds
    since the current skill (or recovery) started; sample, state: the raw sensor sample and arm
    state; wrench: the contact wrench (6,) in the base frame (offset and tool weight removed);
    skill: the running skill's name, or None while recovering; phase: "skill" or "recovering";
    command: the controller's output this tick (None before the controller ran).
    """

    index: int
    t: float
    t_skill: float
    sample: object
    state: object
    wrench: np.ndarray
    skill: str | None
    phase: str
    command: object = None

    @property
    def row(self) -> np.ndarray:
        """The 12 raw values the introspector reads: fx fy fz mx my mz x y z roll pitch yaw."""
        return np.concatenate([self.sample.wrench, self.state.pose])
