"""The StickyHDPHMM API: scoring exactness, determinism, persistence and bad input."""
import itertools
import json

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from introspection import StickyHDPHMM
from introspection.hmm.emissions import design, whitening_to_parameters
from introspection.hmm.synthetic import switching_var


@pytest.fixture(scope="module")
def small_fit():
    data = switching_var(seed=5, d=3, order=2, n_modes=2, n_sequences=3, length=120)
    model = StickyHDPHMM("ar", order=2, truncation=4, seed=7, thin=5, progress=False)
    return model.fit(data.sequences, sweeps=40), data


def brute_force_log_likelihood(model, y, s):
    """log p(y) under kept sample s by summing over every state path."""
    samples = model.samples_
    X = design(y, model.order)
    m = X.shape[1] - y.shape[1]
    L = samples.W.shape[1]
    params = [whitening_to_parameters(samples.W[s, k], m) for k in range(L)]
    frame = np.array([[multivariate_normal.logpdf(x[m:], params[k][0] @ x[:m], params[k][1])
                       for k in range(L)] for x in X])
    pi0, Pi = np.exp(samples.log_pi0[s]), np.exp(samples.log_Pi[s])
    terms = []
    for path in itertools.product(range(L), repeat=len(X)):
        lp = np.log(pi0[path[0]]) + frame[0, path[0]]
        for t in range(1, len(X)):
            lp += np.log(Pi[path[t - 1], path[t]]) + frame[t, path[t]]
        terms.append(lp)
    return logsumexp(terms)


def test_cumulative_log_likelihood_is_exact_posterior_predictive(small_fit):
    model, data = small_fit
    y = data.sequences[0][:6]
    per_sample = model.sample_cumulative_log_likelihoods(y)
    for s in range(len(model.samples_)):
        for t in (1, 4):  # prefixes of 1 and 4 modelled frames
            assert per_sample[s, t - 1] == pytest.approx(brute_force_log_likelihood(model, y[:t + 2], s), abs=1e-8)
    cum = model.cumulative_log_likelihood(y)
    assert cum.shape == (6,) and np.all(cum[:2] == 0)
    np.testing.assert_allclose(cum[2:], logsumexp(per_sample, axis=0) - np.log(len(per_sample)))
    # every prefix of the curve is the score of that prefix alone
    for t in (3, 5):
        assert model.log_likelihood(y[:t + 1]) == pytest.approx(cum[t], abs=1e-9)


def test_same_seed_same_result_and_different_seed_differs():
    data = switching_var(seed=6, d=3, order=1, n_modes=2, n_sequences=2, length=80)
    fits = [StickyHDPHMM("ar", order=1, truncation=5, seed=s, progress=False).fit(data.sequences, sweeps=20)
            for s in (3, 3, 4)]
    np.testing.assert_array_equal(fits[0].samples_.W, fits[1].samples_.W)
    np.testing.assert_array_equal(fits[0].trace_["loglik"], fits[1].trace_["loglik"])
    assert not np.array_equal(fits[0].samples_.W, fits[2].samples_.W)


def test_save_then_load_gives_identical_scores(small_fit, tmp_path):
    model, data = small_fit
    path = tmp_path / "model.npz"
    model.save(path)
    loaded = StickyHDPHMM.load(path)
    for y in data.sequences:
        np.testing.assert_array_equal(model.cumulative_log_likelihood(y), loaded.cumulative_log_likelihood(y))
    for a, b in zip(model.state_sequences_, loaded.state_sequences_):
        np.testing.assert_array_equal(a, b)
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]  # no temporary left behind


@pytest.mark.parametrize("emission, prior", [
    ("ar", dict(K=np.diag([2.0, 3.0, 4.0, 5.0]), M=np.full((2, 4), 0.1), nu0=7.5, S0=np.diag([0.3, 0.2]))),
    ("ar", dict(K=0.5)),
    ("gaussian", dict(mu0=np.array([1.0, -1.0]), S0=np.eye(2) * 0.4, kappa0=0.2)),
])
def test_a_loaded_model_refits_with_the_prior_it_was_given(emission, prior, tmp_path):
    data = switching_var(seed=2, d=2, order=2, n_modes=2, n_sequences=2, length=60)
    model = StickyHDPHMM(emission, order=2, truncation=3, seed=1, progress=False, **prior)
    model.fit(data.sequences, sweeps=4).save(tmp_path / "m.npz")
    loaded = StickyHDPHMM.load(tmp_path / "m.npz")
    other = [2.0 * y + 1.0 for y in data.sequences]  # a refit on other data rebuilds the prior
    a, b = model.fit(other, sweeps=4).prior_, loaded.fit(other, sweeps=4).prior_
    for name in ("M", "K", "S0"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.nu0 == b.nu0
    np.testing.assert_array_equal(model.samples_.W, loaded.samples_.W)


def test_load_rejects_other_formats_and_wrong_shapes(small_fit, tmp_path):
    model, _ = small_fit
    path = tmp_path / "model.npz"
    model.save(path)
    with np.load(path) as npz:
        arrays = dict(npz)
    header = json.loads(str(arrays["header"]))
    header["format"] = "sticky-hdp-hmm/99"
    np.savez(tmp_path / "future.npz", **{**arrays, "header": np.array(json.dumps(header))})
    with pytest.raises(ValueError, match="sticky-hdp-hmm/99"):
        StickyHDPHMM.load(tmp_path / "future.npz")
    np.savez(tmp_path / "shapes.npz", **{**arrays, "sample_lognorm": arrays["sample_lognorm"][:, :2]})
    with pytest.raises(ValueError, match="lognorm"):
        StickyHDPHMM.load(tmp_path / "shapes.npz")
    (tmp_path / "garbage.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="garbage.npz"):
        StickyHDPHMM.load(tmp_path / "garbage.npz")
    (tmp_path / "truncated.npz").write_bytes(path.read_bytes()[:1000])   # a zip cut short
    with pytest.raises(ValueError, match="truncated.npz: not a readable model file"):
        StickyHDPHMM.load(tmp_path / "truncated.npz")


@pytest.mark.parametrize("sequences, message", [
    ([], "no sequences"),
    ([np.zeros((10, 2)), np.zeros((10, 3))], "sequence 1: has 3 columns, expected 2"),
    ([np.zeros((10, 2)), np.zeros((2, 2))], "sequence 1: 2 frames, needs at least order \\+ 1 = 3"),
    ([np.r_[np.zeros((5, 2)), [[np.nan, 0.0]], np.zeros((4, 2))]], "sequence 0: 1 non-finite values \\(first at frame 5, column 0\\)"),
    ([np.full((10, 2), np.inf)], "sequence 0: 20 non-finite"),
    (np.zeros((10, 2)), "list of arrays"),
])
def test_bad_input_names_the_sequence_and_the_fault(sequences, message):
    with pytest.raises(ValueError, match=message):
        StickyHDPHMM("ar", order=2, truncation=3, progress=False).fit(sequences, sweeps=2)


@pytest.mark.parametrize("kwargs, message", [
    (dict(emission="hsmm"), "emission"), (dict(order=0), "order"), (dict(truncation=0), "truncation"),
    (dict(gamma=-1.0), "gamma"), (dict(rho=1.0), "rho"), (dict(rho_prior=(0, 1)), "rho_prior"),
])
def test_bad_settings_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        StickyHDPHMM(**kwargs)


def test_degenerate_data_fits_without_nan():
    rng = np.random.default_rng(0)
    y = rng.standard_normal((60, 3))
    y[:, 2] = 1.5  # a constant channel
    short = rng.standard_normal((3, 3))  # order + 1 frames: one modelled frame
    short[:, 2] = 1.5
    model = StickyHDPHMM("ar", order=2, truncation=6, seed=0, progress=False).fit([y, short], sweeps=30)
    assert np.all(np.isfinite(model.samples_.W)) and np.all(np.isfinite(model.trace_["loglik"]))
    assert np.all(np.isfinite(model.cumulative_log_likelihood(y)))
    g = StickyHDPHMM("gaussian", truncation=6, seed=0, progress=False).fit([y, short[:1]], sweeps=30)
    assert np.isfinite(g.log_likelihood(y))


def test_fixed_concentrations_stay_fixed_and_sampled_ones_move():
    data = switching_var(seed=8, d=2, order=1, n_modes=2, n_sequences=2, length=100)
    fixed = StickyHDPHMM("ar", order=1, truncation=5, gamma=2.0, alpha_plus_kappa=7.0, rho=0.5,
                         progress=False).fit(data.sequences, sweeps=15)
    assert np.all(fixed.trace_["gamma"] == 2.0) and np.all(fixed.trace_["alpha_plus_kappa"] == 7.0)
    assert np.all(fixed.trace_["rho"] == 0.5)
    free = StickyHDPHMM("ar", order=1, truncation=5, progress=False).fit(data.sequences, sweeps=15)
    assert np.ptp(free.trace_["gamma"]) > 0 and np.ptp(free.trace_["rho"]) > 0


def test_scoring_before_fit_and_with_wrong_width_fails_clearly(small_fit):
    with pytest.raises(RuntimeError, match="not fitted"):
        StickyHDPHMM().log_likelihood(np.zeros((5, 2)))
    model, _ = small_fit
    with pytest.raises(ValueError, match="has 2 columns, expected 3"):
        model.log_likelihood(np.zeros((5, 2)))
