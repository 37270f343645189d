"""The concentration updates against grid evaluations of their exact posteriors.

Each update is run as a Markov chain; the empirical distribution of the chain must match the
exact conditional posterior, evaluated on a fine grid from an independent formula.
"""
import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.special import gammaln

from introspection.hmm import concentrations as conc

N_DRAWS = 20000


def grid_cdf(log_density, grid):
    logp = log_density(grid)
    p = np.exp(logp - logp.max())
    cdf = np.cumsum((p[1:] + p[:-1]) / 2 * np.diff(grid))
    return np.concatenate([[0.0], cdf / cdf[-1]])


def assert_matches(draws, grid, cdf, tol=0.02):
    """Sup distance between the empirical and the exact CDF, and the means."""
    emp = np.searchsorted(np.sort(draws), grid, side="right") / len(draws)
    assert np.max(np.abs(emp - cdf)) < tol
    pdf_mean = trapezoid(grid * np.gradient(cdf, grid), grid)
    assert abs(np.mean(draws) - pdf_mean) < 0.05 * pdf_mean


@pytest.mark.parametrize("prior", [(1.0, 0.01), (2.0, 1.0)])
def test_gamma_update_matches_exact_weak_limit_posterior(prior):
    L = 20
    dish = np.array([50, 30, 10, 5] + [0] * (L - 4), dtype=np.int64)
    a, b = prior
    M = dish.sum()

    def log_post(g):
        return ((a - 1) * np.log(g) - b * g + gammaln(g) - gammaln(g + M)
                + sum(gammaln(g / L + mk) - gammaln(g / L) for mk in dish))

    grid = np.linspace(1e-4, 30, 30001)
    cdf = grid_cdf(log_post, grid)
    conc.seed(1)
    g, draws = 1.0, np.empty(N_DRAWS)
    for i in range(N_DRAWS):
        g = conc.resample_gamma(g, dish, L, a, b, 1)
        draws[i] = g
    assert_matches(draws[500:], grid, cdf)


def test_gamma_update_wrong_per_dish_concentration_would_fail():
    """The check above has power: tables drawn with gamma instead of gamma / L run away."""
    L = 20
    dish = np.array([50, 30, 10, 5] + [0] * (L - 4), dtype=np.int64)
    conc.seed(2)
    g, draws = 1.0, []
    for _ in range(3000):
        g = conc.resample_gamma(g, dish, 1, 1.0, 0.01, 1)  # L = 1 means gamma / L = gamma
        draws.append(g)
    assert np.mean(draws[500:]) > 2 * 3.0  # the exact posterior mean here is about 2.3


def exact_s_log_post(s, counts, counts0, beta, rho, a, b):
    """log p(s | transition counts), tables summed out analytically."""
    s = np.asarray(s)[:, None]
    out = (a - 1) * np.log(s[:, 0]) - b * s[:, 0]
    L = len(beta)
    for j in range(L):
        nj = counts[j].sum()
        if nj == 0:
            continue
        c = (1 - rho) * beta + rho * (np.arange(L) == j)
        out += gammaln(s[:, 0]) - gammaln(s[:, 0] + nj)
        out += np.sum(gammaln(s * c + counts[j]) - gammaln(s * c), axis=1)
    alpha = (1 - rho) * s
    out += gammaln(alpha[:, 0]) - gammaln(alpha[:, 0] + counts0.sum())
    out += np.sum(gammaln(alpha * beta + counts0) - gammaln(alpha * beta), axis=1)
    return out


def small_counts():
    counts = np.array([[30, 2, 0], [1, 12, 3], [0, 2, 20]], dtype=np.int64)
    counts0 = np.array([2, 0, 1], dtype=np.int64)
    beta = np.array([0.5, 0.3, 0.2])
    return counts, counts0, beta


def test_alpha_plus_kappa_update_with_tables_matches_exact_posterior():
    counts, counts0, beta = small_counts()
    # a prior with a lighter tail than the paper's Gamma(1, 0.01) keeps the chain's autocorrelation,
    # and so the Monte Carlo error of this check, small; exactness holds for any prior
    rho, (a, b) = 0.7, (2.0, 0.1)
    grid = np.linspace(1e-3, 400, 80001)
    cdf = grid_cdf(lambda s: exact_s_log_post(s, counts, counts0, beta, rho, a, b), grid)
    conc.seed(3)
    s, draws = 5.0, np.empty(N_DRAWS)
    for i in range(N_DRAWS):
        alpha, kappa = (1 - rho) * s, rho * s
        tables = conc.table_counts(counts, beta, alpha, kappa)
        tables0 = np.array([conc.crt_count(n, alpha * bk) for n, bk in zip(counts0, beta)])
        s = conc.resample_alpha_plus_kappa(s, rho, counts.sum(axis=1).astype(float), tables.sum(),
                                           counts0.sum(), tables0.sum(), a, b, 1)
        draws[i] = s
    assert_matches(draws[500:], grid, cdf)


def exact_rho_log_post(rho, tables, tables0, counts0, beta, s, c, d):
    """log p(rho | tables, beta, s), override variables summed out analytically."""
    rho = np.asarray(rho)
    out = (c - 1) * np.log(rho) + (d - 1) * np.log1p(-rho)
    L = len(beta)
    for j in range(L):
        for k in range(L):
            if j == k:
                out += tables[j, k] * np.log(rho + (1 - rho) * beta[k])
            else:
                out += tables[j, k] * np.log1p(-rho)
    out += tables0.sum() * np.log1p(-rho)
    alpha = (1 - rho) * s
    n0 = counts0.sum()
    out += gammaln(alpha) - gammaln(alpha + n0)
    return out


def test_rho_update_with_override_variables_matches_exact_posterior():
    tables = np.array([[6, 1, 0], [1, 4, 2], [0, 1, 5]], dtype=np.int64)
    tables0 = np.array([1, 0, 1], dtype=np.int64)
    counts0 = np.array([2, 0, 1], dtype=np.int64)
    beta = np.array([0.5, 0.3, 0.2])
    s, (c, d) = 4.0, (10.0, 1.0)
    grid = np.linspace(1e-5, 1 - 1e-5, 40001)
    cdf = grid_cdf(lambda r: exact_rho_log_post(r, tables, tables0, counts0, beta, s, c, d), grid)
    conc.seed(4)
    rho, draws = 0.5, np.empty(N_DRAWS)
    for i in range(N_DRAWS):
        w = conc.override_counts(np.diag(tables).copy(), beta, rho)
        rho = conc.resample_rho(rho, s, w.sum(), tables.sum(), counts0.sum(), tables0.sum(), c, d, 1)
        draws[i] = rho
    assert_matches(draws[500:], grid, cdf)


def test_log_dirichlet_is_accurate_for_tiny_concentrations():
    conc.seed(5)
    alpha = np.array([1e-3, 1e-3, 2.0, 5.0])
    logs = np.array([conc.log_dirichlet(alpha) for _ in range(20000)])
    draws = np.exp(logs)
    assert np.all(np.isfinite(logs)) and np.allclose(draws.sum(axis=1), 1.0)
    # the means of the probabilities span 1.4e-4 to 0.71: compare each on its own scale, in logs,
    # where E[log X_i] = psi(a_i) - psi(sum a) and Var[log X_i] = psi'(a_i) - psi'(sum a); the
    # tolerance is 4 standard errors of each component's mean
    from scipy.special import digamma, polygamma
    expected = digamma(alpha) - digamma(alpha.sum())
    stderr = np.sqrt((polygamma(1, alpha) - polygamma(1, alpha.sum())) / len(draws))
    assert np.all(np.abs(logs.mean(axis=0) - expected) < 4 * stderr), (logs.mean(axis=0), expected)
    np.testing.assert_allclose(draws.mean(axis=0)[2:], alpha[2:] / alpha.sum(), rtol=0.01)
    logs = np.array([conc.log_dirichlet(np.full(20, 1e-4)) for _ in range(100)])
    assert np.all(np.isfinite(logs))


def test_gamma_update_survives_a_tiny_gamma():
    """Beta(gamma, M) underflows to 0 for a tiny gamma; the update works with its logarithm."""
    conc.seed(6)
    dish = np.array([3000] + [0] * 7, dtype=np.int64)
    draws = [conc.resample_gamma(1e-6, dish, 8, 1.0, 0.01, 1) for _ in range(200)]
    assert np.all(np.isfinite(draws)) and np.all(np.array(draws) > 0)
    logs = np.array([conc.log_beta_draw(1e-4, 50.0) for _ in range(20000)])
    assert np.all(np.isfinite(logs))
    conc.seed(7)
    # its distribution is that of log Beta(a, b): check the mean E[log X] = psi(a) - psi(a + b)
    from scipy.special import digamma
    logs = np.array([conc.log_beta_draw(2.0, 5.0) for _ in range(40000)])
    assert abs(logs.mean() - (digamma(2.0) - digamma(7.0))) < 0.01
