"""How one library's own false-alarm rate scatters around the rate its calibration asks for.

    python benchmarks/calibration_scatter.py [--trials 40] [--rate 0.05] [--skills 4] [--sets 4000]
                                             [--test-trials 20] [--runs 4] [--seed 0]

Draws `--sets` calibration sets of `--trials` held-out statistics per skill (independent,
exponential with unlike scales, so each library's own rate is exact), calibrates each as training
does (`Calibration.fit`: split-conformal, skill groups where the trials allow), and prints the
realised rates (mean, median, share above the rate asked), the training-conditional bound at 0.9
(`rate_at_confidence`) and the share of libraries above it, and what a demo-like check sees: the
chance that `--test-trials` nominal trials show at most one false alarm, and that `--runs`
independent runs all do.
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy.stats import binom

from introspection.skills.calibration import Calibration

SKILLS = ["approach", "align", "insert", "mate", "release", "retract"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--rate", type=float, default=0.05)
    parser.add_argument("--skills", type=int, default=4, choices=range(1, len(SKILLS) + 1))
    parser.add_argument("--sets", type=int, default=4000)
    parser.add_argument("--test-trials", type=int, default=20)
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    skills = SKILLS[:args.skills]
    scale = np.geomspace(1.0, 10.0, args.skills)
    names = [f"t{i}" for i in range(args.trials)]
    rates, over_bound = np.empty(args.sets), 0
    for i in range(args.sets):
        stats = rng.exponential(size=(args.trials, args.skills)) * scale
        cal = Calibration.fit("conformal", {s: dict(zip(names, stats[:, j])) for j, s in enumerate(skills)},
                              3, args.rate, 3.0)
        # a new nominal trial is flagged when any skill's statistic passes that skill's threshold
        rates[i] = 1 - np.prod([1 - np.exp(-cal.threshold_for(s) / scale[j]) for j, s in enumerate(skills)])
        bound = cal.rate_at_confidence(0.9)
        over_bound += rates[i] > bound
    at_most_one = binom.cdf(1, args.test_trials, rates).mean()
    groups = len(cal.groups) or 1
    print(f"{args.trials} calibration trials, {args.skills} skill(s) in {groups} group(s), rate asked {args.rate:g}, "
          f"{args.sets} calibration sets")
    print(f"  a library's own rate: mean {rates.mean():.4f}, median {np.median(rates):.4f}, "
          f"above the rate asked in {100 * (rates > args.rate).mean():.1f}% of libraries")
    print(f"  training-conditional bound at 0.9: {bound:.4f}; libraries above it: {100 * over_bound / args.sets:.1f}%")
    print(f"  at most one false alarm in {args.test_trials} nominal trials: {100 * at_most_one:.1f}% of runs; "
          f"in all of {args.runs} runs: {100 * at_most_one ** args.runs:.1f}%")


if __name__ == "__main__":
    main()
