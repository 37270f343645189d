"""The anomaly kinds of demo runs, retrained offline on each run's own labelled trials, and the kinds
they call for its test anomalies replayed.

    python benchmarks/demo_kinds.py DEMO_OUT... [--kind-resolution R] [--jobs N]

Each DEMO_OUT is an `introspect demo --out` folder (library/, kinds/, runs/). The skills stay as
trained; the kinds are learned again from kinds/KIND/ as the demo learns them, with the kind
models' emission floor raised to at least R of each feature's training spread (0, the default:
the noise floor alone, as the demo trains them). Each anomalous test run is replayed on its world
seed with no detector and no recovery (`demo_calibrations.replayed`, into DEMO_OUT/replays) and
its kind is the call on the window of its first alarm at or after the onset, as the online
introspector makes it. Prints per run the calls right among the detected anomalies and the wrong
ones with the skill and cause they were raised in.
"""
from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from demo_calibrations import replayed

from introspection import SkillLibrary
from introspection.datasets import load_trials
from introspection.skills.anomaly_kinds import UNKNOWN, alarm_window
from sim_drivers.scenario import ANOMALY_KINDS


def retrained_kinds(folder: Path, resolution: float, jobs: int) -> SkillLibrary:
    library = SkillLibrary.load(folder / "library")
    library.kinds = None
    noise = library.noise_floor
    if resolution > 0:   # the kind models take the library's noise floor as theirs
        library.noise_floor = np.maximum(0.0 if noise is None else noise, resolution)
    try:
        for kind in ANOMALY_KINDS:
            if (folder / "kinds" / kind).is_dir():
                library.add_anomaly_kind(kind, load_trials(folder / "kinds" / kind), n_jobs=jobs)
    finally:
        library.noise_floor = noise
    return library


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="introspect demo --out folders")
    parser.add_argument("--kind-resolution", type=float, default=0.0, metavar="R",
                        help="floor of the kind models' emissions, a share of each feature's training "
                             "spread (default 0: the noise floor alone)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel kind-model fits")
    args = parser.parse_args()
    for r in args.runs:
        missing = [p for p in ("library/library.json", "kinds", "runs") if not (r / p).exists()]
        if missing:
            parser.error(f"{r}: not an `introspect demo --out` folder (no {', '.join(missing)})")
    warnings.simplefilter("ignore")   # kinds met too rarely in a skill, loader notes
    right_all = detected_all = 0
    for folder in args.runs:
        library = retrained_kinds(folder, args.kind_resolution, args.jobs)
        right, detected, wrong = 0, 0, []
        for run in sorted(p for p in (folder / "runs").iterdir() if (p / "trial.json").exists()):
            trial = replayed(run, folder / "replays" / run.name)
            if trial.anomaly is None:
                continue
            window, alarmed, where = alarm_window(library, library.kinds, trial)
            if not alarmed:
                continue
            detected += 1
            call = library.kinds.classify(window, where).kind
            kind = trial.anomaly["kind"]
            # a kind held out of the run's training (`--holdout-kind`) is right when called unknown
            if call == (kind if kind in library.kinds.models else UNKNOWN):
                right += 1
            else:
                wrong.append(f"{run.name} called {call} (raised in {where})")
        print(f"{folder.name}: {right} / {detected} detected anomalies called right, z* {library.kinds.z:.3g}"
              + ("; " + "; ".join(wrong) if wrong else ""), flush=True)
        right_all, detected_all = right_all + right, detected_all + detected
    print(f"all: {right_all} / {detected_all} called right")


if __name__ == "__main__":
    main()
