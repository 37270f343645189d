"""Numba kernels of the blocked Gibbs sweep and of scoring (docs/algorithm.md sections 2 to 4).

Random numbers are drawn by the caller from its `numpy.random.Generator` and passed in, so a seed
fixes every result regardless of numba's own generator.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

LOG_2PI = math.log(2.0 * math.pi)


@njit(cache=True)
def state_loglik(P, lognorm, d):
    """Frame log-likelihoods under every state from the whitened residual product.

    P: (n, L*d) = X @ W^T, the whitened residuals of every frame under every state;
    lognorm: (L,) = -log|det chol Sigma_k| - d/2 log 2 pi. Returns (n, L).
    """
    n = P.shape[0]
    L = lognorm.shape[0]
    out = np.empty((n, L))
    for t in range(n):
        for k in range(L):
            acc = 0.0
            base = k * d
            for i in range(d):
                v = P[t, base + i]
                acc += v * v
            out[t, k] = lognorm[k] - 0.5 * acc
    return out


@njit(cache=True)
def ffbs(ll, offsets, pi0, Pi, u):
    """Forward filtering, backward sampling of the states of every sequence.

    ll: (N, L) frame log-likelihoods of all sequences stacked; offsets: (S+1,) sequence bounds;
    pi0: (L,) initial distribution; Pi: (L, L) transition matrix (rows sum to 1); u: (N,) uniforms.
    Returns z (N,), transition counts n (L, L), initial counts n0 (L,) and the data
    log-likelihood log p(y | Pi, theta) summed over sequences.
    """
    N, L = ll.shape
    z = np.empty(N, dtype=np.int64)
    counts = np.zeros((L, L), dtype=np.int64)
    counts0 = np.zeros(L, dtype=np.int64)
    alpha = np.empty((N, L))
    lik = np.empty(L)
    total = 0.0
    for s in range(offsets.shape[0] - 1):
        a, b = offsets[s], offsets[s + 1]
        for t in range(a, b):
            mx = ll[t, 0]
            for k in range(1, L):
                if ll[t, k] > mx:
                    mx = ll[t, k]
            for k in range(L):
                lik[k] = math.exp(ll[t, k] - mx)
            norm = 0.0
            if t == a:
                for k in range(L):
                    v = pi0[k] * lik[k]
                    alpha[t, k] = v
                    norm += v
            else:
                for k in range(L):
                    alpha[t, k] = 0.0
                for j in range(L):
                    aj = alpha[t - 1, j]
                    if aj == 0.0:
                        continue
                    for k in range(L):
                        alpha[t, k] += aj * Pi[j, k]
                for k in range(L):
                    v = alpha[t, k] * lik[k]
                    alpha[t, k] = v
                    norm += v
            for k in range(L):
                alpha[t, k] /= norm
            total += math.log(norm) + mx
        # backward sampling
        w = np.empty(L)
        for t in range(b - 1, a - 1, -1):
            tot = 0.0
            if t == b - 1:
                for k in range(L):
                    w[k] = alpha[t, k]
                    tot += w[k]
            else:
                nxt = z[t + 1]
                for k in range(L):
                    w[k] = alpha[t, k] * Pi[k, nxt]
                    tot += w[k]
            target = u[t] * tot
            acc = 0.0
            pick = L - 1
            for k in range(L):
                acc += w[k]
                if acc > target:
                    pick = k
                    break
            z[t] = pick
            if t < b - 1:
                counts[pick, z[t + 1]] += 1
        counts0[z[a]] += 1
    return z, counts, counts0, total


@njit(cache=True)
def contaminated(ll, log_keep, log_out):
    """A state's log-likelihood under the emission (1 - eps) p(y | k) + eps p_out(y), with
    log_keep = log(1 - eps) and log_out = log(eps p_out(y)) (-inf: no contamination)."""
    a = ll + log_keep
    if log_out == -np.inf:
        return a
    if a >= log_out:
        return a + math.log1p(math.exp(log_out - a))
    return log_out + math.log1p(math.exp(a - log_out))


@njit(cache=True)
def forward_step(la, log_pi0, log_Pi, ll, n, first, nxt, log_keep, log_out):
    """One step of the forward recursion over the first n states, in log space and in place: la
    (the filtered log-probabilities of the previous frame) becomes this frame's, from the frame's
    state log-likelihoods ll (each contaminated by an outlier density, see `contaminated`);
    returns the step's log normaliser, log p(y_t | y_1..t-1). With `first`, the initial
    distribution log_pi0 starts the recursion. nxt: scratch of >= n."""
    if first:
        for k in range(n):
            nxt[k] = log_pi0[k] + contaminated(ll[k], log_keep, log_out)
    else:
        for k in range(n):
            m = -np.inf
            for j in range(n):
                v = la[j] + log_Pi[j, k]
                if v > m:
                    m = v
            if m > -np.inf:
                acc = 0.0
                for j in range(n):
                    acc += math.exp(la[j] + log_Pi[j, k] - m)
                nxt[k] = m + math.log(acc) + contaminated(ll[k], log_keep, log_out)
            else:
                nxt[k] = -np.inf
    c = lse(nxt[:n])
    for k in range(n):
        la[k] = nxt[k] - c
    return c


@njit(cache=True)
def forward_cumulative(ll, log_pi0, log_Pi, log_keep, log_out):
    """Prefix log-likelihoods log p(y_1..t) of one sequence, in log space: (T,).

    One forward pass; the running sum of the log normalisers gives every prefix. log_keep,
    log_out: the outlier contamination of `forward_step` (0 and -inf for none), log_out (T,) one
    value per frame (an outlier density that depends on the frame).
    """
    T, L = ll.shape
    out = np.empty(T)
    la = np.empty(L)
    nxt = np.empty(L)
    total = 0.0
    for t in range(T):
        total += forward_step(la, log_pi0, log_Pi, ll[t], L, t == 0, nxt, log_keep, log_out[t])
        out[t] = total
    return out


@njit(cache=True)
def lse(x):
    """log sum exp of a 1-D array (-inf for all -inf)."""
    m = -np.inf
    for v in x:
        if v > m:
            m = v
    if m == -np.inf:
        return m
    acc = 0.0
    for v in x:
        acc += math.exp(v - m)
    return m + math.log(acc)


@njit(cache=True)
def _solve_lower_identity(Lm):
    """Inverse of a lower-triangular matrix by forward substitution."""
    n = Lm.shape[0]
    inv = np.zeros((n, n))
    for c in range(n):
        for i in range(c, n):
            acc = 1.0 if i == c else 0.0
            for k in range(c, i):
                acc -= Lm[i, k] * inv[k, c]
            inv[i, c] = acc / Lm[i, i]
    return inv


@njit(cache=True)
def scatter_by_state(X, z, L):
    """Per-state scatter matrices sum_t x_t x_t^T of the rows of X, and frame counts: (L, p, p), (L,)."""
    n, p = X.shape
    counts = np.zeros(L, dtype=np.int64)
    for t in range(n):
        counts[z[t]] += 1
    starts = np.zeros(L + 1, dtype=np.int64)
    for k in range(L):
        starts[k + 1] = starts[k] + counts[k]
    fill = starts[:L].copy()
    Xs = np.empty((n, p))
    for t in range(n):
        k = z[t]
        Xs[fill[k]] = X[t]
        fill[k] += 1
    S = np.zeros((L, p, p))
    for k in range(L):
        if counts[k] > 0:
            block = Xs[starts[k]:starts[k + 1]]
            S[k] = np.dot(block.T, block)
    return S, counts


@njit(cache=True)
def mniw_draws(S, prior_block, m, chi2, tril_normal, Z):
    """Draw (A_k, Sigma_k) for every state from its MNIW posterior, as whitening matrices.

    S: (L, p, p) data scatter of x = [psi; y] (p = m + d); prior_block: (p, p) =
    [[K, K M^T], [M K, M K M^T + S0]]; chi2: (L, d) chi-square draws with nu0 + n_k - i degrees of
    freedom (nu0 the prior's, n_k the state's frames); tril_normal: (L, d, d) and Z: (L, d, m)
    standard normals.

    The Cholesky factor of the augmented block [[S_xx, S_xy], [S_yx, S_yy + S0]] holds chol(S_xx)
    top left and a factor E of S0 + S_y|x bottom right, so the posterior scale is positive definite
    by construction. With the Bartlett factor B of a standard Wishart, Sigma = F F^T where
    F^{-1} = B^T E^{-1}, and A = S_yx S_xx^{-1} + F Z chol(S_xx)^{-1}.
    Returns W (L, d, p) = F^{-1} [-A, I] and lognorm (L,) = log|det F^{-1}| - d/2 log 2 pi.
    """
    L, p, _ = S.shape
    d = p - m
    W = np.empty((L, d, p))
    lognorm = np.empty(L)
    for k in range(L):
        Bm = S[k] + prior_block
        Lc = np.linalg.cholesky(Bm)
        Cinv = _solve_lower_identity(np.ascontiguousarray(Lc[:m, :m]))
        D = np.ascontiguousarray(Lc[m:, :m])
        Einv = _solve_lower_identity(np.ascontiguousarray(Lc[m:, m:]))
        Bart = np.zeros((d, d))
        logdet = 0.0
        for i in range(d):
            Bart[i, i] = math.sqrt(chi2[k, i])
            logdet += math.log(Bart[i, i]) - math.log(Lc[m + i, m + i])
            for j in range(i):
                Bart[i, j] = tril_normal[k, i, j]
        Finv = np.dot(Bart.T.copy(), Einv)
        left = np.dot(Finv, D) + Z[k]
        W[k, :, :m] = -np.dot(left, Cinv)
        W[k, :, m:] = Finv
        lognorm[k] = logdet - 0.5 * d * LOG_2PI
    return W, lognorm
