"""Skill identification of a demo run's nominal trials with the scoring floor raised, without
retraining: what a larger `--resolution` would do to identification alone.

    python benchmarks/resolution_identification.py RUN... [--resolution 0.05 0.1 0.2 0.3]
                                                   [--trials calibration|runs]

RUN: `introspect demo --out` folders. Each library's scorers were widened at training by its
scoring floor f0 (per standardised feature, the noise floor raised to the library's resolution);
for each R they are widened further to max(f0, R), and every skill's first segment of every
nominal trial of RUN/calibration (trials that trained nothing; `--trials runs`: the test trials)
is identified as `evaluate` does. Printed per run and R: the misidentified segments by skill.
The thresholds are not recalibrated, so this says nothing of false alarms or detection.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from introspection import SkillLibrary  # noqa: E402
from introspection.datasets import load_trials  # noqa: E402
from introspection.evaluation.protocol import identify_segment  # noqa: E402


def widened(run: Path, resolution: float) -> SkillLibrary:
    """The run's library with every scorer's floor raised to `resolution` (standardised units)."""
    library = SkillLibrary.load(run / "library")
    floor = library.scoring_floor
    floor = np.zeros(library.standardizer.std.shape) if floor is None else floor
    extra = np.sqrt(np.maximum(resolution ** 2 - floor ** 2, 0.0))
    if (extra > 0).any():
        for model in library.skills.values():
            model.scorer = model.scorer.with_noise_floor(extra)   # keeps the outlier rate
    return library


def misidentified(library: SkillLibrary, trials) -> tuple[int, dict]:
    segments, wrong = 0, {}
    for trial in trials:
        for name in library.skills:
            found = trial.segments(name)
            if not found:
                continue
            seg = found[0]
            segments += 1
            curves = library.curves(trial.wrench[seg.slice], trial.pose[seg.slice])
            if not identify_segment(library, trial, seg, curves).correct:
                wrong[name] = wrong.get(name, 0) + 1
    return segments, wrong


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="introspect demo --out folders")
    parser.add_argument("--resolution", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3])
    parser.add_argument("--trials", choices=("calibration", "runs"), default="calibration")
    args = parser.parse_args(argv)
    bad = [str(r) for r in args.runs if not (r / "library" / "library.json").is_file()
           or not (r / args.trials).is_dir()]
    if bad:
        print(f"resolution_identification: not a demo output folder with {args.trials}/ and "
              f"library/: {', '.join(bad)}", file=sys.stderr)
        return 2
    if any(not r >= 0 for r in args.resolution):
        print(f"resolution_identification: --resolution must be >= 0, got {args.resolution}", file=sys.stderr)
        return 2
    for run in args.runs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trials = [t for t in load_trials(run / args.trials, skip_bad=True) if not t.anomaly]
        for r in args.resolution:
            segments, wrong = misidentified(widened(run, r), trials)
            detail = ", ".join(f"{k} {v}" for k, v in wrong.items()) or "none"
            print(f"{run.name} {args.trials} R {r:g}: {sum(wrong.values())} of {segments} segments "
                  f"misidentified ({detail})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
