"""The synthetic skills of skill_trials.py are hard enough to identify that a wrong model fails:
the wrench level and marginal spread are the same in every skill, only the dynamics differ."""
import numpy as np

from skill_trials import SKILLS, make_trial


def _nearest(train, test, statistic):
    """Accuracy of assigning each test segment the skill whose mean training statistic is nearest."""
    centre = {k: np.mean([statistic(t.wrench[t.segment(k)]) for t in train], axis=0) for k in SKILLS}
    hits = [min(centre, key=lambda j: np.sum((centre[j] - statistic(t.wrench[t.segment(k)])) ** 2)) == k
            for t in test for k in SKILLS]
    return np.mean(hits)


def test_the_synthetic_skills_differ_in_dynamics_only():
    trials = [make_trial(seed, length=200) for seed in range(12)]
    train, test = trials[:8], trials[8:]
    # the level tells about as much as a guess among four; the spread, only a part (a persistent
    # process's sample spread within a segment is smaller)
    assert _nearest(train, test, lambda w: w.mean(axis=0)) <= 0.5
    assert _nearest(train, test, lambda w: w.std(axis=0)) <= 0.75
    # the lag-1 autocorrelation does tell them apart: the information is there
    lag1 = lambda w: np.mean((w[1:] - w.mean(0)) * (w[:-1] - w.mean(0)), axis=0) / w.var(axis=0)
    assert _nearest(train, test, lag1) == 1.0
