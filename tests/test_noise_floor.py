"""The emission noise floor: exact widened densities, and the noise it is estimated as."""
import numpy as np
import pytest
from scipy.stats import multivariate_normal

from introspection import SkillLibrary, TrainingSettings
from introspection.skills.scorer import SkillScorer
from introspection.skills.training import feature_noise
from skill_trials import make_trial


def var_scorer(A, S, order):
    """A one-state, one-sample VAR scorer with mean A psi and residual covariance S."""
    d = S.shape[0]
    Cinv = np.linalg.inv(np.linalg.cholesky(S))
    W = np.hstack([-Cinv @ A, Cinv])[None, None]
    lognorm = np.array([[-np.log(np.diag(np.linalg.cholesky(S))).sum() - 0.5 * d * np.log(2 * np.pi)]])
    return SkillScorer(order, W, lognorm, np.zeros((1, 1)), np.zeros((1, 1, 1)))


@pytest.mark.parametrize("order", [0, 1])
def test_floor_widens_each_state_to_S_plus_diag_floor_squared(order):
    rng = np.random.default_rng(3)
    d = 3
    M = rng.normal(size=(d, d))
    S = M @ M.T / 10 + 0.01 * np.eye(d)
    A = rng.normal(size=(d, d * order if order else 1))
    floor = np.array([0.5, 0.0, 2.0])
    wide = var_scorer(A, S, order).with_noise_floor(floor)
    y = rng.normal(size=(6, d))
    got = wide.cumulative(y)
    want, total = [], 0.0
    for t in range(len(y)):
        if t < order:
            want.append(0.0)
            continue
        psi = y[t - 1] if order else np.ones(1)
        total += multivariate_normal(A @ psi, S + np.diag(floor ** 2)).logpdf(y[t])
        want.append(total)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_zero_floor_changes_nothing_and_bad_floors_are_refused():
    rng = np.random.default_rng(4)
    S = np.diag([0.2, 0.3])
    sc = var_scorer(rng.normal(size=(2, 2)), S, 1)
    y = rng.normal(size=(5, 2))
    np.testing.assert_allclose(sc.with_noise_floor(np.zeros(2)).cumulative(y), sc.cumulative(y), rtol=1e-12)
    with pytest.raises(ValueError, match="noise floor"):
        sc.with_noise_floor(np.array([1.0]))
    with pytest.raises(ValueError, match="noise floor"):
        sc.with_noise_floor(np.array([np.nan, 1.0]))


def test_feature_noise_reads_the_noise_and_the_resolution():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 1, 4000)
    signal = np.c_[np.sin(2 * np.pi * t) * 5, np.full_like(t, 3.0)]
    noisy = signal + rng.normal(0, [0.2, 0.004], size=signal.shape)
    step = 0.05                                            # the second channel's noise < one count
    noisy[:, 1] = np.round(noisy[:, 1] / step) * step
    noisy[::97, 1] += step                                 # a count now and then
    got = feature_noise([noisy[:2000], noisy[2000:]])
    assert got[0] == pytest.approx(0.2, rel=0.08)
    assert got[1] == pytest.approx(step / np.sqrt(12), rel=1e-9)


def test_outlier_contamination_is_the_exact_mixture_and_bounds_a_frame():
    from introspection.skills.scorer import OUTLIER_BOX

    rng = np.random.default_rng(6)
    S = np.diag([0.01, 0.02])
    A = np.zeros((2, 1))
    eps = 1e-3
    sc = var_scorer(A, S, 0)
    sc.outlier_rate = eps
    y = rng.normal(0, 0.1, size=(5, 2))
    y[2] = [6.0, -7.0]                                    # one frame far outside every state
    u = 1.0 / (2 * OUTLIER_BOX) ** 2
    steps = [np.log((1 - eps) * multivariate_normal(np.zeros(2), S).pdf(v) + eps * u) for v in y]
    np.testing.assert_allclose(sc.cumulative(y), np.cumsum(steps), rtol=1e-10)
    plain = var_scorer(A, S, 0).cumulative(y)
    assert np.diff(plain)[1] < -1000                      # the odd frame alone costs thousands of nats
    assert np.diff(sc.cumulative(y))[1] >= np.log(eps * u) - 1e-9   # contaminated: at most -log(eps u)
    with pytest.raises(ValueError, match="outlier_rate"):
        SkillScorer.from_arrays(0, {**sc.to_arrays(), "outlier_rate": np.asarray(1.5)}, "here")


def test_outlier_tails_are_the_exact_normalised_mixture_and_rank_deviations_by_size():
    from scipy.integrate import quad

    from introspection.skills.scorer import OUTLIER_BOX, outlier_excess

    B, s, eps = OUTLIER_BOX, 0.5, 1e-3
    # one feature's outlier density: flat over the box, exponential tails of scale s, total mass 1
    u1 = lambda v: np.exp(-max(abs(v) - B, 0.0) / s) / (2 * B + 2 * s)
    assert quad(u1, -np.inf, -B)[0] + quad(u1, -B, B)[0] + quad(u1, B, np.inf)[0] == pytest.approx(1.0, rel=1e-9)
    S = np.diag([0.01, 0.02])
    A = np.zeros((2, 1))
    sc = var_scorer(A, S, 0)
    sc.outlier_rate, sc.outlier_tail = eps, s
    y = np.array([[0.05, -0.1], [6.0, -7.0], [15.0, 0.0], [40.0, -12.0], [0.0, 0.1]])
    steps = [np.log((1 - eps) * multivariate_normal(np.zeros(2), S).pdf(v) + eps * u1(v[0]) * u1(v[1])) for v in y]
    np.testing.assert_allclose(sc.cumulative(y), np.cumsum(steps), rtol=1e-10)
    np.testing.assert_allclose(outlier_excess(y, s), [0, 0, 10, 64, 0])
    cost = -np.diff(sc.cumulative(y), prepend=0.0)
    assert cost[1] < cost[2] < cost[3]                    # farther outside the box costs more
    flat = var_scorer(A, S, 0)
    flat.outlier_rate = eps                               # no tails: every far frame costs the same
    flat_cost = -np.diff(flat.cumulative(y), prepend=0.0)
    assert flat_cost[2] == pytest.approx(flat_cost[3], rel=1e-9)
    arrays = sc.to_arrays()
    assert SkillScorer.from_arrays(0, arrays, "here").outlier_tail == s
    old = {k: v for k, v in arrays.items() if k != "outlier_tail"}   # saved before the tails
    assert SkillScorer.from_arrays(0, old, "here").outlier_tail == 0.0
    with pytest.raises(ValueError, match="outlier_tail"):
        SkillScorer.from_arrays(0, {**arrays, "outlier_tail": np.asarray(-1.0)}, "here")
    with pytest.raises(ValueError, match="outlier_tail"):
        TrainingSettings(outlier_tail=-0.5)


def test_resolution_keeps_the_sharpest_model_from_winning_on_a_noiseless_channel():
    """Channel 0 is noiseless (both models predict it exactly, one with a far smaller variance);
    channel 1 carries the skill: the data follow model `right`. Scored raw, the sharper model wins
    on channel 0 alone; with the resolution floor on both models the skill's channel decides."""
    rng = np.random.default_rng(6)
    T = 200
    y = np.c_[np.zeros(T), rng.normal(0.5, 0.3, T)]
    A_right, A_wrong = np.array([[0.0], [1.0]]), np.array([[0.0], [0.0]])
    right = var_scorer(A_right, np.diag([1e-4, 0.09]), 0)
    sharp_wrong = var_scorer(A_wrong, np.diag([1e-8, 0.09]), 0)
    assert sharp_wrong.cumulative(y)[-1] > right.cumulative(y)[-1]
    floor = np.full(2, 0.05)
    assert right.with_noise_floor(floor).cumulative(y)[-1] > sharp_wrong.with_noise_floor(floor).cumulative(y)[-1]


def test_library_scoring_floor_is_the_noise_floor_raised_to_the_resolution():
    trials = [make_trial(seed) for seed in range(3)]
    lib, _ = SkillLibrary.plan_training(trials, "shdp-var1-wrench", TrainingSettings(resolution=0))
    assert (lib.noise_floor > 0).all()
    np.testing.assert_array_equal(lib.scoring_floor, lib.noise_floor)
    r = float(np.median(lib.noise_floor))
    raised, _ = SkillLibrary.plan_training(trials, "shdp-var1-wrench", TrainingSettings(resolution=r))
    np.testing.assert_array_equal(raised.noise_floor, lib.noise_floor)
    np.testing.assert_allclose(raised.scoring_floor, np.maximum(lib.noise_floor, r))
    assert (raised.scoring_floor == r).any() and (raised.scoring_floor > r).any()
    off, _ = SkillLibrary.plan_training(trials, "shdp-var1-wrench", TrainingSettings(noise_floor=0, resolution=0))
    assert off.scoring_floor is None
    only_r, _ = SkillLibrary.plan_training(trials, "shdp-var1-wrench", TrainingSettings(noise_floor=0, resolution=r))
    np.testing.assert_array_equal(only_r.scoring_floor, r)
