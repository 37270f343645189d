"""The false-alarm rate libraries realise on nominal trials they never saw: each demo run's library
against its own test trials and every other demo run's nominal trials.

    python benchmarks/false_alarms.py DEMO_OUT... [--json OUT]

Each DEMO_OUT is an `introspect demo --out` folder (library/, train/, runs/) of its own `--seed`, so
no two share a world. For each library, the nominal trials it did not train on (its own test runs
and the other folders' training trials and test runs) are scored at the library's operating point,
as `introspect evaluate` does (`alarms`); a test run is taken up to its first recovery, what the
detector saw before a recovery changed the run. Prints per library the flagged share with its 95%
Clopper-Pearson interval beside the bound the library's calibration states, then all pairs
together. The conformal bound is on the rate averaged over calibration sets: one library's own
rate, given its 40 calibration trials, scatters around it: the training-conditional bound printed
beside it (`Calibration.rate_at_confidence`) is the rate 9 libraries in 10 stay under.
"""
from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from scipy.stats import beta

from introspection import SkillLibrary
from introspection.datasets import RECOVERY_SEGMENT, Trial, load_trials
from introspection.evaluation.protocol import score_trials


def before_recovery(trial: Trial, name: str) -> Trial:
    """The trial up to its first recovery segment (all of it when it has none), named `name`."""
    skills = []
    for seg in trial.skills:
        if seg.name == RECOVERY_SEGMENT:
            break
        skills.append(seg)
    end = skills[-1].end
    return Trial(name, trial.rate_hz, trial.t[:end], trial.wrench[:end], trial.pose[:end], skills)


def nominal(folder: Path, part: str) -> list[Trial]:
    trials = [t for t in load_trials(folder / part) if t.anomaly is None and t.name.endswith("nominal")]
    return [before_recovery(t, f"{folder.name}/{part}/{t.name}") for t in trials]   # names unique over folders


def interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial rate from k events in n trials."""
    a = (1 - level) / 2
    lo = beta.ppf(a, k, n - k + 1) if k > 0 else 0.0
    hi = beta.ppf(1 - a, k + 1, n - k) if k < n else 1.0
    return float(lo), float(hi)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="introspect demo --out folders")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    if len(args.runs) < 2:
        parser.error("give two demo folders or more")
    for r in args.runs:
        missing = [p for p in ("library/library.json", "train", "runs") if not (r / p).exists()]
        if missing:
            parser.error(f"{r}: not an `introspect demo --out` folder (no {', '.join(missing)})")
    warnings.simplefilter("ignore")
    trials = {r: {"train": nominal(r, "train"), "runs": nominal(r, "runs")} for r in args.runs}
    rows, total, flagged = [], 0, 0
    for r in args.runs:
        lib = SkillLibrary.load(r / "library")
        unseen = list(trials[r]["runs"]) + [t for o in args.runs if o != r for t in trials[o]["train"] + trials[o]["runs"]]
        alarms = score_trials(lib, unseen).nominal_alarms
        k, n = sum(alarms.values()), len(alarms)
        lo, hi = interval(k, n)
        rows.append({"library": r.name, "flagged": k, "trials": n, "rate": k / n, "ci95": [lo, hi],
                     "bound": lib.calibration.bound, "rate_90": lib.calibration.rate_at_confidence(0.9),
                     "groups": lib.calibration.groups,
                     "own_test_flagged": sum(alarms[t.name] for t in trials[r]["runs"] if t.name in alarms)})
        total, flagged = total + n, flagged + k
        print(f"{r.name:>12}: {k:3d} / {n} flagged ({100 * k / n:.1f}%, 95% CI {100 * lo:.1f} to {100 * hi:.1f}%), "
              f"bound {lib.calibration.bound:.3g} (0.9 of libraries below {rows[-1]['rate_90']:.3g}); "
              f"its own test trials {rows[-1]['own_test_flagged']} / {len(trials[r]['runs'])}")
    lo, hi = interval(flagged, total)
    print(f"{'all':>12}: {flagged} / {total} flagged ({100 * flagged / total:.2f}%, 95% CI {100 * lo:.1f} to "
          f"{100 * hi:.1f}%)")
    if args.json:
        args.json.write_text(json.dumps({"libraries": rows, "flagged": flagged, "trials": total,
                                         "rate": flagged / total, "ci95": [lo, hi]}, indent=1))


if __name__ == "__main__":
    main()
