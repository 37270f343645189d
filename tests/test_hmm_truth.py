"""The synthetic benchmarks' yardsticks: segmentation error after matching, the oracle likelihood."""
import itertools

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from introspection.hmm.synthetic import switching_var
from introspection.hmm.truth import mismatched_frames, oracle_log_likelihood, segmentation_error


def test_segmentation_error_matches_states_to_modes_one_to_one():
    truth = [np.array([0, 0, 1, 1, 2, 2])]
    assert segmentation_error([np.array([5, 5, 3, 3, 7, 7])], truth) == 0.0       # relabelled
    assert segmentation_error([np.array([5, 5, 3, 3, 7, 3])], truth) == pytest.approx(1 / 6)
    # a mode split into two states: the smaller part is off its mode
    np.testing.assert_array_equal(mismatched_frames([np.array([1, 1, 1, 4, 2, 2])], [np.array([0, 0, 0, 0, 1, 1])]),
                                  [False, False, False, True, False, False])
    with pytest.raises(ValueError, match="5 estimated states for 6"):
        segmentation_error([np.zeros(5, int)], truth)


def test_oracle_log_likelihood_sums_over_every_path():
    data = switching_var(seed=3, d=2, order=1, n_modes=2, n_sequences=1, length=6, mean_dwell=4)
    y, K = data.sequences[0], 2
    stay = 1 - 1 / 4
    total = []
    for path in itertools.product(range(K), repeat=len(y) - 1):
        lp = -np.log(K) + sum(np.log(stay if a == b else 1 - stay) for a, b in zip(path, path[1:]))
        lp += sum(multivariate_normal(data.A[k] @ y[t], data.Sigma[k]).logpdf(y[t + 1])
                  for t, k in enumerate(path))
        total.append(lp)
    expected = np.logaddexp.reduce(total)
    assert oracle_log_likelihood(y, data, order=1, mean_dwell=4) == pytest.approx(expected, rel=1e-10)
