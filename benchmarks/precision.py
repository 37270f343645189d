"""Single against double precision in the state sampler, on the synthetic reference problems.

Each problem is a seeded switching VAR(2) (d = 12, 4 modes, 10 training sequences of 400 frames,
`switching_var`) with 5 held-out sequences of the same modes. Per problem, chain seed and
precision of the frame likelihoods that steer the state sampler, one fit; it prints

- the segmentation error: the share of training frames whose final state, after the best
  one-to-one matching of states to true modes, is not their true mode;
- the held-out gap: the oracle's log-likelihood (true parameters and transitions, forward
  algorithm) minus the model's posterior predictive one, in nats per modelled frame.

and, for each measure, the mean over problems and chains per precision, the mean paired
difference single - double (same problem, same chain seed) with its standard error, and the
seed-to-seed noise: the standard deviation of the difference between two chain seeds of one
precision on the same problem.

    python benchmarks/precision.py [--problems 4] [--chains 2] [--sweeps 300]

With `--hiro FOLDER` (e.g. ../shared/data/hiro/success_2016) it compares the two on recordings
instead: per skill, a model (shdp-var2-wrench-pose features, the training segments modelled as
the default settings do, `max_segment_s` and `chunk_s`) on every trial but the last, per chain seed and precision; it prints the share of training
frames whose final state differs between the precisions and the held-out log-likelihood of the
last trial's segment, per frame, against the spread between chain seeds.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from introspection import StickyHDPHMM
from introspection.hmm.synthetic import switching_var
from introspection.hmm.truth import oracle_log_likelihood, segmentation_error
from introspection.skills.segment_budget import spread_chunks

TRAIN, HELD_OUT, ORDER, DWELL = 10, 5, 2, 60


def run(problem: int, chain: int, precision: str, sweeps: int) -> tuple[float, float, float]:
    data = switching_var(seed=problem, d=12, order=ORDER, n_modes=4, n_sequences=TRAIN + HELD_OUT,
                         length=400, mean_dwell=DWELL)
    train, held = data.sequences[:TRAIN], data.sequences[TRAIN:]
    start = time.perf_counter()
    model = StickyHDPHMM("ar", order=ORDER, truncation=20, seed=chain, progress=False,
                         precision=precision).fit(train, sweeps=sweeps)
    seconds = time.perf_counter() - start
    error = segmentation_error(model.state_sequences_, data.states[:TRAIN])
    gap = sum(oracle_log_likelihood(y, data, ORDER, DWELL) - model.log_likelihood(y) for y in held)
    return error, gap / sum(len(y) - ORDER for y in held), seconds


def hiro(folder, chains: int, sweeps: int) -> None:
    import warnings

    from introspection import SkillLibrary, TrainingSettings
    from introspection.datasets import load_trials
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the loader's notes on the recordings' known quirks
        trials = load_trials(folder, skip_bad=True, min_skill_samples=2)
    lib, plan = SkillLibrary.plan_training(trials, "shdp-var2-wrench-pose", TrainingSettings())
    budget = lib.segment_budget()
    print(f"{len(trials)} trials of {folder}, {chains} chains, {sweeps} sweeps; held out: the last trial")
    for skill, segs in plan.segments.items():
        train = [c for y in segs[:-1] for c in (spread_chunks(y, *budget) if budget else [y])]
        held = segs[-1]
        per = {}
        for precision in ("single", "double"):
            for c in range(chains):
                m = StickyHDPHMM("ar", order=2, truncation=20, seed=c, progress=False,
                                 precision=precision).fit(train, sweeps=sweeps)
                per[precision, c] = (np.concatenate(m.state_sequences_), m.log_likelihood(held) / len(held))
        moved = np.mean([np.mean(per["single", c][0] != per["double", c][0]) for c in range(chains)])
        diff = [per["single", c][1] - per["double", c][1] for c in range(chains)]
        seeds = [per[p, 0][1] - per[p, 1][1] for p in ("single", "double")]
        print(f"  {skill:9s} frames whose state differs {moved:.4f}; held-out nats/frame single - double "
              f"{np.mean(diff):+.4f} (chain 0 to 1: {np.mean(np.abs(seeds)):.4f})", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=4, help="seeds of the synthetic problem")
    parser.add_argument("--chains", type=int, default=2, help="sampler seeds per problem (>= 2)")
    parser.add_argument("--sweeps", type=int, default=300)
    parser.add_argument("--hiro", help="a folder of recordings: compare on them instead")
    args = parser.parse_args()
    if args.chains < 2:
        parser.error("--chains must be at least 2 (the seed-to-seed noise needs two)")
    if args.hiro:
        return hiro(args.hiro, args.chains, args.sweeps)
    precisions = ("single", "double")
    res = np.empty((2, args.problems, args.chains, 3))   # precision, problem, chain, measure
    print(f"{args.problems} problems x {args.chains} chains, {args.sweeps} sweeps each")
    print("problem chain precision  seg.error  held-out gap (nats/frame)  seconds")
    for p in range(args.problems):
        for c in range(args.chains):
            for i, precision in enumerate(precisions):
                res[i, p, c] = run(p, c, precision, args.sweeps)
                print(f"{p:7d} {c:5d} {precision:9s}  {res[i, p, c, 0]:9.4f}  {res[i, p, c, 1]:25.4f}"
                      f"  {res[i, p, c, 2]:7.1f}", flush=True)
    for j, measure in enumerate(("segmentation error", "held-out gap (nats/frame)")):
        single, double = res[0, ..., j], res[1, ..., j]
        diff = (single - double).ravel()
        # seed-to-seed: chain 0 against chain 1 of the same problem and precision, both precisions
        noise = np.concatenate([(res[i, :, 0, j] - res[i, :, 1, j]) for i in range(2)])
        print(f"{measure}: single {single.mean():.4f}, double {double.mean():.4f}; "
              f"single - double {diff.mean():+.4f} +- {diff.std(ddof=1) / np.sqrt(len(diff)):.4f} (se); "
              f"seed-to-seed sd of a difference {noise.std(ddof=1):.4f}")
    print(f"median seconds per fit: single {np.median(res[0, ..., 2]):.1f}, "
          f"double {np.median(res[1, ..., 2]):.1f} (same run, same load)")


if __name__ == "__main__":
    main()
