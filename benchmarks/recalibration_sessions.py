"""One library recalibrated on each of several sessions of nominal trials, each judged on the others:
how far one library's false-alarm rate strays from the rate asked, and whether a session's trials
score like the rest.

    python benchmarks/recalibration_sessions.py LIBRARY SESSION... [--false-alarm-rate A] [--json OUT]

Each SESSION is a folder of nominal trials the library never trained on, recorded through its
signal path (`introspect simulate --driver jr3-can --rate 1000 --seed S`, or the robot's own
sessions). For each session, the library is recalibrated on it as `introspect train --library LIB
--calibration SESSION` does (split-conformal on the deployed models' statistics) and judged on
every other session's trials at that operating point, as `introspect evaluate` flags them
(`alarms`). Prints per session the flagged share with its 95% Clopper-Pearson interval beside the
rate the calibration bounds on average and the rate 9 libraries in 10 stay under
(`Calibration.rate_at_confidence`), the library as trained (inner folds) judged on every session,
and for each session the rank-sum test of its trial statistics against the other sessions'
(a small p: that session's trials do not score as the others do, and a threshold set on them
says little of the others).
"""
from __future__ import annotations

import argparse
import copy
import json
import warnings
from pathlib import Path

from demo_calibrations import segment_statistics
from false_alarms import interval
from scipy.stats import mannwhitneyu

from introspection import SkillLibrary
from introspection.datasets import load_trials
from introspection.skills.calibration import Calibration


def session_statistics(library: SkillLibrary, trials, session: str) -> dict[str, tuple[dict, bool]]:
    """Per trial of the session (named SESSION/TRIAL): its statistic per skill and whether a skill
    overran."""
    return {f"{session}/{t.name}": segment_statistics(library, t) for t in trials}


def flagged(cal: Calibration, stats: dict[str, tuple[dict, bool]]) -> dict[str, bool]:
    return {name: overran or any(v > cal.threshold_for(skill) for skill, v in per_skill.items())
            for name, (per_skill, overran) in stats.items()}


def recalibrated(library: SkillLibrary, trials, rate: float) -> Calibration:
    """The library's operating point recalibrated on `trials` (`SkillLibrary.calibrate_on`, which
    refuses trials that trained it, are not nominal or came through another signal path)."""
    copied = copy.deepcopy(library)
    try:
        copied.calibrate_on(trials, rate)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    return copied.calibration


def largest(stats: dict[str, tuple[dict, bool]]) -> list[float]:
    return [max(per_skill.values()) for per_skill, _ in stats.values() if per_skill]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("library", type=Path, help="skill library folder (introspect train)")
    parser.add_argument("sessions", type=Path, nargs="+", help="folders of nominal trials, one per session")
    parser.add_argument("--false-alarm-rate", type=float, help="the rate to calibrate at (default: the library's)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    if len(args.sessions) < 2:
        parser.error("give two sessions or more")
    if len({s.name for s in args.sessions}) < len(args.sessions):
        parser.error("the sessions' folder names must differ (they name the trials)")
    warnings.simplefilter("ignore")
    library = SkillLibrary.load(args.library)
    rate = args.false_alarm_rate or library.calibration.false_alarm_rate or library.settings.false_alarm_rate
    trials = {s.name: load_trials(s) for s in args.sessions}
    calibrations = {name: recalibrated(library, ts, rate) for name, ts in trials.items()}
    stats = {name: session_statistics(library, ts, name) for name, ts in trials.items()}
    everything = {name: v for per in stats.values() for name, v in per.items()}
    own = flagged(library.calibration, everything)
    lo, hi = interval(sum(own.values()), len(own))
    print(f"as trained ({library.calibration.source}, {library.calibration.n_trials} trials, threshold "
          f"{library.calibration.threshold:.2f}): {sum(own.values())} / {len(own)} flagged "
          f"({100 * sum(own.values()) / len(own):.1f}%, 95% CI {100 * lo:.1f} to {100 * hi:.1f}%), "
          f"0.9 of libraries below {library.calibration.rate_at_confidence(0.9):.3g}")
    rows = []
    for session, mine in stats.items():
        cal = calibrations[session]
        others = {n: v for s, per in stats.items() if s != session for n, v in per.items()}
        alarms = flagged(cal, others)
        k, n = sum(alarms.values()), len(alarms)
        lo, hi = interval(k, n)
        rest = [x for s, per in stats.items() if s != session for x in largest(per)]
        p = float(mannwhitneyu(largest(mine), rest).pvalue)
        rows.append({"session": session, "trials": len(mine), "threshold": cal.threshold,
                     "thresholds": cal.thresholds, "flagged": k, "judged": n, "rate": k / n, "ci95": [lo, hi],
                     "bound": cal.bound, "rate_90": cal.rate_at_confidence(0.9), "rank_sum_p": p})
        print(f"{session:>12}: {len(mine)} trials, threshold {cal.threshold:7.2f}: {k:3d} / {n} of the others "
              f"flagged ({100 * k / n:.1f}%, 95% CI {100 * lo:.1f} to {100 * hi:.1f}%); bound {cal.bound:.3g}, "
              f"0.9 of libraries below {rows[-1]['rate_90']:.3g}; its statistics against the others' "
              f"rank-sum p = {p:.2g}")
    if args.json:
        args.json.write_text(json.dumps({"library": str(args.library), "false_alarm_rate": rate,
                                         "as_trained": {"flagged": sum(own.values()), "judged": len(own)},
                                         "sessions": rows}, indent=1))


if __name__ == "__main__":
    main()
