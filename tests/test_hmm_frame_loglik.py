"""The sweep's frame log-likelihoods, taken block by block of frames, against the VAR density."""
import numpy as np
from scipy.stats import multivariate_normal

from introspection import StickyHDPHMM
from introspection.hmm import model as model_module
from introspection.hmm.emissions import design, whitening_to_parameters
from introspection.hmm.synthetic import switching_var


def test_blocked_frame_loglik_is_every_state_s_var_density():
    data = switching_var(seed=4, d=3, order=2, n_modes=2, n_sequences=3, length=500)
    m = StickyHDPHMM("ar", order=2, truncation=4, seed=0, progress=False, precision="double")
    m.fit(data.sequences, sweeps=2)
    X = np.ascontiguousarray(np.vstack([design(y, 2) for y in data.sequences]))
    offsets = np.array([0, 498, 996, 1494])
    assert len(X) % model_module._LIK_ROWS != 0           # a last, partial block
    state = model_module._GibbsState.initial(m, np.random.default_rng(1), m.prior_, X, offsets)
    ll = state.frame_loglik()
    assert ll.shape == (len(X), 4)
    for k in range(4):
        A, Sigma = whitening_to_parameters(state.W[k], 6)
        expected = [multivariate_normal(A @ x[:6], Sigma).logpdf(x[6:]) for x in X]
        np.testing.assert_allclose(ll[:, k], expected, rtol=1e-9, atol=1e-9)
