"""The demo's inserts whose hook presses on its slot wall: how many, which thresholds they set, and
how the libraries identify them.

    python benchmarks/demo_wall_contact.py RUN... [--score-with RUN]

RUN: `introspect demo --out` folders (train/, calibration/, runs/, library/). A nominal trial is a
wall contact when its insert's lateral force spread, hypot(sd Fx, sd Fy), exceeds
`sim_drivers.realism.WALL_CONTACT_N` (a hook pressed on its slot wall; the others push straight
down). Printed per run: the wall contacts among its training, calibration and nominal test trials;
per skill, the calibration trial with the largest statistic (the skill's threshold when each skill
is its own group; a training trial when the library calibrated on the inner folds), whether it is a
wall contact, and its align's peak |Fy| (a tilted part's front hooks pressing on the lead-in, where
the female offset and the arm's error add up to the capture, show there: 4 to 11 N against about 2
N); and the identification of the nominal test inserts by the run's library (every skill model, as
`evaluate` identifies a segment), wall contacts apart. `--score-with RUN` scores the inserts of
every RUN's test and calibration trials (no training trial of its own) with that run's library
instead.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from introspection import SkillLibrary  # noqa: E402
from introspection.datasets import load_trials  # noqa: E402
from introspection.evaluation.protocol import identify_segment  # noqa: E402
from sim_drivers.realism import WALL_CONTACT_N, lateral_spread  # noqa: E402


def nominal(folder: Path) -> list:
    """The nominal trials of a folder that reached the insert (none if the folder is missing)."""
    if not folder.is_dir():
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trials = load_trials(folder, skip_bad=True)
    return [t for t in trials if not t.anomaly and t.segments("insert")]


def wall_contact(trial) -> bool:
    """Whether the trial's first insert (the one identified, as in the demo) is a wall contact."""
    return lateral_spread(trial.wrench[trial.segments("insert")[0].slice]) > WALL_CONTACT_N


def align_peak_fy(trial) -> float:
    """The largest |Fy| of the trial's first align (0 when it has none)."""
    segments = trial.segments("align")
    return float(abs(trial.wrench[segments[0].slice, 1]).max()) if segments else 0.0


def insert_identified(library: SkillLibrary, trial) -> bool:
    seg = trial.segments("insert")[0]
    curves = library.curves(trial.wrench[seg.slice], trial.pose[seg.slice])
    return identify_segment(library, trial, seg, curves).correct


def report_run(run: Path) -> None:
    library = SkillLibrary.load(run / "library")
    sets = {name: nominal(run / name) for name in ("train", "calibration", "runs")}
    walls = {name: {t.name for t in trials if wall_contact(t)} for name, trials in sets.items()}
    print(f"{run.name}: wall contacts: training {len(walls['train'])} of {len(sets['train'])}, "
          f"calibration {len(walls['calibration'])} of {len(sets['calibration'])}, "
          f"nominal test {len(walls['runs'])} of {len(sets['runs'])}")
    cal = library.calibration
    # the statistics are of the calibration trials, or of the training trials' inner folds
    source = "calibration" if cal.source == "held-out trials" else "train"
    by_name = {t.name: t for t in sets[source]}
    for skill, stats in (cal.scores or {}).items():
        if stats:
            top = max(stats, key=stats.get)
            wall = ", a wall contact" if top in walls[source] else ""
            fy = f", align peak |Fy| {align_peak_fy(by_name[top]):.1f} N" if top in by_name else ""
            print(f"  {skill:>8}: threshold {cal.threshold_for(skill):7.1f}; largest calibration statistic "
                  f"{stats[top]:7.1f} ({top}{wall}{fy})")
    tally(library, [(t, t.name in walls["runs"]) for t in sets["runs"]], "  test inserts identified")


def tally(library: SkillLibrary, trials, label: str) -> None:
    counts = {True: [0, 0], False: [0, 0]}
    for trial, wall in trials:
        counts[wall][0] += insert_identified(library, trial)
        counts[wall][1] += 1
    print(f"{label}: wall contacts {counts[True][0]} of {counts[True][1]}, "
          f"the others {counts[False][0]} of {counts[False][1]}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="introspect demo --out folders")
    parser.add_argument("--score-with", type=Path, metavar="RUN",
                        help="score every run's test and calibration inserts with this run's library")
    args = parser.parse_args(argv)
    missing = [str(r) for r in [*args.runs, *([args.score_with] if args.score_with else [])]
               if not (r / "library" / "library.json").is_file()]
    if missing:
        print(f"demo_wall_contact: not a demo output folder (no library/library.json): {', '.join(missing)}",
              file=sys.stderr)
        return 2
    if args.score_with:
        library = SkillLibrary.load(args.score_with / "library")
        trials = [(t, wall_contact(t)) for run in args.runs for name in ("runs", "calibration")
                  for t in nominal(run / name)]
        tally(library, trials, f"inserts of {len(args.runs)} runs' test and calibration trials, "
                               f"identified by {args.score_with.name}'s library")
        return 0
    for run in args.runs:
        report_run(run)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
