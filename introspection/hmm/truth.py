"""How a fit compares with the truth of seeded synthetic data (`hmm.synthetic`): the segmentation
error of its states and the oracle's log-likelihood of held-out sequences."""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.special import logsumexp

from introspection.hmm.emissions import design
from introspection.hmm.synthetic import SwitchingData


def mismatched_frames(estimated, truth) -> np.ndarray:
    """Per frame of the stacked sequences, whether its estimated state, after the best one-to-one
    matching of states to true modes (the most frames matched), is not its true mode."""
    z, zt = np.concatenate(estimated), np.concatenate(truth)
    if len(z) != len(zt):
        raise ValueError(f"{len(z)} estimated states for {len(zt)} true ones")
    C = np.zeros((z.max() + 1, zt.max() + 1))
    np.add.at(C, (z, zt), 1)
    rows, cols = linear_sum_assignment(-C)
    mode_of = np.full(z.max() + 1, -1)
    mode_of[rows] = cols
    return mode_of[z] != zt


def segmentation_error(estimated, truth) -> float:
    """The share of frames off their true mode (`mismatched_frames`)."""
    return float(np.mean(mismatched_frames(estimated, truth)))


def oracle_log_likelihood(y, data: SwitchingData, order: int, mean_dwell: float) -> float:
    """log p(y) under the switching VAR(order) that generated `data` (uniform start, stay
    1 - 1 / mean_dwell, else a uniform switch), the first `order` frames conditioned on, as the
    model's."""
    if data.A is None:
        raise ValueError("oracle_log_likelihood needs switching VAR data")
    K, d = len(data.A), y.shape[1]
    X = design(y, order)
    psi, target = X[:, :-d], X[:, -d:]
    ll = np.empty((len(X), K))
    for k in range(K):
        chol = np.linalg.cholesky(data.Sigma[k])
        r = np.linalg.solve(chol, (target - psi @ data.A[k].T).T)
        ll[:, k] = -0.5 * (r ** 2).sum(axis=0) - np.log(np.diag(chol)).sum() - 0.5 * d * np.log(2 * np.pi)
    log_P = np.log(np.full((K, K), (1.0 / mean_dwell) / (K - 1)))
    np.fill_diagonal(log_P, np.log(1.0 - 1.0 / mean_dwell))
    log_alpha = ll[0] - np.log(K)
    for t in range(1, len(ll)):
        log_alpha = ll[t] + logsumexp(log_alpha[:, None] + log_P, axis=0)
    return float(logsumexp(log_alpha))
