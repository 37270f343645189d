"""Wall time of training one skill library on recorded trials, as `introspect train` does.

By default: the HIRO 2016 successes (the loader rejects S-54: 7 trials), the default settings and
configuration, 2 local worker processes. Prints the wall time, the chains' fitting time per skill
(summed over the final chain and the inner-fold chains) and the frames the final chain modelled.
`--max-segment-seconds 0` models every segment whole (the training before that setting).

    python benchmarks/train_time.py [--data ../shared/data/hiro/success_2016] [--jobs 2]
        [--sweeps 500] [--max-segment-seconds 10] [--config shdp-var2-wrench-pose]
"""
from __future__ import annotations

import argparse
import time
import warnings
from dataclasses import replace
from pathlib import Path

from introspection import SkillLibrary, TrainingSettings
from introspection.datasets import load_trials

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro" / "success_2016"


def main():
    d = TrainingSettings()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--config", default="shdp-var2-wrench-pose")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--sweeps", type=int, default=d.sweeps)
    parser.add_argument("--max-segment-seconds", type=float, default=d.max_segment_s)
    parser.add_argument("--scheduler", help="a Dask scheduler's address instead of --jobs")
    args = parser.parse_args()
    if not args.data.exists():
        parser.error(f"--data {args.data}: not found")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the loader's notes on the recordings' known quirks
        trials = load_trials(args.data, skip_bad=True, min_skill_samples=2)
    settings = replace(d, sweeps=args.sweeps, max_segment_s=args.max_segment_seconds)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the calibration's bound with few trials
        lib = SkillLibrary.train(trials, args.config, settings, n_jobs=args.jobs, progress=False,
                                 scheduler=args.scheduler)
    wall = time.perf_counter() - start
    where = args.scheduler or f"{args.jobs} local processes"
    print(f"{args.config} on {len(trials)} trials of {args.data.name}, {args.sweeps} sweeps, "
          f"{settings.folds} inner folds, segments modelled up to {args.max_segment_seconds:g} s "
          f"(0: whole), {where}")
    print(f"wall time {wall:.1f} s")
    for name, model in lib.skills.items():
        print(f"  {name:9s} final chain {model.info['frames']:6d} frames, {model.info['seconds']:6.1f} s")


if __name__ == "__main__":
    main()
