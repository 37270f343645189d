"""Small synthetic trials with four skills of distinct dynamics, for skill-library tests."""
import numpy as np

from introspection.datasets import Segment, Trial

SKILLS = ("approach", "align", "insert", "mate")
RATE = 100.0


def make_trial(seed: int, length: int = 160, gain: float = 1.0, name: str | None = None) -> Trial:
    """Per skill an AR(1) wrench around a skill-specific level and a pose ramp; `gain` scales the
    insert skill's force fluctuations (an anomaly, as from a vibrating jam)."""
    rng = np.random.default_rng(seed)
    levels = {"approach": 0.0, "align": 4.0, "insert": 12.0, "mate": 25.0}
    decay = {"approach": 0.5, "align": 0.9, "insert": 0.7, "mate": 0.95}
    wrench, pose, skills = [], [], []
    x = np.zeros(6)
    for i, skill in enumerate(SKILLS):
        seg = np.empty((length, 6))
        for t in range(length):
            x = decay[skill] * x + rng.standard_normal(6) * (0.3 + 0.2 * i)
            seg[t] = levels[skill] + x * (gain if skill == "insert" else 1.0)
        wrench.append(seg)
        ramp = np.linspace(0, 1, length)[:, None] * (i + 1) * 0.05
        walk = np.cumsum(rng.standard_normal((length, 6)) * 0.01, axis=0)
        pose.append(np.hstack([np.full((length, 3), 0.1 * i) + ramp, np.zeros((length, 3))]) + walk)
        skills.append(Segment(skill, i * length, (i + 1) * length))
    n = length * len(SKILLS)
    return Trial(name or f"synthetic-{seed}", RATE, np.arange(n) / RATE, np.vstack(wrench),
                 np.vstack(pose), skills)
