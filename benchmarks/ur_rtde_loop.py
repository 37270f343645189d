"""Tick statistics of the snap assembly through both protocols: the wrench from the JR3 CAN (or
UDP) emulator, the arm through the ur-rtde driver and the RTDE robot emulator, at 1 kHz.

    python benchmarks/ur_rtde_loop.py [--trials 3] [--driver jr3-can] [--library LIB] [--direct]

Prints per trial and as medians over the trials: the full tick (from the sensor read on; the read
waits for the stream, so its p50 is about the period), the work after the sample arrived
(arm state, controller, arm command, plugins, recording, chart), the ticks whose work overran the
1 ms period, and the driver's package counters. `--direct` runs the same trials with the world's
arm driven directly (the JR3-only path) for comparison. With `--library` the introspector runs too.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from fsm import SnapAssembly
from introspection.commands.run import load_introspector
from introspection.commands.sim_trials import run_sim_trial


def one_path(args, arm, folder: Path) -> list[dict]:
    rows = []
    for i in range(args.trials):
        plugins = [load_introspector(args.library, None, 1000.0, args.driver, arm=arm or "sim",
                                     task_skills=SnapAssembly().task.skill_names)] \
            if args.library else []
        res, _ = run_sim_trial(None, args.seed + i, 1000.0, out=folder / f"t{i}", plugins=plugins,
                               driver=args.driver, arm=arm)
        meta = json.loads((folder / f"t{i}" / "trial.json").read_text())["meta"]
        row = {"outcome": res.outcome, "anomalies": res.anomalies, "ticks": res.ticks,
               "tick_p50": np.percentile(res.tick_us, 50), "tick_p99": np.percentile(res.tick_us, 99),
               "work_p50": np.percentile(res.work_us, 50), "work_p99": np.percentile(res.work_us, 99),
               "work_max": res.work_us.max(), "late_ticks": res.late_ticks,
               "arm_stats": meta.get("arm_stats", {})}
        rows.append(row)
        stats = row["arm_stats"]
        packages = (f", packages {stats['received']} received, {stats['late']} late"
                    if "received" in stats else "")
        print(f"  trial {i}: {res.outcome}, {res.anomalies} anomalies, {res.ticks} ticks, tick p50 "
              f"{row['tick_p50']:.0f} p99 {row['tick_p99']:.0f} us, work p50 {row['work_p50']:.0f} "
              f"p99 {row['work_p99']:.0f} max {row['work_max']:.0f} us, {res.late_ticks} late ticks"
              f"{packages}", flush=True)
    med = lambda key: float(np.median([r[key] for r in rows]))
    print(f"  median over {len(rows)} trials: tick p50 {med('tick_p50'):.0f} us p99 {med('tick_p99'):.0f} us; "
          f"work p50 {med('work_p50'):.0f} us p99 {med('work_p99'):.0f} us; late ticks {med('late_ticks'):.0f} "
          f"of {med('ticks'):.0f}")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--driver", default="jr3-can", choices=("jr3-can", "jr3-udp"))
    ap.add_argument("--library", type=Path, help="a library trained through this path: live introspection")
    ap.add_argument("--direct", action="store_true", help="also run the trials with the arm driven directly")
    args = ap.parse_args()
    if args.direct and args.library:
        ap.error("--direct times the other arm path, which a library trained through ur-rtde does not "
                 "serve: give one of --direct and --library")
    paths = [("ur-rtde", "ur-rtde")] + ([("direct", None)] if args.direct else [])
    with tempfile.TemporaryDirectory() as tmp:
        for name, arm in paths:
            print(f"{args.driver} + arm {name}:", flush=True)
            one_path(args, arm, Path(tmp) / name)
    print(f"load average at the end (1, 5, 15 min): {os.getloadavg()} on {os.cpu_count()} cpus")


if __name__ == "__main__":
    main()
