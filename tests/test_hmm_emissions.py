"""MNIW and NIW posterior draws against their analytic moments."""
import numpy as np

from introspection.hmm.emissions import RegressionPrior, design, empirical_scale, whitening_to_parameters
from introspection.hmm.kernels import mniw_draws, scatter_by_state

N_DRAWS = 20000


def draw_many(X, prior, rng, n_draws=N_DRAWS):
    """n_draws posterior draws for one state with data X, as (A, Sigma) arrays."""
    S, counts = scatter_by_state(np.ascontiguousarray(X), np.zeros(len(X), dtype=np.int64), 1)
    d, m = prior.d, prior.m
    S = np.repeat(S, n_draws, axis=0)
    counts = np.repeat(counts, n_draws)
    chi2 = rng.chisquare(prior.nu0 + counts[:, None] - np.arange(d)[None, :])
    W, lognorm = mniw_draws(S, prior.block(), m, chi2,
                            rng.standard_normal((n_draws, d, d)), rng.standard_normal((n_draws, d, m)))
    A, Sig = zip(*(whitening_to_parameters(w, m) for w in W))
    A, Sig = np.array(A), np.array(Sig)
    # the stored normaliser is -1/2 log det Sigma - d/2 log 2 pi
    np.testing.assert_allclose(lognorm, -0.5 * np.linalg.slogdet(Sig)[1] - 0.5 * d * np.log(2 * np.pi),
                               rtol=1e-9, atol=1e-9)
    return A, Sig


def iw_moments(Psi, nu):
    d = len(Psi)
    mean = Psi / (nu - d - 1)
    var = ((nu - d + 1) * Psi ** 2 + (nu - d - 1) * np.outer(np.diag(Psi), np.diag(Psi))) / (
        (nu - d) * (nu - d - 1) ** 2 * (nu - d - 3))
    return mean, var


def test_mniw_posterior_draws_match_analytic_moments():
    rng = np.random.default_rng(0)
    d, r, n = 2, 2, 40
    y = np.cumsum(rng.standard_normal((n + r, d)), axis=0) * 0.3
    X = design(y, r)
    m = d * r
    M = rng.standard_normal((d, m)) * 0.2
    K = 10.0 * np.eye(m) + 0.5
    S0 = np.array([[0.8, 0.2], [0.2, 0.5]])
    prior = RegressionPrior(M=M, K=K, nu0=d + 6.0, S0=S0)
    A, Sig = draw_many(X, prior, rng)
    Psi_x, Y = X[:, :m].T, X[:, m:].T
    Sxx = Psi_x @ Psi_x.T + K
    Syx = Y @ Psi_x.T + M @ K
    Syy = Y @ Y.T + M @ K @ M.T
    A_hat = Syx @ np.linalg.inv(Sxx)
    Psi = S0 + Syy - Syx @ np.linalg.inv(Sxx) @ Syx.T
    nu = prior.nu0 + n
    mean, var = iw_moments(Psi, nu)
    se = np.sqrt(var / N_DRAWS)
    assert np.all(np.abs(Sig.mean(axis=0) - mean) < 4.5 * se)
    assert np.allclose(Sig.var(axis=0), var, rtol=0.1)
    # A | data: mean A_hat, cov(vec A) = Sxx^-1 (x) E[Sigma] (columns stacked)
    assert np.all(np.abs(A.mean(axis=0) - A_hat) < 4.5 * np.sqrt(np.outer(np.diag(mean), np.diag(np.linalg.inv(Sxx))) / N_DRAWS))
    vecA = A.transpose(0, 2, 1).reshape(N_DRAWS, -1)
    np.testing.assert_allclose(np.cov(vecA, rowvar=False), np.kron(np.linalg.inv(Sxx), mean), atol=0.006, rtol=0.08)


def test_niw_posterior_draws_match_textbook_normal_inverse_wishart():
    rng = np.random.default_rng(1)
    d, n = 3, 25
    y = rng.standard_normal((n, d)) * [1.0, 2.0, 0.5] + [1.0, -2.0, 3.0]
    mu0, kappa0, nu0 = np.array([0.5, 0.0, 1.0]), 2.0, d + 3.0
    S0 = np.diag([1.0, 2.0, 0.5])
    prior = RegressionPrior(M=mu0[:, None], K=np.array([[kappa0]]), nu0=nu0, S0=S0)
    A, Sig = draw_many(design(y, 0), prior, rng)
    ybar = y.mean(axis=0)
    kn = kappa0 + n
    mun = (kappa0 * mu0 + n * ybar) / kn
    Psi = S0 + (y - ybar).T @ (y - ybar) + kappa0 * n / kn * np.outer(ybar - mu0, ybar - mu0)
    mean, var = iw_moments(Psi, nu0 + n)
    assert np.all(np.abs(Sig.mean(axis=0) - mean) < 4.5 * np.sqrt(var / N_DRAWS))
    mu = A[:, :, 0]
    assert np.all(np.abs(mu.mean(axis=0) - mun) < 4.5 * np.sqrt(np.diag(mean) / kn / N_DRAWS))
    np.testing.assert_allclose(np.cov(mu, rowvar=False), mean / kn, atol=0.004, rtol=0.08)


def test_degenerate_states_draw_finite_parameters():
    """A constant channel, a state with one frame and a state with none: no crash, no NaN."""
    rng = np.random.default_rng(2)
    d, r, L = 3, 2, 3
    y = rng.standard_normal((30, d))
    y[:, 1] = 4.2  # constant channel
    X = design(y, r)
    z = np.zeros(len(X), dtype=np.int64)
    z[5] = 1       # one frame in state 1, none in state 2
    S, counts = scatter_by_state(X, z, L)
    S0 = 0.75 * empirical_scale([y], "data")
    assert np.all(np.linalg.eigvalsh(S0) > 0)
    prior = RegressionPrior(M=np.zeros((d, d * r)), K=10 * np.eye(d * r), nu0=d + 2.0, S0=S0)
    chi2 = rng.chisquare(prior.nu0 + counts[:, None] - np.arange(d)[None, :])
    W, lognorm = mniw_draws(S, prior.block(), d * r, chi2,
                            rng.standard_normal((L, d, d)), rng.standard_normal((L, d, d * r)))
    assert np.all(np.isfinite(W)) and np.all(np.isfinite(lognorm))
