"""Time the executor's full tick at 1 kHz: sensor read, controller, plugins (physical guard and a
four-skill introspector), chart check and recording, on the simulated snap assembly.

    python benchmarks/tick.py [--trials 3] [--rate 1000] [--library LIB | --train N] [--live PORT] [--mcap]

Prints p50 / p99 in microseconds of the full tick (from the sensor read on; with the simulated
sensor the read is the world's physics step, timed apart too) and of the work after the read.
With --library the real introspector runs on that library (trained at --rate: another rate is
refused); --train N first records N nominal trials at --rate and trains a library on them (a few
minutes). Timings are printed only when every timed trial succeeded with no anomaly raised: a
trial cut short by a false alarm and its recoveries times another loop. Without either the
introspector is a stand-in of the same shape and cost as the online forward step of the skill
models (numba; every tick; 4 skills x L = 20 states, VAR(2) on 18 features, one kept sample each),
and the output says so.

With --live and/or --mcap every trial runs twice, without and with the telemetry (the Foxglove
live server with a client subscribed to every channel, in a process of its own, and/or the MCAP
recording), in turn, and the figures of both are printed, with the ratio of their per-trial p99
medians.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from fsm import IntrospectionPlugin
from introspection.commands.sim_trials import run_sim_trial
from introspection.commands.telemetry_options import with_telemetry

SKILLS = ("approach", "align", "insert", "mate")


@njit(cache=True)
def _forward(row, x, order, d, W, lognorm, log_pi, alpha, cum):
    """One forward step of M models with L states each (log domain), VAR emissions by whitening.

    Features: wrench, its first difference, pose (d = 18); x = [y(t-1) .. y(t-order); 1; y(t)].
    """
    prev = x[-d:].copy()
    for i in range((order - 1) * d - 1, -1, -1):
        x[d + i] = x[i]
    x[:d] = prev
    x[order * d] = 1.0
    for i in range(6):
        x[-d + i] = row[i]
        x[-d + 6 + i] = row[i] - prev[i]
        x[-d + 12 + i] = row[6 + i]
    M, L = lognorm.shape[0], lognorm.shape[1]
    r = W @ x
    rows = r.shape[0] // (M * L)
    out = np.empty(M)
    for m in range(M):
        ll = np.empty(L)
        for k in range(L):
            acc = 0.0
            base = (m * L + k) * rows
            for i in range(base, base + rows):
                acc += r[i] * r[i]
            ll[k] = lognorm[m, k] - 0.5 * acc
        new = np.empty(L)
        for k in range(L):
            mx = -np.inf
            for j in range(L):
                v = alpha[m, j] + log_pi[m, j, k]
                if v > mx:
                    mx = v
            s = 0.0
            for j in range(L):
                s += np.exp(alpha[m, j] + log_pi[m, j, k] - mx)
            new[k] = mx + np.log(s) + ll[k]
        mx = new.max()
        norm = mx + np.log(np.exp(new - mx).sum())
        alpha[m] = new - norm
        cum[m] += norm
        out[m] = cum[m]
    return out


@dataclass
class StandInVerdict:
    anomaly: bool
    identified: str
    confidence: float
    loglik: dict
    threshold: float


class StandInIntrospector:
    """The online introspector's per-tick arithmetic with random model parameters."""

    def __init__(self, states=20, features=18, order=2, seed=0):
        if features != 18:
            raise ValueError("the stand-in builds 18 features (wrench, its difference, pose)")
        rng = np.random.default_rng(seed)
        M, L, d = len(SKILLS), states, features
        self.p = order * d + 1 + d              # [lagged features; 1; features]
        self.W = rng.normal(0, 0.05, (M * L * d, self.p))
        self.lognorm = rng.normal(0, 1, (M, L))
        self.log_pi = np.log(rng.dirichlet(np.ones(L), size=(M, L)))
        self.order, self.d = order, d
        self.reset("approach")

    def reset(self, skill):
        self.alpha = np.full((len(SKILLS), self.lognorm.shape[1]), -np.log(self.lognorm.shape[1]))
        self.cum = np.zeros(len(SKILLS))
        self.x = np.zeros(self.p)

    def update(self, row, skill):
        ll = _forward(row, self.x, self.order, self.d, self.W, self.lognorm, self.log_pi,
                      self.alpha, self.cum)
        loglik = dict(zip(SKILLS, ll))
        best = SKILLS[int(np.argmax(ll))]
        return StandInVerdict(False, best, 1.0, loglik, -np.inf)


def _percentiles(label, tick, work, read, rate):
    p = lambda a, q: np.percentile(a, q)
    print(f"{label}: {len(tick)} ticks")
    print(f"  full tick      p50 {p(tick, 50):7.1f} us   p95 {p(tick, 95):7.1f} us   p99 {p(tick, 99):7.1f} us   max {tick.max():8.1f} us")
    print(f"    sensor read  p50 {p(read, 50):7.1f} us   p99 {p(read, 99):7.1f} us   (simulated world physics step)")
    print(f"    after read   p50 {p(work, 50):7.1f} us   p99 {p(work, 99):7.1f} us   (controller, plugins, chart, recording)")
    print(f"  ticks over the {1e6 / rate:.0f} us period: {int(np.sum(tick > 1e6 / rate))}")


def _start_telemetry(args):
    """(Telemetry, client process or None): with --live, a client subscribed to every channel."""
    from introspection.telemetry import Telemetry
    telemetry = Telemetry(live_port=args.live)
    if args.live is None:
        return telemetry, None
    client = subprocess.Popen([sys.executable, str(Path(__file__).with_name("foxglove_client.py")),
                               "--port", str(telemetry.port), "--idle", "30"], stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not telemetry.live_status().get("subscriptions") and time.monotonic() < deadline:
        time.sleep(0.1)   # connected and subscribed before the first trial
    return telemetry, client


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--library", type=Path, help="a skill library: time the real introspector")
    ap.add_argument("--train", type=int, metavar="N",
                    help="record N nominal trials at --rate and time a library trained on them")
    ap.add_argument("--sweeps", type=int, default=200, help="with --train: Gibbs sweeps (default 200)")
    ap.add_argument("--live", type=int, metavar="PORT", help="also time the trials with the live server")
    ap.add_argument("--mcap", action="store_true", help="also time the trials recording trial.mcap")
    args = ap.parse_args()
    if args.library or args.train:
        from introspection import Introspector, SkillLibrary
        library = SkillLibrary.load(args.library) if args.library else train_library(args)
        make = lambda: Introspector(library, rate_hz=args.rate)
        cal = library.calibration
        label = (f"introspector: the real one, library {args.library or 'trained here'} "
                 f"({cal.scheme} threshold {cal.threshold:.3g}"
                 f"{' (the largest of its skill groups)' if cal.groups else ''}, {cal.consecutive} frames in a row)")
    else:
        make = StandInIntrospector
        label = ("introspector: STAND-IN of realistic cost (numba forward step, 4 skills x L = 20, "
                 "VAR(2), 18 features, 1 kept sample, every tick) - the real one is not used")
    telemetry, client = _start_telemetry(args) if args.live is not None or args.mcap else (None, None)
    modes = ["plain"] + (["telemetry"] if telemetry is not None else [])
    warm = IntrospectionPlugin(make())
    run_sim_trial(None, 999, args.rate, plugins=[warm], max_duration_s=0.5)  # compile and load
    runs = {m: ([], [], []) for m in modes}
    failed = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.trials):
            for mode in modes:
                plugin = IntrospectionPlugin(make())
                out = Path(tmp) / f"t{i}-{mode}"
                plugins, probe = with_telemetry(telemetry if mode == "telemetry" else None, [plugin],
                                                plugin, out, args.mcap)
                t0 = time.perf_counter()
                res, _ = run_sim_trial(None, i, args.rate, out=out, plugins=plugins)
                wall = time.perf_counter() - t0
                for acc, a in zip(runs[mode], (res.tick_us, res.work_us, res.tick_us - res.work_us)):
                    acc.append(a)
                print(f"trial {i} {mode}: {res.outcome}, {res.anomalies} anomalies, {res.ticks} ticks, "
                      f"{wall:.2f} s wall ({res.duration_s:.2f} s simulated)"
                      + (f", telemetry {probe.info}" if probe else ""))
                if res.outcome != "success" or res.anomalies:
                    failed.append(i)
    if client is not None:
        print(f"live server: {telemetry.live_status()}")
    if telemetry is not None:
        telemetry.close()
    print(label)
    print(f"{args.trials - len(set(failed))} of {args.trials} nominal trials succeeded with no anomaly raised")
    if failed:
        print(f"NO TIMINGS: trial(s) {sorted(set(failed))} failed or raised an anomaly, so the loop timed is "
              "not the nominal one; train a library at this rate (--train N)")
        sys.exit(1)
    print(f"load average at the end (1, 5, 15 min): {os.getloadavg()} on {os.cpu_count()} cpus")
    print(f"rate {args.rate:g} Hz, {args.trials} nominal trials per mode, recording on")
    p99 = {}
    for mode in modes:
        tick, work, read = (np.concatenate(a) for a in runs[mode])
        what = mode if mode == "plain" else ("telemetry:" + (" live (a client subscribed)" if args.live is not None else "")
                                             + (" mcap" if args.mcap else ""))
        _percentiles(what, tick, work, read, args.rate)
        per_trial = [np.percentile(a, 99) for a in runs[mode][0]]
        print(f"  p99 per trial: {' '.join(f'{v:.0f}' for v in per_trial)} us, median {np.median(per_trial):.1f} us")
        p99[mode] = np.median(per_trial)
    if client is not None:
        received, _ = client.communicate(timeout=120)
        print(f"live client received: {received.strip()}")
    if telemetry is not None:
        print(f"tick p99 (median over trials) with telemetry / without: {p99['telemetry'] / p99['plain']:.3f}")


def train_library(args):
    """A library of the demo's configuration on N nominal trials recorded at the benchmark's rate
    (seeds apart from the timed trials')."""
    from introspection import SkillLibrary, TrainingSettings
    from introspection.datasets import load_trials

    folder = Path(tempfile.mkdtemp(prefix="tick-train-"))
    print(f"recording {args.train} nominal trials at {args.rate:g} Hz and training ...", flush=True)
    for i in range(args.train):
        res, _ = run_sim_trial(None, 5000 + i, args.rate, out=folder / f"{i:04d}", detect=False)
        if res.outcome != "success":
            raise SystemExit(f"training trial {i} failed: {res.reason}")
    settings = TrainingSettings(sweeps=args.sweeps, folds=4, relative_pose=True)
    return SkillLibrary.train(load_trials(folder), "shdp-var2-wrench-pose", settings,
                              skills=list(SKILLS), n_jobs=2, progress=False)


if __name__ == "__main__":
    main()
