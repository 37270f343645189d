"""Skill identification of a demo run's nominal trials with the scoring floor raised or the
frame evidence capped otherwise, without retraining: what a larger `--resolution` or another
`--frame-evidence-cap` would do to identification alone.

    python benchmarks/resolution_identification.py RUN... [--resolution 0.05 0.1 0.2 0.3]
                                                   [--evidence-cap C...] [--trials calibration|runs]

RUN: `introspect demo --out` folders. Each library's scorers were widened at training by its
scoring floor f0 (per standardised feature, the noise floor raised to the library's resolution);
for each R they are widened further to max(f0, R), and every skill's first segment of every
nominal trial of RUN/calibration (trials that trained nothing; `--trials runs`: the test trials)
is identified as `evaluate` does, with each cap C given (default: the library's own). Printed per
run, R and C: the misidentified segments by skill. The thresholds are not recalibrated, so this
says nothing of false alarms or detection.
"""
from __future__ import annotations

import argparse
import dataclasses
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


def misidentified(library: SkillLibrary, trials, caps) -> tuple[int, dict]:
    """Segments identified, and per cap the misidentified ones by skill."""
    segments, wrong = 0, {c: {} for c in caps}
    for trial in trials:
        for name in library.skills:
            found = trial.segments(name)
            if not found:
                continue
            seg = found[0]
            segments += 1
            curves = library.curves(trial.wrench[seg.slice], trial.pose[seg.slice])
            for cap in caps:
                library.settings = dataclasses.replace(library.settings, frame_evidence_cap=cap)
                if not identify_segment(library, trial, seg, curves).correct:
                    wrong[cap][name] = wrong[cap].get(name, 0) + 1
    return segments, wrong


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="introspect demo --out folders")
    parser.add_argument("--resolution", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3])
    parser.add_argument("--evidence-cap", type=float, nargs="+", metavar="C",
                        help="frame evidence caps to identify with (0: uncapped; default: the library's)")
    parser.add_argument("--trials", choices=("calibration", "runs"), default="calibration")
    args = parser.parse_args(argv)
    bad = [str(r) for r in args.runs if not (r / "library" / "library.json").is_file()
           or not (r / args.trials).is_dir()]
    if bad:
        print(f"resolution_identification: not a demo output folder with {args.trials}/ and "
              f"library/: {', '.join(bad)}", file=sys.stderr)
        return 2
    for flag, values in (("--resolution", args.resolution), ("--evidence-cap", args.evidence_cap or [])):
        if any(not v >= 0 for v in values):
            print(f"resolution_identification: {flag} must be >= 0, got {values}", file=sys.stderr)
            return 2
    for run in args.runs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trials = [t for t in load_trials(run / args.trials, skip_bad=True) if not t.anomaly]
        for r in args.resolution:
            library = widened(run, r)
            caps = args.evidence_cap or [library.settings.frame_evidence_cap]
            segments, wrong = misidentified(library, trials, caps)
            for cap in caps:
                detail = ", ".join(f"{k} {v}" for k, v in wrong[cap].items()) or "none"
                print(f"{run.name} {args.trials} R {r:g} cap {cap:g}: {sum(wrong[cap].values())} of "
                      f"{segments} segments misidentified ({detail})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
