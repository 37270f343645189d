"""Speed of the simulated world: a 30 s trial with 1 kHz physics (budget: 0.3 s, 100x real time).

    python benchmarks/sim_speed.py [--repeats 7]

Prints the median wall time over the repeats of: the whole 30 s trial driven through
`World.step` at 200 Hz and at 1 kHz control (a pose command every period), the physics kernel
alone for 30 s, and one scripted nominal trial (`run_scripted_trial`).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim_drivers import physics  # noqa: E402
from sim_drivers.geometry import START_POSE  # noqa: E402
from sim_drivers.scripted import run_scripted_trial  # noqa: E402
from sim_drivers.world import World  # noqa: E402


def trial_30s(rate_hz: float) -> float:
    world = World(seed=0, rate_hz=rate_hz)
    n = int(30 * rate_hz)
    target = START_POSE.copy()
    t0 = time.perf_counter()
    for i in range(n):
        target[2] = START_POSE[2] - 0.06 * i / n      # down through contact and the snaps
        world.command_pose(target)
        world.step()
    return time.perf_counter() - t0


def kernel_30s() -> float:
    world = World(seed=0)
    noise = np.random.default_rng(0).standard_normal((int(30 * world.params.sensor_hz), 7))
    t0 = time.perf_counter()
    physics.advance(world._st, world._hooks, world._p, noise)
    return time.perf_counter() - t0


def scripted() -> float:
    t0 = time.perf_counter()
    run_scripted_trial(seed=0)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    trial_30s(200.0)  # compile or load the numba cache
    cases = [("30 s trial, 200 Hz control, 1 kHz physics", lambda: trial_30s(200.0)),
             ("30 s trial, 1 kHz control, 1 kHz physics", lambda: trial_30s(1000.0)),
             ("physics kernel alone, 30 s (8 kHz sensor ticks)", kernel_30s),
             ("scripted nominal trial (about 26 s)", scripted)]
    for name, fn in cases:
        times = [fn() for _ in range(args.repeats)]
        print(f"{name}: median {statistics.median(times):.4f} s "
              f"(min {min(times):.4f}, max {max(times):.4f}, n={args.repeats})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
