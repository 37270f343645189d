"""Speed of the blocked Gibbs sweep on the reference problem, on one thread.

Reference: switching VAR(2), d = 12, 4 modes, 10 sequences of 400 frames, L = 20. Prints the
median milliseconds per sweep, the median time of the fused likelihood product alone (the floor:
one (N x p) by (p x L d) matrix product, in single precision as the sweep runs it), their ratio,
the time of each part of the sweep (the frame likelihoods in one product and block by block, as
the sweep takes them), and the sweep time at 4x and 16x the frames, with the parts at 16x.

    python benchmarks/sampler.py [--sweeps 200]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from introspection import StickyHDPHMM
from introspection.hmm import model as model_module
from introspection.hmm.synthetic import switching_var


def median_sweep_ms(sequences, sweeps, seed=0):
    m = StickyHDPHMM(emission="ar", order=2, truncation=20, seed=seed, progress=False)
    rng = np.random.default_rng(seed)
    m.fit(sequences, sweeps=2)  # compile and build the prior
    prior = m.prior_
    X = np.ascontiguousarray(np.vstack([model_module.design(y, 2) for y in sequences]))
    lengths = [len(y) - 2 for y in sequences]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    state = model_module._GibbsState.initial(m, rng, prior, X, offsets)
    times = []
    for _ in range(sweeps):
        t0 = time.perf_counter()
        state.sweep(rng)
        times.append(time.perf_counter() - t0)
    floor = []
    for _ in range(sweeps):
        t0 = time.perf_counter()
        state.X_lik @ state.Wt
        floor.append(time.perf_counter() - t0)
    return 1e3 * np.median(times), 1e3 * np.median(floor), state, X


def parts_ms(state, X, repeats=100):
    rng = np.random.default_rng(1)
    from introspection.hmm.kernels import ffbs, state_loglik
    out = {}

    def timeit(name, fn):
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        out[name] = 1e3 * np.median(ts)

    P = state.X_lik @ state.Wt
    timeit("likelihood product (float32)", lambda: state.X_lik @ state.Wt)
    timeit("row sums of squares", lambda: state_loglik(P, state.lognorm, state.d))
    timeit("both, in one product", lambda: state_loglik(state.X_lik @ state.Wt, state.lognorm, state.d))
    timeit("both, block by block (the sweep)", state.frame_loglik)
    ll = state_loglik(P, state.lognorm, state.d)
    u = rng.random(X.shape[0])
    timeit("forward filter, backward sample", lambda: ffbs(ll, state.offsets, state.pi0, state.Pi, u))
    timeit("emission posterior draws", lambda: state._draw_emissions(rng))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweeps", type=int, default=200)
    args = parser.parse_args()
    with threadpool_limits(limits=1):
        data = switching_var(seed=0)
        ms, floor, state, X = median_sweep_ms(data.sequences, args.sweeps)
        print(f"reference problem: d=12, r=2, L=20, 10 x 400 frames, one thread, {args.sweeps} sweeps")
        print(f"  median sweep            {ms:7.2f} ms")
        print(f"  likelihood product      {floor:7.2f} ms  (floor)")
        print(f"  sweep / floor           {ms / floor:7.2f}")
        for name, value in parts_ms(state, X).items():
            print(f"    {name:34s} {value:7.3f} ms")
        for factor in (4, 16):
            big = switching_var(seed=0, n_sequences=10 * factor)
            ms_big, _, state_big, X_big = median_sweep_ms(big.sequences, max(20, args.sweeps // factor))
            print(f"  {factor:2d}x frames ({10 * factor} x 400)  {ms_big:8.2f} ms per sweep"
                  f"  ({ms_big / ms:5.2f}x the reference)")
            if factor == 16:
                for name, value in parts_ms(state_big, X_big, repeats=20).items():
                    print(f"    {name:34s} {value:8.3f} ms")


if __name__ == "__main__":
    main()
