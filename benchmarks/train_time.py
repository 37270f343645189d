"""Wall time of training one skill library on recorded trials, as `introspect train` does.

By default: the HIRO 2016 successes (the loader rejects S-54: 7 trials), the default settings and
configuration, 2 local worker processes. Prints the wall time, the chains' CPU time (summed, and
per skill over its final and inner-fold chains: on a loaded machine the wall time is inflated
and the CPU time much less so), an estimate of the wall time on idle cores (the larger of the
CPU time per worker and the longest chain, plus this process's own: features, expected curves,
calibration) and the frames each final chain modelled.
`--max-segment-seconds S` models at most S seconds of each segment, in chunks of at least
`--chunk-seconds C` spread over it (0: whole; both default to the training settings').

    python benchmarks/train_time.py [--data FOLDER...] [--jobs 2] [--sweeps 500]
        [--max-segment-seconds S] [--chunk-seconds C] [--config shdp-var2-wrench-pose] [--scheduler ADDRESS]

(--data defaults to ../shared/data/hiro/success_2016 beside the checkout.)
"""
from __future__ import annotations

import argparse
import time
import warnings
from dataclasses import replace
from pathlib import Path

from introspection import SkillLibrary, TrainingSettings
from introspection.datasets import load_trials
from introspection.parallel import run_jobs

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro" / "success_2016"


def main():
    d = TrainingSettings()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, nargs="+", default=[DEFAULT_DATA],
                        help="dataset, group or trial folders")
    parser.add_argument("--config", default="shdp-var2-wrench-pose")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--sweeps", type=int, default=d.sweeps)
    parser.add_argument("--max-segment-seconds", type=float, default=d.max_segment_s)
    parser.add_argument("--chunk-seconds", type=float, default=d.chunk_s)
    parser.add_argument("--scheduler", help="a Dask scheduler's address instead of --jobs")
    args = parser.parse_args()
    trials = []
    for folder in args.data:
        if not folder.exists():
            parser.error(f"--data {folder}: not found")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # the loader's notes on the recordings' known quirks
            trials += load_trials(folder, skip_bad=True, min_skill_samples=2)
    settings = replace(d, sweeps=args.sweeps, max_segment_s=args.max_segment_seconds,
                       chunk_s=args.chunk_seconds)
    start, main_cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the calibration's bound with few trials
        lib, plan = SkillLibrary.plan_training(trials, args.config, settings)
        results = run_jobs(plan.jobs, args.jobs, args.scheduler)
        lib.finish_training(plan, results)
    wall, main_cpu = time.perf_counter() - start, time.process_time() - main_cpu
    where = args.scheduler or f"{args.jobs} local processes"
    print(f"{args.config} on {len(trials)} trials, {args.sweeps} sweeps, {settings.folds} inner folds, "
          f"segments modelled up to {args.max_segment_seconds:g} s (0: whole) in chunks of "
          f"{args.chunk_seconds:g} s, {where}")
    cpu = [r[1]["cpu_seconds"] for r in results]
    if args.jobs == 1 and not args.scheduler:   # the chains ran in this process
        main_cpu -= sum(cpu)
    idle = main_cpu + max(sum(cpu) / args.jobs, max(cpu))
    print(f"wall time {wall:.1f} s; CPU time of the {len(cpu)} chain jobs {sum(cpu):.1f} s (the longest "
          f"{max(cpu):.1f} s), of this process {main_cpu:.1f} s; on {args.jobs} idle cores about {idle:.1f} s")
    for name, model in lib.skills.items():
        mine = [c for (skill, _, _), c in zip(plan.chains, cpu) if skill == name]
        print(f"  {name:9s} final chain {model.info['frames']:6d} frames; {len(mine)} chains, "
              f"CPU {sum(mine):7.1f} s")


if __name__ == "__main__":
    main()
