"""Skill identification of held-out trials at several frame evidence caps, from one training.

    python benchmarks/crossval_evidence_cap.py DATA... --folds K --config C
        [--caps 0 5 10] [--sweeps 150] [--inner-folds 3] [--model-rate 50] [--seed 0] [--jobs 2]

The outer folds of `introspect crossval` (same split and per-fold seeds for the same --seed):
each fold's library is trained once on the other trials, and every segment of its held-out
nominal trials is identified as `evaluate` does at each cap (`--frame-evidence-cap`), since the
cap changes identification alone and not the training. DATA are nominal trial folders (HIRO
recordings: skills shorter than 2 samples are dropped, as `--min-skill-samples 2` does).
Prints per cap the accuracy per skill, overall, and the misidentified segments.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings

import numpy as np

from introspection import SkillLibrary, TrainingSettings
from introspection.datasets import RECOVERY_SEGMENT, load_trials
from introspection.evaluation.protocol import fold_settings, identify_segment, outer_folds, segment_curves


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", help="nominal trial folders")
    parser.add_argument("--folds", type=int, required=True, help="outer folds (the trials: leave-one-out)")
    parser.add_argument("--config", default="shdp-var2-wrench-pose")
    parser.add_argument("--caps", type=float, nargs="+", default=[0.0, 5.0, 10.0], metavar="NATS")
    parser.add_argument("--sweeps", type=int, default=150)
    parser.add_argument("--inner-folds", type=int, default=3)
    parser.add_argument("--model-rate", type=float, default=50.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args(argv)
    if any(not c >= 0 for c in args.caps):
        print(f"crossval_evidence_cap: --caps must be >= 0, got {args.caps}", file=sys.stderr)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trials = [t for d in args.data for t in load_trials(d, skip_bad=True, min_skill_samples=2)
                  if t.anomaly is None]
    settings = TrainingSettings(sweeps=args.sweeps, folds=args.inner_folds, model_rate_hz=args.model_rate,
                                seed=args.seed)
    names = list(dict.fromkeys(s.name for t in trials for s in t.skills if s.name != RECOVERY_SEGMENT))
    plan = outer_folds(len(trials), args.folds, settings.seed)
    right = {c: {} for c in args.caps}
    wrong = {c: [] for c in args.caps}
    start = time.perf_counter()
    for f, held in enumerate(plan):
        train = [t for i, t in enumerate(trials) if i not in set(held.tolist())]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lib = SkillLibrary.train(train, args.config, fold_settings(settings, f), skills=names,
                                     n_jobs=args.jobs, progress=False)
        for i in held:
            trial = trials[i]
            for seg in trial.skills:
                curves = segment_curves(lib, trial, seg)
                if curves is None:
                    continue
                for cap in args.caps:
                    lib.settings = dataclasses.replace(lib.settings, frame_evidence_cap=cap)
                    result = identify_segment(lib, trial, seg, curves)
                    right[cap].setdefault(seg.name, []).append(result.correct)
                    if not result.correct:
                        wrong[cap].append(f"{trial.name} {seg.name} as {result.identified or 'a tie'}")
        print(f"fold {f + 1} of {len(plan)} trained and scored, {time.perf_counter() - start:.0f} s",
              file=sys.stderr, flush=True)
    for cap in args.caps:
        per = ", ".join(f"{n} {100 * np.mean(v):.1f}" for n, v in right[cap].items())
        pooled = [x for v in right[cap].values() for x in v]
        print(f"cap {cap:g}: {per}; overall {100 * np.mean(pooled):.2f}% of {len(pooled)} segments; "
              f"misidentified: {'; '.join(wrong[cap]) or 'none'}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
