"""A task: an ordered list of skills, run one after the other, with a retry budget."""
from __future__ import annotations

from dataclasses import dataclass, field

RESERVED = ("recovering", "success", "failure")


@dataclass
class Task:
    """`skills` run in order; an anomaly in one may be recovered and the skill retried up to
    `max_retries` times (per skill) before the trial fails safe. `meta` goes into the recording."""

    name: str
    skills: list
    max_retries: int = 2
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        names = [s.name for s in self.skills]
        if not names:
            raise ValueError(f"Task {self.name!r}: needs at least one skill")
        for n in names:
            if not isinstance(n, str) or not n.isidentifier() or n in RESERVED:
                raise ValueError(f"Task {self.name!r}: skill name {n!r} must be an identifier and "
                                 f"not one of {RESERVED}")
        if len(set(names)) != len(names):
            raise ValueError(f"Task {self.name!r}: skill names repeat: {names}")
        if int(self.max_retries) != self.max_retries or self.max_retries < 0:
            raise ValueError(f"Task {self.name!r}: max_retries must be an integer >= 0, "
                             f"got {self.max_retries!r}")

    @property
    def skill_names(self) -> list[str]:
        return [s.name for s in self.skills]

    def skill(self, name: str):
        for s in self.skills:
            if s.name == name:
                return s
        raise KeyError(f"Task {self.name!r} has no skill {name!r} (has {self.skill_names})")
