"""Per-tick cost of recording (TrialWriter.append) and of the live features (TickFeatures.push,
pose relative to the skill start, one model frame per tick), and the time to read trials back.
Prints medians and 99th percentiles in microseconds."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from introspection.datasets import TrialWriter, read_trial
from introspection.features import Standardizer
from introspection.skills.signals import TickFeatures


def _percentiles(samples_s):
    us = np.asarray(samples_s) * 1e6
    return np.median(us), np.percentile(us, 99)


def main(n: int = 60_000) -> None:
    rng = np.random.default_rng(0)
    w = rng.normal(size=(n, 6))
    p = rng.normal(size=(n, 6))
    clock = time.perf_counter
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "trial"
        times = np.empty(n)
        with TrialWriter(folder, rate_hz=1000, extra_columns=("cmd_fz",)) as writer:
            writer.start_skill("approach")
            for i in range(n):
                t0 = clock()
                writer.append(i / 1000, w[i], p[i], (0.5,))
                times[i] = clock() - t0
            writer.finish("success")
        med, p99 = _percentiles(times)
        print(f"TrialWriter.append (13 + 1 columns, numpy rows): median {med:.1f} us, p99 {p99:.1f} us")
        t0 = clock()
        tr = read_trial(folder)
        print(f"read_trial of {len(tr)} rows: {clock() - t0:.2f} s")

    live = TickFeatures(200.0, 1, True, Standardizer(np.zeros(18), np.ones(18)), relative_pose=True)
    rows = np.hstack([w, p])
    live.push(rows[0])  # compile (cached) before timing
    times = np.empty(n)
    for i in range(n):
        t0 = clock()
        live.push(rows[i])
        times[i] = clock() - t0
    med, p99 = _percentiles(times)
    print(f"TickFeatures.push (18 features): median {med:.1f} us, p99 {p99:.1f} us")


if __name__ == "__main__":
    main()
