"""A demo run's detector under other calibrations, offline: false alarms on nominal trials it never
saw and detection of its anomalies, with the thresholds as trained and refitted.

    python benchmarks/demo_calibrations.py DEMO_OUT... [--split-trials 80] [--groups 1 ...] [--json OUT]

Each DEMO_OUT is an `introspect demo --out` folder (library/, train/, runs/) of its own `--seed`.
Nothing is retrained: each library's skill models score everything, and only the thresholds
change:
- "as trained": the library's own calibration (skill groups where its trials allow them);
- "G groups" (`--groups G...`, default 1): the same statistics calibrated in G skill groups; one
  group is one threshold for every skill (with 40 trials the 39th of 40, which one odd trial
  cannot set);
- "split N": split-conformal on N further nominal trials of the run's world, scored by the deployed
  chains themselves (`SkillLibrary.calibrate_on`, the groups formed for N trials): the trials and
  thresholds `introspect demo --calibration-trials N` uses.
Every test run is replayed on its world seed with no detector and no recovery (into
DEMO_OUT/replays, reused on a second call), so each calibration judges the whole of the same
trials. False alarms: the library's own nominal test trials and the other folders' training,
calibration (if any) and nominal test trials, each flagged when a skill's statistic passes its threshold or a
skill that another followed overran (`introspect evaluate`'s `alarms`). Detection: an alarm at or
after the onset, as the demo counts it (`anomaly_kinds.alarm_window`).
"""
from __future__ import annotations

import argparse
import copy
import json
import warnings
from pathlib import Path

from introspection import SkillLibrary
from introspection.commands.demo import CALIBRATION_SEED_OFFSET, world_seeds
from introspection.commands.sim_trials import run_sim_trial
from introspection.datasets import load_trials
from introspection.skills.anomaly_kinds import AnomalyKinds, alarm_window
from introspection.skills.calibration import Calibration


def replayed(run: Path, out: Path):
    """The run's trial again on its world seed, with no detector or recovery."""
    if not (out / "trial.json").exists():
        doc = json.loads((run / "trial.json").read_text())
        label = doc.get("anomaly") or {}
        kind = label.get("kind")
        run_sim_trial(kind, int(doc["meta"]["seed"]), doc.get("rate_hz", 200.0), out=out, detect=False,
                      onset_s=label["onset_s"] if kind == "collision" else None)
    return load_trials(out)[0]


def segment_statistics(library: SkillLibrary, trial) -> tuple[dict[str, float], bool]:
    """The trial's statistic per skill under the library's deployed models, and whether a skill
    that another followed overran (the introspector's overtime rule)."""
    overtime, pose = library.settings.overtime, library.config.with_pose

    def frames(seg) -> int:
        return len(library.segment_features(trial.wrench[seg.slice], trial.pose[seg.slice] if pose else None))

    overran = overtime > 0 and any(seg.name in library.skills and seg is not trial.skills[-1]
                                   and frames(seg) > overtime * len(library.skills[seg.name].expected)
                                   for seg in trial.skills)
    return library.deployed_statistics(trial), overran


def split_calibration(library: SkillLibrary, folder: Path, n: int) -> Calibration:
    """Conformal thresholds on n further nominal trials scored by the library's own chains."""
    base = world_seeds(library.settings.seed) + CALIBRATION_SEED_OFFSET
    for i in range(n):
        out = folder / f"{i:04d}-nominal"
        if not (out / "trial.json").exists():
            run_sim_trial(None, base + i, library.rate_hz, out=out, detect=False)
    split = copy.deepcopy(library)
    split.calibrate_on(load_trials(folder))
    return split.calibration


def regrouped(library: SkillLibrary, groups: int) -> Calibration:
    """The library's own statistics calibrated in `groups` skill groups (1: one threshold)."""
    cal = library.calibration
    return Calibration.fit("conformal", cal.scores, cal.consecutive, cal.false_alarm_rate, library.settings.k,
                           cal.source, n_groups=groups)


def figures(library: SkillLibrary, cal: Calibration, nominal: dict, anomalous) -> dict:
    """nominal: trial name -> (statistics, overran) under this library."""
    flagged = [name for name, (stats, overran) in nominal.items()
               if overran or any(v > cal.threshold_for(s) for s, v in stats.items())]
    library.calibration = cal
    window = library.kinds or AnomalyKinds(library.rate_hz / library.q)
    missed = [t.name for t in anomalous if not alarm_window(library, window, t)[1]]
    return {"false_alarms": len(flagged), "nominal": len(nominal), "flagged": flagged,
            "detected": len(anomalous) - len(missed), "anomalous": len(anomalous), "missed": missed,
            "thresholds": {s: round(cal.threshold_for(s), 2) for s in library.skills},
            "rate_90": cal.rate_at_confidence(0.9)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="introspect demo --out folders")
    parser.add_argument("--split-trials", type=int, default=80, metavar="N",
                        help="further nominal trials for the split calibration (0: none; default 80)")
    parser.add_argument("--groups", type=int, nargs="*", default=[1], metavar="G",
                        help="also calibrate the library's own statistics in G skill groups (default 1)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    for r in args.runs:
        missing = [p for p in ("library/library.json", "train", "runs") if not (r / p).exists()]
        if missing:
            parser.error(f"{r}: not an `introspect demo --out` folder (no {', '.join(missing)})")
    warnings.simplefilter("ignore")   # loader notes on the demo's recordings
    tests = {}
    for folder in args.runs:
        runs = sorted(p for p in (folder / "runs").iterdir() if (p / "trial.json").exists())
        tests[folder] = [replayed(r, folder / "replays" / r.name) for r in runs]
    # the nominal trials each run recorded besides its tests: training and (if any) calibration
    recorded = {folder: {part: load_trials(folder / part) for part in ("train", "calibration")
                         if (folder / part).is_dir()} for folder in args.runs}
    results, totals = {}, {}
    for folder in args.runs:
        library = SkillLibrary.load(folder / "library")
        unseen = [(f"{folder.name}/runs/{t.name}", t) for t in tests[folder] if t.anomaly is None]
        unseen += [(f"{o.name}/{part}/{t.name}", t) for o in args.runs if o != folder
                   for part, trials in [*recorded[o].items(), ("runs", tests[o])] for t in trials if t.anomaly is None]
        nominal = {name: segment_statistics(library, t) for name, t in unseen}
        anomalous = [t for t in tests[folder] if t.anomaly is not None]
        variants = {"as trained": library.calibration}
        variants.update({f"{g} group{'s' * (g > 1)}": regrouped(library, g) for g in args.groups})
        if args.split_trials:
            variants[f"split {args.split_trials}"] = split_calibration(library, folder / "split-calibration",
                                                                       args.split_trials)
        results[folder.name] = {}
        for name, cal in variants.items():
            fig = figures(library, cal, nominal, anomalous)
            own = sum(f.startswith(f"{folder.name}/runs/") for f in fig["flagged"])
            tested = sum(t.anomaly is None for t in tests[folder])
            results[folder.name][name] = dict(fig, own_test_false_alarms=own)
            total = totals.setdefault(name, [0, 0, 0, 0])
            for i, key in enumerate(("false_alarms", "nominal", "detected", "anomalous")):
                total[i] += fig[key]
            print(f"{folder.name} {name:>14}: {fig['false_alarms']} / {fig['nominal']} unseen nominal trials "
                  f"flagged ({own} of its own {tested} test trials), {fig['detected']} / {fig['anomalous']} anomalies "
                  "detected, thresholds " + ", ".join(f"{s} {v:g}" for s, v in fig["thresholds"].items())
                  + f"; rate below {fig['rate_90']:.3f} with probability 0.9", flush=True)
    for name, (fa, n, det, m) in totals.items():
        print(f"all {name:>14}: {fa} / {n} nominal flagged ({fa / n:.2%}), {det} / {m} anomalies detected ({det / m:.1%})")
    if args.json:
        args.json.write_text(json.dumps({"runs": results, "totals": totals}, indent=1))


if __name__ == "__main__":
    main()
