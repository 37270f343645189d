"""Small synthetic trials with four skills told apart by their dynamics alone, for skill-library
tests: every skill's wrench is an AR(1) process with the same level (0) and the same marginal
standard deviation (1), and only the AR coefficient differs. A classifier of the wrench level or
spread cannot tell them apart (test_skill_trials.py); a model must learn the dynamics."""
import numpy as np

from introspection.datasets import Segment, Trial

SKILLS = ("approach", "align", "insert", "mate")
RATE = 100.0
DECAY = {"approach": 0.1, "align": 0.55, "insert": 0.8, "mate": 0.95}


def make_trial(seed: int, length: int = 160, gain: float = 1.0, name: str | None = None) -> Trial:
    """Per skill an AR(1) wrench of coefficient DECAY[skill], innovations scaled to a marginal
    standard deviation of 1, and a pose ramp; `gain` scales the insert skill's force fluctuations
    (an anomaly, as from a vibrating jam)."""
    rng = np.random.default_rng(seed)
    wrench, pose, skills = [], [], []
    x = np.zeros(6)
    for i, skill in enumerate(SKILLS):
        a = DECAY[skill]
        seg = np.empty((length, 6))
        for t in range(length):
            x = a * x + rng.standard_normal(6) * np.sqrt(1.0 - a * a)
            seg[t] = x * (gain if skill == "insert" else 1.0)
        wrench.append(seg)
        ramp = np.linspace(0, 1, length)[:, None] * (i + 1) * 0.05
        walk = np.cumsum(rng.standard_normal((length, 6)) * 0.01, axis=0)
        pose.append(np.hstack([np.full((length, 3), 0.1 * i) + ramp, np.zeros((length, 3))]) + walk)
        skills.append(Segment(skill, i * length, (i + 1) * length))
    n = length * len(SKILLS)
    return Trial(name or f"synthetic-{seed}", RATE, np.arange(n) / RATE, np.vstack(wrench),
                 np.vstack(pose), skills)
