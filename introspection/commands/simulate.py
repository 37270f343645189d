"""`introspect simulate`: record snap-assembly trials by running the executor on the simulated world.

Each trial runs the task (approach, align, insert, mate) with the hybrid controller, the physical
guard and the recoveries on a fresh world seeded `--seed + i`, and is recorded in the project's
trial format under OUT/NNNN-KIND (KIND "nominal" or the anomaly kind, with the true onset in the
recording's anomaly label). OUT/summary.json lists every trial's outcome.

`--driver jr3-can` or `--driver jr3-udp` records through that sensor's protocol emulator (the
world streamed at 1 kHz, read by the real driver), so that a library learns the signal path the
robot will see: `introspect simulate --driver jr3-can --rate 1000 --trials 20 --out trials/`.
`--arm ur-rtde` (with or without `--emulate` after it) drives the world's arm through the ur-rtde
driver and the RTDE robot emulator as well: `introspect simulate --driver jr3-can --emulate --arm
ur-rtde --emulate --rate 1000 ...` records the path of `introspect run` with the same options.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tqdm import tqdm

from atomic_io import write_text
from drivers import DriverError

from introspection.commands.emulate_option import add_emulate_option
from introspection.commands.output_paths import check_folder
from introspection.commands.sensor import parse_option
from introspection.commands.sim_trials import (CHOICES, EMULATED_ARMS, EMULATED_DRIVERS, EMULATED_RATE_HZ,
                                               check_arm_options, default_rate_hz, run_sim_trial, trial_kinds)
from introspection.commands.whole_number import seed
from introspection.datasets.trial_format import holds_trial

USER_ERRORS = (DriverError,)   # a driver's bad options, an emulator it cannot reach


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int, required=True, help="number of trials to record")
    parser.add_argument("--anomaly", default="none", choices=CHOICES,
                        help="nominal trials (none), one anomaly kind, or mixed (nominal and each kind in turn)")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the first trial (trial i uses seed + i)")
    parser.add_argument("--out", type=Path, required=True, help="folder to record the trials into")
    parser.add_argument("--rate", type=float,
                        help="control and recording rate [Hz] (default: 200 with --driver sim, 1000 with "
                             "jr3-can / jr3-udp, their emulators' stream)")
    parser.add_argument("--driver", default="sim", choices=("sim",) + EMULATED_DRIVERS,
                        help="sensor path: the simulated sensor in lockstep (sim) or a driver reading "
                             "its protocol emulator (at 1 kHz)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help="sensor driver option, repeatable (e.g. jr3-udp's counts_per_force=1000000)")
    add_emulate_option(parser, "the sensor driver reads its protocol emulator (always so here)")
    parser.add_argument("--arm", choices=EMULATED_ARMS,
                        help="drive the world's arm through this driver and its robot emulator "
                             "(default: directly)")
    parser.add_argument("--arm-option", action="append", default=[], metavar="KEY=VALUE",
                        help="arm driver option, repeatable (e.g. frequency=500)")
    parser.add_argument("--protocol", type=int, default=1, choices=(1, 2),
                        help="1: the default task; 2: HIRO's second 2012 protocol (one-sample align, long insert)")
    parser.add_argument("--no-guard", action="store_true",
                        help="do not let the physical guard raise anomalies (no detection, no recovery)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=1) + "\n")


def simulate(trials: int, anomaly: str, seed: int, out: Path, rate_hz: float = 200.0,
             detect: bool = True, progress: bool = False, protocol: int = 1, driver: str = "sim",
             driver_options: dict | None = None, arm: str | None = None,
             arm_options: dict | None = None) -> list[dict]:
    """Record `trials` trials into `out`; returns one summary dict per trial (also in summary.json)."""
    if trials < 1:
        raise ValueError(f"--trials must be >= 1, got {trials}")
    if not rate_hz > 0:
        raise ValueError(f"--rate must be > 0 Hz, got {rate_hz}")
    out = Path(out)
    kinds = trial_kinds(anomaly, trials)
    folders = [out / f"{i:04d}-{kind or 'nominal'}" for i, kind in enumerate(kinds)]
    check_out(out, folders)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, kind in enumerate(tqdm(kinds, desc="trials", unit="trial", disable=not progress)):
        folder = folders[i]
        result, truth = run_sim_trial(kind, seed + i, rate_hz, out=folder, detect=detect,
                                      protocol=protocol, driver=driver, driver_options=driver_options,
                                      arm=arm, arm_options=arm_options)
        rows.append({"trial": folder.name, "seed": seed + i, "kind": kind,
                     "outcome": result.outcome, "reason": result.reason,
                     "assembled": truth["assembled"], "anomalies": result.anomalies,
                     "recoveries": result.recoveries, "duration_s": round(result.duration_s, 3)})
        write_json(out / "summary.json", {"rate_hz": rate_hz, "protocol": protocol, "driver": driver,
                                          "arm": arm or "sim", "trials": rows})
    return rows


def check_out(out: Path, folders: list[Path]) -> None:
    """Refuse, before the first trial, an --out that cannot be written or that holds an earlier
    recording: a trial where one of these would go, or the summary.json this one would replace."""
    check_folder(out, "--out")
    taken = [f for f in folders if f.exists() and (not f.is_dir() or holds_trial(f))]
    if taken:
        raise FileExistsError(f"--out {out}: {taken[0]} already holds a trial, choose a new folder")
    if (out / "summary.json").exists():
        raise FileExistsError(f"--out {out}: already holds a recording (summary.json), choose a new folder")


def run(args) -> int:
    if args.emulate and args.driver == "sim":
        raise ValueError("--emulate: the lockstep simulated sensor (--driver sim) has no emulator; "
                         "choose --driver jr3-can or jr3-udp")
    check_arm_options(args.arm, args.arm_option)
    options = dict(parse_option(t) for t in args.option)
    rate_hz = default_rate_hz(args.driver, options) if args.rate is None else args.rate
    if args.driver != "sim" and rate_hz != EMULATED_RATE_HZ:
        given = f"--rate {rate_hz:g}" if args.rate is not None else f"{rate_hz:g} Hz from --option period_us"
        raise ValueError(f"--driver {args.driver} streams the simulated world through its emulator at 1 kHz: "
                         f"the rate must be 1000 Hz, got {given}")
    rows = simulate(args.trials, args.anomaly, args.seed, args.out, rate_hz,
                    detect=not args.no_guard, progress=not args.quiet and sys.stderr.isatty(),
                    protocol=args.protocol, driver=args.driver, driver_options=options,
                    arm=args.arm, arm_options=dict(parse_option(t, "--arm-option") for t in args.arm_option))
    done = sum(r["outcome"] == "success" for r in rows)
    print(f"recorded {len(rows)} trials in {args.out}: {done} succeeded, {len(rows) - done} failed")
    return 0
