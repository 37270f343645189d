"""Segmentation error and held-out likelihood of the sampler on the synthetic reference problems.

Each problem is a seeded switching VAR(2) (`switching_var`: d = 12, 4 modes, mean dwell 60
frames, 10 training sequences of 400 frames) with 5 held-out sequences of the same modes, fitted
with the model's defaults (L = 20, 500 sweeps, half burn-in). Problem seeds start at --first
(default 100: apart from the seeds 0 to 4 that the tests and benchmarks/precision.py use), several
chain seeds each. Per fit it prints

- the segmentation error (share of training frames off their true mode after the best
  one-to-one matching of states to modes, `hmm.truth.mismatched_frames`) of `state_sequences_`,
  and how much of it lies within 2 frames of a true switch (the boundary's own ambiguity) and
  how much away from one (split or merged modes);
- the held-out gap: the oracle's log-likelihood (true parameters, forward algorithm) minus the
  model's posterior predictive one, in nats per modelled frame;
- the states holding more than 1% of the frames;

then the means over all fits with the standard deviation between fits.

    python benchmarks/segmentation.py [--problems 5] [--chains 2] [--sweeps 500] [--first 100]
        [--dim 12] [--modes 4] [--dwell 60] [--train 10] [--length 400]

(the options other than the seeds and sweeps vary the problem away from the reference one).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from introspection import StickyHDPHMM
from introspection.hmm.synthetic import switching_var
from introspection.hmm.truth import mismatched_frames, oracle_log_likelihood

HELD_OUT, ORDER = 5, 2


def near_switch(states, width=2) -> np.ndarray:
    """Per frame of the stacked sequences, whether a true switch lies within `width` frames."""
    out = []
    for z in states:
        switches = np.flatnonzero(np.diff(z)) + 1
        near = np.zeros(len(z), bool)
        for s in switches:
            near[max(0, s - width):s + width] = True
        out.append(near)
    return np.concatenate(out)


def fit(problem: int, chain: int, args) -> dict:
    data = switching_var(seed=problem, d=args.dim, order=ORDER, n_modes=args.modes,
                         n_sequences=args.train + HELD_OUT, length=args.length, mean_dwell=args.dwell)
    n = args.train
    train, held, truth = data.sequences[:n], data.sequences[n:], data.states[:n]
    start = time.perf_counter()
    model = StickyHDPHMM("ar", order=ORDER, truncation=20, seed=chain, progress=False).fit(train, sweeps=args.sweeps)
    seconds = time.perf_counter() - start
    wrong = mismatched_frames(model.state_sequences_, truth)
    near = near_switch(truth)
    gap = sum(oracle_log_likelihood(y, data, ORDER, args.dwell) - model.log_likelihood(y) for y in held)
    share = np.bincount(np.concatenate(model.state_sequences_)) / len(wrong)
    return {"error": float(wrong.mean()), "boundary": float(np.mean(wrong & near)), "away": float(np.mean(wrong & ~near)),
            "gap": gap / sum(len(y) - ORDER for y in held), "states": int(np.count_nonzero(share > 0.01)),
            "seconds": seconds}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=5)
    parser.add_argument("--chains", type=int, default=2, help="sampler seeds per problem")
    parser.add_argument("--sweeps", type=int, default=500)
    parser.add_argument("--first", type=int, default=100, help="the first problem seed")
    parser.add_argument("--dim", type=int, default=12, help="observation dimension d")
    parser.add_argument("--modes", type=int, default=4)
    parser.add_argument("--dwell", type=float, default=60.0, help="mean frames in a mode")
    parser.add_argument("--train", type=int, default=10, help="training sequences")
    parser.add_argument("--length", type=int, default=400, help="frames per sequence")
    args = parser.parse_args()
    if min(args.problems, args.chains, args.sweeps, args.dim, args.train, args.length) < 1:
        parser.error("--problems, --chains, --sweeps, --dim, --train and --length must be at least 1")
    if args.modes < 2 or args.dwell <= 1:
        parser.error("--modes must be at least 2 and --dwell above 1")
    print(f"{args.problems} problems (seeds {args.first}..{args.first + args.problems - 1}; d = {args.dim}, "
          f"{args.modes} modes, dwell {args.dwell:g}, {args.train} x {args.length} training frames) x "
          f"{args.chains} chains, {args.sweeps} sweeps each")
    print("problem chain  seg.error  (near a switch, away)  held-out gap  states  seconds")
    rows = []
    with threadpool_limits(limits=1):
        for p in range(args.first, args.first + args.problems):
            for c in range(args.chains):
                r = fit(p, c, args)
                rows.append(r)
                print(f"{p:7d} {c:5d}  {r['error']:9.4f}  ({r['boundary']:.4f}, {r['away']:.4f})"
                      f"  {r['gap']:12.4f}  {r['states']:6d}  {r['seconds']:7.1f}", flush=True)
    for key, name in (("error", "segmentation error"), ("boundary", "  of it near a switch"),
                      ("away", "  of it away from one"), ("gap", "held-out gap, nats/frame")):
        v = np.array([r[key] for r in rows])
        print(f"{name:26s} mean {v.mean():.4f}  sd between fits {v.std(ddof=1) if len(v) > 1 else 0:.4f}"
              f"  (min {v.min():.4f}, max {v.max():.4f})")


if __name__ == "__main__":
    main()
