"""Wall time and peak memory against the data's size: long recordings (a skill left running for
minutes at 1 kHz) and folders of many trials, through the commands a user runs on them.

    python benchmarks/long_recordings.py [--minutes 5,10] [--trials 4] [--many 50,100] [--sweeps 20]
        [--tick-minutes 20] [--mcap-minutes 5] [--mcap-speed 10] [--keep DIR]

Records 4 nominal snap assemblies at 1 kHz on the simulated world (`introspect simulate`), then
makes --trials trials of each length in --minutes from them, their mate held (its last second
repeated with fresh noise of the mate's own size) until the trial lasts that long, and folders of
each number in --many of trials of the recorded length (copies with noise). Each command runs in a process of its own,
one worker (`--jobs 1`), and prints its wall time and the process's peak resident memory; then,
per command, what each added minute of recording cost from one length (or number of trials) to
the next (a cost that grows faster than the data shows as figures that grow from step to step). Then, with the library of the longest trials, the live introspector's tick
in the first minute and the last of a mate held for --tick-minutes (past the longest training
mate too), `TrialWriter.append` in the first and last minute of a trial that long, and a live
run of --mcap-minutes recorded to MCAP by the telemetry (the tick's cost, first and last minute,
and the worker's memory; its ticks --mcap-speed times faster than real time).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from introspection import Introspector, SkillLibrary
from introspection.datasets import Segment, TrialWriter, load_trials, write_trial

RATE = 1000
# the process's own peak resident memory in KB: Linux's VmHWM (ru_maxrss would count the
# benchmark's own memory, which the child inherits up to its exec), ru_maxrss elsewhere
PEAK = ("def peak_kb():\n"
        "    try:\n"
        "        return int(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])\n"
        "    except (OSError, StopIteration):\n"
        "        import resource\n"
        "        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // (1024 if sys.platform == 'darwin' else 1)\n")
STAGE = ("import sys\n" + PEAK +
         "from introspection.cli import main\n"
         "rc = main(sys.argv[1:])\n"
         "print('peak-kb', peak_kb(), file=sys.stderr)\n"
         "sys.exit(rc)\n")
LOAD = ("import sys\n" + PEAK +
        "from introspection.datasets import load_trials\n"
        "load_trials(sys.argv[1])\n"
        "print('peak-kb', peak_kb(), file=sys.stderr)\n")


def stage(label: str, code: str, args: list[str], minutes: float, grown: dict) -> None:
    """Run one stage, print its wall time and peak memory, and keep them under `label` by size."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode:
        sys.exit(f"{label} failed (exit {done.returncode}):\n{done.stderr}")
    kb = int(done.stderr.rsplit("peak-kb", 1)[1].split()[0])
    print(f"{label:<34} {wall:8.1f} s {kb / 1024:8.0f} MB", flush=True)
    grown.setdefault(label, []).append((minutes, wall, kb / 1024))


def print_growth(grown: dict) -> None:
    """Per stage, what each added minute of recording cost from one size to the next: figures that
    grow from step to step are a cost growing faster than the data."""
    for label, sizes in grown.items():
        steps = [f"{a[0]:.3g} to {b[0]:.3g} min: {(b[1] - a[1]) / (b[0] - a[0]):.2f} s, "
                 f"{(b[2] - a[2]) / (b[0] - a[0]):.1f} MB"
                 for a, b in zip(sizes, sizes[1:]) if b[0] > a[0]]
        if steps:
            print(f"{label:<34} per added minute of recording, {'; '.join(steps)}")


def held_mate(trial, minutes: float, rng, name: str):
    """`trial` with its last skill (the mate) held until the trial lasts `minutes`."""
    n = int(minutes * 60 * trial.rate_hz)
    mate, tail = trial.skills[-1], int(trial.rate_hz)
    extra = max(0, n - mate.end)
    reps = extra // tail + 1
    noise = np.std(np.diff(trial.wrench[mate.start:mate.end], axis=0), axis=0)
    wrench = np.tile(trial.wrench[mate.end - tail:mate.end], (reps, 1))[:extra]
    wrench = wrench + rng.normal(size=wrench.shape) * noise
    pose = np.tile(trial.pose[mate.end - tail:mate.end], (reps, 1))[:extra]
    wrench = np.vstack([trial.wrench[:mate.end], wrench])
    pose = np.vstack([trial.pose[:mate.end], pose])
    skills = trial.skills[:-1] + [Segment(mate.name, mate.start, len(wrench))]
    return replace(trial, name=name, t=np.arange(len(wrench)) / trial.rate_hz, wrench=wrench, pose=pose,
                   skills=skills, extra={}, source=None)


def noisy_copy(trial, rng, name: str):
    return replace(trial, name=name, wrench=trial.wrench + rng.normal(scale=0.01, size=trial.wrench.shape),
                   extra={}, source=None)


def minute_percentiles(seconds: np.ndarray, minute: int) -> str:
    x = seconds[minute * 60 * RATE:(minute + 1) * 60 * RATE] * 1e6
    return f"p50 {np.median(x):6.1f} us, p99 {np.percentile(x, 99):6.1f} us"


def tick_times(library_dir: Path, base, minutes: float, rng) -> None:
    lib = SkillLibrary.load(library_dir)
    trial = held_mate(base, minutes, rng, "tick")
    mate = trial.skills[-1]
    rows = np.hstack([trial.wrench, trial.pose])[mate.start:mate.end]
    intro = Introspector(lib)
    intro.reset(mate.name)
    clock, dt = time.perf_counter, np.empty(len(rows))
    for i, row in enumerate(rows):
        start = clock()
        intro.update(row, skill=mate.name)
        dt[i] = clock() - start
    last = max(0, len(rows) // (60 * RATE) - 1)
    longest = len(lib.skills[mate.name].expected.mu) / lib.settings.model_rate_hz / 60
    print(f"introspector tick, {mate.name} held {len(rows) / RATE / 60:.1f} min (longest training "
          f"{mate.name} {longest:.1f} min): minute 1 {minute_percentiles(dt, 0)}; minute {last + 1} "
          f"{minute_percentiles(dt, last)}")


def writer_times(folder: Path, minutes: float, rng) -> None:
    n = int(minutes * 60 * RATE)
    wrench, pose = rng.normal(size=(RATE, 6)), rng.normal(size=(RATE, 6))
    clock, dt = time.perf_counter, np.empty(n)
    with TrialWriter(folder, rate_hz=RATE, extra_columns=("cmd_fz",)) as writer:
        writer.start_skill("mate")
        for i in range(n):
            start = clock()
            writer.append(i / RATE, wrench[i % RATE], pose[i % RATE], (float(i % 7),))
            dt[i] = clock() - start
        writer.finish("success")
    last = max(0, n // (60 * RATE) - 1)
    print(f"TrialWriter.append, {minutes:g} min at 1 kHz: minute 1 {minute_percentiles(dt, 0)}; "
          f"minute {last + 1} {minute_percentiles(dt, last)}")


def resident_mb(pid: int) -> float:
    """A process's resident memory (Linux's /proc; NaN elsewhere)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024
    except (OSError, StopIteration):
        return float("nan")


def telemetry_times(path: Path, minutes: float, speed: float, rng) -> None:
    """A long live run's MCAP recording: ticks into the telemetry at `speed` times real time, a
    verdict every 5th (200 Hz frames), the worker's memory and the tick's cost minute by minute."""
    from introspection.telemetry.publisher import Telemetry
    n = int(minutes * 60 * RATE)
    wrench, pose = rng.normal(size=(RATE, 6)), rng.normal(size=(RATE, 6))
    clock, dt, worker = time.perf_counter, np.empty(n), []
    with Telemetry() as tel:
        tel.start_trial(path)
        tel.skill(0.0, "mate")
        skill, none = tel.code("mate"), tel.code(None)
        start = clock()
        for i in range(n):
            t, row = i / RATE, i % RATE
            before = clock()
            if i % 5 == 4:
                tel.tick_verdict(t, wrench[row], pose[row], skill, skill, 0.9, -i, -2.0 * i, 0.0, none, 0.5, 0.0, 3.0)
            else:
                tel.tick(t, wrench[row], pose[row])
            dt[i] = clock() - before
            if (ahead := t / speed - (clock() - start)) > 0.002:
                time.sleep(ahead)
            if (i + 1) % (60 * RATE) == 0:
                worker.append(resident_mb(tel._proc.pid))
        info = tel.end_trial(n / RATE, outcome="success")
    last = max(0, n // (60 * RATE) - 1)
    print(f"telemetry tick into the MCAP recording, {minutes:g} min at 1 kHz: minute 1 {minute_percentiles(dt, 0)}; "
          f"minute {last + 1} {minute_percentiles(dt, last)}; the worker's memory {worker[0]:.0f} MB after "
          f"a minute, {worker[-1]:.0f} MB at the end; {info['messages']} messages ({info['lost']} lost), "
          f"{path.stat().st_size / 1e6:.0f} MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", default="5,10", help="trial lengths [min], comma-separated")
    ap.add_argument("--trials", type=int, default=4, help="trials of each length")
    ap.add_argument("--many", default="50,100", help="numbers of trials of the recorded length, comma-separated "
                    "(0: none)")
    ap.add_argument("--sweeps", type=int, default=20, help="Gibbs sweeps of each training")
    ap.add_argument("--tick-minutes", type=float, default=20.0, help="the held mate of the tick timing")
    ap.add_argument("--mcap-minutes", type=float, default=5.0, help="a live run recorded to MCAP (0: none)")
    ap.add_argument("--mcap-speed", type=float, default=10.0, help="its ticks at this many times real time")
    ap.add_argument("--keep", type=Path, help="make the data in this (new) folder and keep it")
    args = ap.parse_args()
    lengths = [float(m) for m in args.minutes.split(",") if float(m) > 0]
    counts = [int(n) for n in args.many.split(",") if int(n) > 0]
    root = Path(tempfile.mkdtemp(prefix="long-recordings-")) if args.keep is None else args.keep
    root.mkdir(parents=True, exist_ok=args.keep is None)
    rng = np.random.default_rng(0)
    try:
        subprocess.run([sys.executable, "-m", "introspection.cli", "simulate", "--trials", "4", "--rate",
                        str(RATE), "--out", str(root / "base"), "--quiet"], check=True, stdout=subprocess.DEVNULL)
        bases = load_trials(root / "base")
        recorded = sum(len(b) for b in bases) / len(bases) / RATE / 60
        library, grown = None, {}
        for minutes in lengths:
            data = root / f"{minutes:g}min"
            for i in range(args.trials):
                write_trial(held_mate(bases[i % len(bases)], minutes, rng, f"{i:04d}-nominal"), data / f"{i:04d}-nominal")
            total = minutes * args.trials
            label = f"{args.trials} trials of {minutes:g} min"
            print(f"-- {label} ({total:g} min of recording at 1 kHz)")
            stage("load_trials", LOAD, [data], total, grown)
            library = root / f"library-{minutes:g}min"
            stage("introspect train", STAGE, ["train", data, "--out", library, "--sweeps", args.sweeps,
                                              "--jobs", 1, "--quiet"], total, grown)
            stage("introspect evaluate", STAGE, ["evaluate", "--library", library, "--nominal", data,
                                                 "--json", root / f"evaluate-{minutes:g}.json"], total, grown)
            stage("introspect crossval (2 folds)", STAGE,
                  ["crossval", data, "--folds", 2, "--configs", "shdp-var2-wrench-pose", "--sweeps", args.sweeps,
                   "--jobs", 1, "--quiet", "--json", root / f"crossval-{minutes:g}.json"], total, grown)
            stage("introspect label (one trial)", STAGE, ["label", data / "0000-nominal", "--kind", "held",
                                                          "--onset", 1], minutes, grown)
        many: dict = {}
        for count in counts:
            data = root / f"many-{count}"
            for i in range(count):
                write_trial(noisy_copy(bases[i % len(bases)], rng, f"{i:04d}-nominal"), data / f"{i:04d}-nominal")
            total = count * recorded
            print(f"-- {count} trials of {recorded * 60:.1f} s ({total:.1f} min of recording at 1 kHz)")
            stage("load_trials", LOAD, [data], total, many)
            stage("introspect train", STAGE, ["train", data, "--out", root / f"library-{count}", "--sweeps",
                                              args.sweeps, "--jobs", 1, "--quiet"], total, many)
            stage("introspect evaluate", STAGE, ["evaluate", "--library", root / f"library-{count}", "--nominal",
                                                 data, "--json", root / f"evaluate-{count}.json"], total, many)
            stage("introspect crossval (2 folds)", STAGE,
                  ["crossval", data, "--folds", 2, "--configs", "shdp-var2-wrench-pose", "--sweeps", args.sweeps,
                   "--jobs", 1, "--quiet", "--json", root / f"crossval-{count}.json"], total, many)
        if len(lengths) > 1:
            print("-- growth with the recordings' length")
            print_growth(grown)
        if len(counts) > 1:
            print("-- growth with the number of trials")
            print_growth(many)
        print("-- per tick")
        if library is not None:
            tick_times(library, bases[0], args.tick_minutes, rng)
        writer_times(root / "written", args.tick_minutes, rng)
        if args.mcap_minutes:
            telemetry_times(root / "live.mcap", args.mcap_minutes, args.mcap_speed, rng)
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
