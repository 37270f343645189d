"""Recovery of known switching dynamics from seeded synthetic data."""
import numpy as np
from scipy.optimize import linear_sum_assignment

from introspection import StickyHDPHMM
from introspection.hmm.emissions import design, whitening_to_parameters
from introspection.hmm.synthetic import switching_gaussian, switching_var


def matched_accuracy(estimated, truth):
    z, zt = np.concatenate(estimated), np.concatenate(truth)
    C = np.zeros((z.max() + 1, zt.max() + 1))
    np.add.at(C, (z, zt), 1)
    rows, cols = linear_sum_assignment(-C)
    return C[rows, cols].sum() / len(z), dict(zip(cols, rows))


def test_var2_recovers_four_modes_on_the_reference_problem():
    data = switching_var(seed=1, d=12, order=2, n_modes=4, n_sequences=10, length=400)
    model = StickyHDPHMM("ar", order=2, truncation=20, seed=0, progress=False).fit(data.sequences, sweeps=400)
    accuracy, mapping = matched_accuracy(model.state_sequences_, data.states)
    assert accuracy >= 0.97
    occupancy = np.bincount(np.concatenate(model.state_sequences_), minlength=20) / (10 * 400)
    assert np.count_nonzero(occupancy > 0.01) == 4   # extra states hold at most a few stray frames
    assert occupancy[occupancy < 0.01].sum() < 0.01
    # each mode's posterior mean dynamics are nearly as close to the truth as least squares on
    # the frames of that mode with the true labels (an oracle)
    X = np.vstack([design(y, 2) for y in data.sequences])
    truth = np.concatenate([z[2:] for z in data.states])
    for true_k, est_k in mapping.items():
        frames = X[truth == true_k]
        oracle = np.linalg.lstsq(frames[:, :24], frames[:, 24:], rcond=None)[0].T
        A = np.mean([whitening_to_parameters(W[est_k], 24)[0] for W in model.samples_.W], axis=0)
        norm = np.linalg.norm(data.A[true_k])
        assert np.linalg.norm(A - data.A[true_k]) / norm < 1.2 * np.linalg.norm(oracle - data.A[true_k]) / norm


def test_gaussian_recovers_well_separated_modes():
    data = switching_gaussian(seed=2, d=3, n_modes=3, n_sequences=6, length=400, separation=6.0)
    model = StickyHDPHMM("gaussian", truncation=10, seed=0, progress=False).fit(data.sequences, sweeps=150)
    accuracy, mapping = matched_accuracy(model.state_sequences_, data.states)
    assert accuracy >= 0.99
    y, truth = np.vstack(data.sequences), np.concatenate(data.states)
    for true_k, est_k in mapping.items():
        frames = y[truth == true_k]
        mu, Sigma = whitening_to_parameters(model.samples_.W[-1, est_k], 1)
        # within 4.5 posterior standard deviations of the moments of the truly labelled frames
        np.testing.assert_array_less(np.abs(mu[:, 0] - frames.mean(axis=0)),
                                     4.5 * np.sqrt(frames.var(axis=0) / len(frames)))
        np.testing.assert_array_less(np.abs(np.diag(Sigma) - frames.var(axis=0)),
                                     4.5 * frames.var(axis=0) * np.sqrt(2 / len(frames)))


def test_the_model_of_the_generating_regime_scores_highest():
    """Posterior predictive scores tell apart held-out sequences of the modes a model saw."""
    a = switching_var(seed=3, d=4, order=2, n_modes=2, n_sequences=4, length=300)
    b = switching_var(seed=4, d=4, order=2, n_modes=2, n_sequences=4, length=300)
    ma = StickyHDPHMM("ar", order=2, truncation=8, seed=0, progress=False).fit(a.sequences[:3], sweeps=80)
    mb = StickyHDPHMM("ar", order=2, truncation=8, seed=0, progress=False).fit(b.sequences[:3], sweeps=80)
    assert ma.log_likelihood(a.sequences[3]) > mb.log_likelihood(a.sequences[3])
    assert mb.log_likelihood(b.sequences[3]) > ma.log_likelihood(b.sequences[3])
