"""Geweke's joint distribution test of the whole blocked Gibbs sampler on a tiny model.

Marginal-conditional: independent draws of (parameters, states, data) from the prior.
Successive-conditional: alternate one Gibbs sweep (parameters and states | data) with a fresh draw
of the data given the states and parameters. Both chains target the same joint distribution, so
every statistic must have the same mean in both, up to Monte Carlo error.
"""
import numpy as np
import pytest
from scipy.stats import invwishart

from introspection import StickyHDPHMM
from introspection.hmm import model as model_module
from introspection.hmm.emissions import design, whitening_to_parameters

L, D, LENGTHS = 3, 2, (12, 10, 8)
N_MARGINAL, N_SUCCESSIVE, BATCH = 40000, 12000, 400


def tiny_model(emission):
    common = dict(truncation=L, seed=0, gamma_prior=(3.0, 1.0), alpha_kappa_prior=(4.0, 1.0),
                  rho_prior=(2.0, 2.0), nu0=D + 3.0, S0=0.5 * np.eye(D), progress=False)
    if emission == "ar":
        return StickyHDPHMM("ar", order=1, K=10.0, **common)
    return StickyHDPHMM("gaussian", kappa0=0.5, mu0=np.zeros(D), **common)


def dirichlet_rows(rng, conc):
    """Dirichlet draws along the last axis (concentrations may be tiny)."""
    g = rng.standard_gamma(conc + 1.0) * rng.random(conc.shape) ** (1.0 / conc)
    return g / g.sum(axis=-1, keepdims=True)


def draw_parameters(prior, rng, n):
    """n independent draws of every parameter from the prior, vectorised over draws."""
    gamma = rng.gamma(3.0, 1.0, n)
    s = rng.gamma(4.0, 1.0, n)
    rho = rng.beta(2.0, 2.0, n)
    beta = dirichlet_rows(rng, np.repeat(gamma[:, None] / L, L, axis=1))
    alpha, kappa = (1 - rho) * s, rho * s
    Pi = dirichlet_rows(rng, alpha[:, None, None] * beta[:, None, :] + kappa[:, None, None] * np.eye(L))
    pi0 = dirichlet_rows(rng, alpha[:, None] * beta)
    Sigma = invwishart.rvs(df=prior.nu0, scale=prior.S0, size=n * L, random_state=rng).reshape(n, L, D, D)
    Kinv_chol = np.linalg.cholesky(np.linalg.inv(prior.K))
    noise = np.linalg.cholesky(Sigma) @ rng.standard_normal((n, L) + prior.M.shape) @ Kinv_chol.T
    return dict(gamma=gamma, s=s, rho=rho, log_beta=np.log(beta), Pi=Pi, pi0=pi0,
                A=prior.M + noise, Sigma=Sigma)


def draw_states(Pi, pi0, rng):
    """Markov chains for every draw: a list over sequences of (n, length) state arrays."""
    n = len(pi0)
    rows = np.arange(n)
    cum0, cum = np.cumsum(pi0, axis=-1), np.cumsum(Pi, axis=-1)
    out = []
    for length in LENGTHS:
        z = np.empty((n, length), dtype=np.int64)
        z[:, 0] = np.minimum((rng.random((n, 1)) > cum0).sum(axis=1), L - 1)
        for t in range(1, length):
            z[:, t] = np.minimum((rng.random((n, 1)) > cum[rows, z[:, t - 1]]).sum(axis=1), L - 1)
        out.append(z)
    return out


def draw_data(lag, A, Sigma, zs, rng):
    """Sequences for every draw given the states of the modelled frames; AR sequences start
    from one fixed frame. A: (n, L, D, m), Sigma: (n, L, D, D), zs: list of (n, length)."""
    n = A.shape[0]
    rows = np.arange(n)
    chol = np.linalg.cholesky(Sigma)
    seqs = []
    for z in zs:
        y = np.zeros((n, z.shape[1] + lag, D))
        y[:, :lag] = 0.3
        for i in range(z.shape[1]):
            t = i + lag
            psi = y[:, t - lag:t][:, ::-1].reshape(n, -1) if lag else np.ones((n, 1))
            k = z[:, i]
            y[:, t] = (np.einsum("nij,nj->ni", A[rows, k], psi)
                       + np.einsum("nij,nj->ni", chol[rows, k], rng.standard_normal((n, D))))
        seqs.append(y)
    return seqs


def statistics(params, zs, seqs, lag):
    """Label-invariant statistics of each draw: (n, 9)."""
    z = np.concatenate(zs, axis=1)
    rows = np.arange(len(z))[:, None]
    logdet = np.linalg.slogdet(params["Sigma"])[1]
    y = np.concatenate([s[:, lag:] for s in seqs], axis=1)
    return np.column_stack([
        params["gamma"], params["s"], params["rho"],
        [len(np.unique(zz)) for zz in z],
        sum(np.count_nonzero(np.diff(zz, axis=1), axis=1) for zz in zs),
        logdet[rows, z].mean(axis=1),
        params["A"][rows, z][..., 0, 0].mean(axis=1),
        (y[..., 0] ** 2).mean(axis=1), (y[..., 0] * y[..., 1]).mean(axis=1),
    ])


NAMES = ["gamma", "alpha+kappa", "rho", "distinct states", "switches", "mean log det Sigma_z",
         "mean A_z[0,0]", "mean y0^2", "mean y0 y1"]


def state_from(model, prior, params, zs, seqs, rng):
    """A sampler state holding the first of a batch of prior draws."""
    X = np.ascontiguousarray(np.vstack([design(y[0], model.lag) for y in seqs]))
    offsets = np.concatenate([[0], np.cumsum(LENGTHS)]).astype(np.int64)
    st = model_module._GibbsState(model, prior, X, offsets)
    st.gamma, st.s, st.rho = (float(params[k][0]) for k in ("gamma", "s", "rho"))
    st.log_beta, st.Pi, st.pi0 = params["log_beta"][0], params["Pi"][0], params["pi0"][0]
    st.z = np.concatenate([z[0] for z in zs])
    st._draw_emissions(rng)
    return st


def set_data(st, model, seqs):
    st.X = np.ascontiguousarray(np.vstack([design(y[0], model.lag) for y in seqs]))
    st.X_lik = st.X.astype(st.dtype)


def params_of(st):
    """The sampler state's parameters as a batch of one draw."""
    A, Sig = zip(*(whitening_to_parameters(w, st.m) for w in st.W))
    return dict(gamma=np.array([st.gamma]), s=np.array([st.s]), rho=np.array([st.rho]),
                A=np.array(A)[None], Sigma=np.array(Sig)[None])


@pytest.mark.parametrize("emission", ["ar", "gaussian"])
def test_geweke_successive_conditional_matches_marginal_conditional(emission):
    model = tiny_model(emission)
    rng = np.random.default_rng(123)
    prior = model._prior([np.zeros((n + model.lag, D)) for n in LENGTHS])

    p = draw_parameters(prior, rng, N_MARGINAL)
    zs = draw_states(p["Pi"], p["pi0"], rng)
    marginal = statistics(p, zs, draw_data(model.lag, p["A"], p["Sigma"], zs, rng), model.lag)

    st = state_from(model, prior, p, zs, draw_data(model.lag, p["A"], p["Sigma"], zs, rng), rng)
    successive = np.empty((N_SUCCESSIVE, marginal.shape[1]))
    for i in range(N_SUCCESSIVE):
        st.sweep(rng)
        zs = [z[None] for z in np.split(st.z, np.cumsum(LENGTHS)[:-1])]
        p = params_of(st)
        seqs = draw_data(model.lag, p["A"], p["Sigma"], zs, rng)
        set_data(st, model, seqs)
        successive[i] = statistics(p, zs, seqs, model.lag)[0]

    se_marginal = marginal.std(axis=0) / np.sqrt(len(marginal))
    batches = successive[: len(successive) // BATCH * BATCH].reshape(-1, BATCH, successive.shape[1])
    se_successive = batches.mean(axis=1).std(axis=0, ddof=1) / np.sqrt(batches.shape[0])
    z = (successive.mean(axis=0) - marginal.mean(axis=0)) / np.hypot(se_marginal, se_successive)
    report = ", ".join(f"{n}: {v:+.2f}" for n, v in zip(NAMES, z))
    assert np.all(np.abs(z) < 4.0), report
