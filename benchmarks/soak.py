"""Many snap-assembly trials in one process: does anything grow or drift from trial to trial?

    python benchmarks/soak.py [--trials 200] [--driver sim|jr3-can] [--library LIB] [--seed S]
        [--anomaly none|KIND|mixed] [--mcap] [--live PORT] [--record DIR]

One `fsm.SnapAssembly` kit and one `IntrospectionPlugin` (with --library, at the driver's rate,
keeping its history) serve every trial, as a cell running all day keeps them; each trial opens its
own world (--seed S: the same world every trial) and, with --driver jr3-can, its JR3 CAN emulator.
Prints per trial: the process's resident memory, open file descriptors and threads (the OS's),
the p99 of the tick and of its work after the sensor read (`TrialResult.tick_us`, `work_us`), the
wall time, the anomaly kind, the outcome and a digest of the recorded signals (on the lockstep
simulated world the same seed and kind give the same recording: a digest that changes is state
carried from trial to trial), and with --library the plugin's `alarms` and `history` lengths. At
the end (Ctrl-C too): the first tenth of the trials against the last tenth.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fsm import IntrospectionPlugin, SnapAssembly, run_trial
from introspection.commands.sim_trials import CHOICES, open_emulated, trial_kinds
from introspection.commands.whole_number import at_least, seed as seed_number
from introspection.datasets import trial_recorder
from sim_drivers.backends import open_sim
from sim_drivers.scenario import Scenario


def rss_kb() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def os_threads() -> int:
    return len(os.listdir("/proc/self/task"))


def digest(folder: Path) -> str:
    """A digest of the trial's recorded signals."""
    return hashlib.sha1((folder / "signals.csv").read_bytes()).hexdigest()[:10]


def open_world(driver: str, kind: str | None, seed: int, rate_hz: float):
    """(sensor, arm, stop): a fresh world of `seed`, through the driver's emulator for jr3-can."""
    scenario = Scenario(anomaly=kind)
    if driver == "sim":
        sensor, arm, _ = open_sim(scenario, seed=seed, rate_hz=rate_hz)
        return sensor, arm, lambda: None
    sensor, arm, _, emulators = open_emulated(driver, {}, scenario, seed)
    return sensor, arm, emulators.stop


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=at_least(1), default=200)
    ap.add_argument("--driver", choices=("sim", "jr3-can"), default="sim")
    ap.add_argument("--library", type=Path, help="a skill library at the driver's rate (200 Hz sim, 1 kHz jr3-can)")
    ap.add_argument("--seed", type=seed_number, help="every trial on this world seed (default: seed = trial number)")
    ap.add_argument("--anomaly", default="none", choices=CHOICES,
                    help="nominal trials, one anomaly kind, or mixed: nominal and the kinds in turn")
    ap.add_argument("--mcap", action="store_true", help="record trial.mcap too (the telemetry worker)")
    ap.add_argument("--live", type=int, metavar="PORT", help="serve the live view too (0: a free port)")
    ap.add_argument("--record", type=Path, help="keep the recordings here (default: a temporary folder)")
    args = ap.parse_args()
    rate = 200.0 if args.driver == "sim" else 1000.0
    kit = SnapAssembly()
    plugins = [kit.guard]
    introspection = None
    if args.library is not None:
        from introspection import Introspector, SkillLibrary
        introspection = IntrospectionPlugin(Introspector(SkillLibrary.load(args.library), rate_hz=rate),
                                            keep_history=True)
        plugins.append(introspection)
    telemetry = None
    if args.mcap or args.live is not None:
        from introspection.commands.telemetry_options import with_telemetry
        from introspection.telemetry import Telemetry
        telemetry = Telemetry(live_port=args.live)
    scratch = None if args.record else tempfile.TemporaryDirectory(prefix="soak-")
    root = args.record or Path(scratch.name)
    rows = []
    kinds = trial_kinds(args.anomaly, args.trials)
    print(f"{'trial':>5} {'rss MB':>7} {'fds':>4} {'thr':>4} {'p99 us':>7} {'work99':>7} {'wall s':>6}  {'kind':10s} outcome   digest"
          + ("      alarms history" if introspection else ""), flush=True)
    try:   # Ctrl-C ends the soak with the figures so far
        for i in range(args.trials):
            seed = i if args.seed is None else args.seed
            out = root / f"{i:04d}"
            sensor, arm, stop = open_world(args.driver, kinds[i], seed, rate)
            trial_plugins = plugins
            if telemetry is not None:
                trial_plugins, _ = with_telemetry(telemetry, plugins, introspection, out, args.mcap)
            t0 = time.perf_counter()
            try:
                res = run_trial(sensor, arm, kit.task, plugins=trial_plugins, recoveries=kit.recoveries,
                                controller=kit.controller(rate), rate_hz=rate, recorder=trial_recorder(out),
                                max_duration_s=60.0, read_timeout=0.1 if args.driver == "sim" else 0.5)
            finally:
                sensor.close()
                arm.close()
                stop()
            wall = time.perf_counter() - t0
            row = (rss_kb() / 1024, open_fds(), os_threads(), res.tick_percentile_us(99),
                   float(np.percentile(res.work_us, 99)), wall)
            rows.append(row)
            extra = f"  {len(introspection.alarms):6d} {len(introspection.history):7d}" if introspection else ""
            print(f"{i:5d} {row[0]:7.1f} {row[1]:4d} {row[2]:4d} {row[3]:7.0f} {row[4]:7.0f} {row[5]:6.2f}  {kinds[i] or 'nominal':10s} {res.outcome:8s}  "
                  f"{digest(out)}{extra}"
                  + (f"  {res.reason}" if res.reason else ""), flush=True)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    if telemetry is not None:
        telemetry.close()
    if scratch is not None:
        scratch.cleanup()
    if not rows:
        sys.exit("no trial finished: nothing to compare")
    a = np.array(rows)
    n = max(1, len(a) // 10)
    first, last = a[:n].mean(0), a[-n:].mean(0)
    names = ("rss MB", "fds", "threads", "tick p99 us", "work p99 us", "wall s")
    print(f"first {n} trials against last {n} (means):")
    for name, f, l in zip(names, first, last):
        print(f"  {name:12s} {f:9.2f} -> {l:9.2f}  ({l - f:+.2f})")
    print(f"load average at the end: {os.getloadavg()} on {os.cpu_count()} cpus")


if __name__ == "__main__":
    main()
