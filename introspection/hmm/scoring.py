"""Posterior predictive scoring with a set of HMM parameter samples (docs/algorithm.md section 4).

Shared by `StickyHDPHMM` and the skill library: any set of samples of (whitening matrices,
normalisers, initial and transition log-probabilities) over one regression design scores the same
way, whether it comes from the Gibbs sampler or from a parametric HMM fitted by EM.
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from introspection.hmm.emissions import design
from introspection.hmm.kernels import forward_cumulative, state_loglik


def sample_cumulative(W, lognorm, log_pi0, log_Pi, order, y, log_keep: float = 0.0,
                      log_out=-np.inf) -> np.ndarray:
    """Prefix log-likelihoods of y under every sample: (S, T - order).

    W: (S, L, d, p), lognorm: (S, L), log_pi0: (S, L), log_Pi: (S, L, L); y: (T, d), T > order.
    log_keep, log_out: an outlier density mixed into every state's emission (none by default;
    `kernels.contaminated`), log_out one value or one per design row (T - order,).
    """
    X = design(y, order)
    log_out = np.ascontiguousarray(np.broadcast_to(np.asarray(log_out, dtype=np.float64), X.shape[:1]))
    S, L, d, p = W.shape
    P = X @ W.reshape(S * L * d, p).T
    out = np.empty((S, X.shape[0]))
    for s in range(S):
        ll = state_loglik(P[:, s * L * d:(s + 1) * L * d], lognorm[s], d)
        out[s] = forward_cumulative(ll, log_pi0[s], log_Pi[s], log_keep, log_out)
    return out


def mixture_cumulative(per_sample: np.ndarray, order: int) -> np.ndarray:
    """Average the samples' likelihoods (not their parameters: labels differ between samples);
    the first `order` frames, conditioned on, score 0."""
    mix = logsumexp(per_sample, axis=0) - np.log(per_sample.shape[0])
    return np.concatenate([np.zeros(order), mix])
