import itertools

import numpy as np
import pytest

from introspection.evaluation.metrics import (ExpectedCurve, aggregate_identification, anomaly_score,
                                              anomaly_score_curve, auc, auc_interval, auc_standard_error,
                                              capped_evidence, expected_curve, first_alarm, identify, roc_auc,
                                              roc_curve)


def test_identify_decision_time():
    T = 20
    t = np.arange(T, dtype=float)
    curves = {"approach": -t, "align": -2 * t, "insert": -t.copy()}
    curves["approach"][:5] -= 10.0          # approach is behind until frame 5, leads after
    curves["insert"][5:] -= 1.0
    r = identify(curves, "approach")
    assert r.correct and r.decision_index == 5 and r.decision_time_pct == pytest.approx(25.0)
    r = identify(curves, "align")
    assert not r.correct and r.identified == "approach" and r.decision_time_pct is None


def test_identify_lead_lost_and_regained_counts_from_last_regain():
    a = np.array([0, 1, 2, 0, 0, 5, 6, 7, 8, 9.0])
    b = np.array([0, 0, 0, 1, 1, 0, 0, 0, 0, 0.0])
    r = identify({"a": a, "b": b}, "a")
    # tie at frame 0, b leads at 3-4: a stays largest from frame 5 on
    assert r.correct and r.decision_index == 5 and r.decision_time_pct == 50.0


def test_identify_tie_at_end_is_wrong():
    z = np.zeros(4)
    r = identify({"a": z, "b": z}, "a")
    assert not r.correct and r.identified == ""
    with pytest.raises(ValueError, match="different lengths"):
        identify({"a": z, "b": np.zeros(3)}, "a")
    with pytest.raises(KeyError, match="mate"):
        identify({"a": z}, "mate")


def test_capped_evidence_counts_at_most_the_cap_of_a_frame_against_a_model():
    a = np.cumsum([0.0, -1.0, -30.0, -2.0])       # frame increments 0, -1, -30, -2
    b = np.cumsum([0.0, -3.0, -4.0, -2.5])
    capped = capped_evidence({"a": a, "b": b}, 5.0)
    # frame 2: a's -30 is raised to the best (-4) minus 5; every other gap is within the cap
    np.testing.assert_allclose(capped["a"], np.cumsum([0.0, -1.0, -9.0, -2.0]))
    np.testing.assert_allclose(capped["b"], b)
    assert capped_evidence({"a": a, "b": b}, 0.0)["a"] is a
    with pytest.raises(ValueError, match="different lengths"):
        capped_evidence({"a": a, "b": b[:3]}, 5.0)


def test_a_brief_event_one_model_never_saw_does_not_outweigh_the_frames_it_explains():
    """The true model leads by 1 nat a frame over 100 frames, then a 10-frame blip it never saw
    costs it 50 nats a frame against a model that happens to cover it."""
    steps_true = np.r_[np.full(100, -1.0), np.full(10, -60.0)]
    steps_other = np.r_[np.full(100, -2.0), np.full(10, -10.0)]
    curves = {"insert": np.cumsum(steps_true), "mate": np.cumsum(steps_other)}
    assert identify(curves, "insert").identified == "mate"          # uncapped: 100 - 500 nats
    r = identify(curves, "insert", evidence_cap=5.0)                 # capped: 100 - 10 x 5
    assert r.correct and r.decision_index == 0
    assert identify(curves, "mate", evidence_cap=5.0).identified == "insert"


def test_aggregate():
    t = np.arange(10.0)
    res = [identify({"a": t, "b": -t}, "a"),                     # correct from frame 1: 10 %
           identify({"a": t, "b": np.where(t < 3, 100, -t)}, "a"),  # correct from frame 3: 30 %
           identify({"a": -t, "b": t}, "b"),
           identify({"a": t, "b": -t}, "b")]                     # wrong
    agg = aggregate_identification(res, skills=["a", "b", "c"])
    assert agg["skills"]["a"] == {"accuracy": 1.0, "decision_time_pct": pytest.approx(20.0), "n": 2}
    assert agg["skills"]["b"]["accuracy"] == 0.5 and agg["skills"]["b"]["n"] == 2
    assert agg["skills"]["c"] == {"accuracy": None, "decision_time_pct": None, "n": 0}
    assert agg["overall_accuracy"] == 0.75


def test_expected_curve_equal_lengths():
    rng = np.random.default_rng(0)
    curves = [np.cumsum(rng.normal(-1, 0.1, 50)) for _ in range(8)]
    e = expected_curve(curves, sigma_floor=1e-6)
    stack = np.vstack(curves)
    np.testing.assert_allclose(e.mu, stack.mean(0))
    np.testing.assert_allclose(e.sigma, np.maximum(stack.std(0, ddof=1), 1e-6))
    assert e.n_curves == 8 and len(e) == 50


def test_robust_expected_curve_ignores_one_outlying_curve():
    rng = np.random.default_rng(1)
    curves = [np.cumsum(rng.normal(-1, 0.1, 400)) for _ in range(200)]
    e = expected_curve(curves, sigma_floor=1e-6, robust=True)
    plain = expected_curve(curves, sigma_floor=1e-6)
    # normal curves: median and scaled MAD estimate the mean and standard deviation
    np.testing.assert_allclose(e.mu[99:], plain.mu[99:], rtol=0.01)
    np.testing.assert_allclose(e.sigma[99:], plain.sigma[99:], rtol=0.3)   # MAD's own spread, n = 200
    assert np.mean(e.sigma[99:] / plain.sigma[99:]) == pytest.approx(1.0, abs=0.05)
    few = curves[:6] + [curves[6] * 1000.0]                  # one curve a thousand times lower
    r, m = expected_curve(few, sigma_floor=1e-6, robust=True), expected_curve(few, sigma_floor=1e-6)
    assert abs(r.mu[-1] - plain.mu[-1]) < 10 < abs(m.mu[-1] - plain.mu[-1])
    assert r.sigma[-1] < 50 < m.sigma[-1]
    assert r.slope == pytest.approx(-1.0, abs=0.05)


def test_expected_curve_extends_short_curves_at_their_slope():
    long = -1.0 * np.arange(1, 21)             # slope -1
    short = -3.0 * np.arange(1, 11)            # slope -3, ends at -30 after 10 frames
    e = expected_curve([long, short], sigma_floor=0.5)
    ext = -30 - 3.0 * np.arange(1, 11)
    np.testing.assert_allclose(e.mu[10:], (long[10:] + ext) / 2)
    assert e.sigma[0] == pytest.approx(np.std([-1, -3], ddof=1))
    # past the longest: mean slope -2; the variance grows with the frames and the slopes' spread
    mu, sigma = e.extended(25)
    x = np.arange(1, 6)
    np.testing.assert_allclose(mu[20:], e.mu[-1] - 2.0 * x)
    assert e.slope_sd == pytest.approx(np.std([-1, -3], ddof=1))
    np.testing.assert_allclose(sigma[20:], np.sqrt(e.sigma[-1] ** 2 * (20 + x) / 20 + 2.0 * x ** 2))
    np.testing.assert_allclose(e.threshold(2.0), e.mu - 2 * e.sigma)


def test_sigma_floor_keeps_scores_finite():
    z = np.zeros(10)
    e = expected_curve([z, z, z], sigma_floor=2.0)
    assert (e.sigma == 2.0).all()
    s = anomaly_score_curve(z - 4.0, e)
    np.testing.assert_array_equal(s, 2.0)
    e2 = ExpectedCurve.from_dict(e.to_dict())
    np.testing.assert_array_equal(e2.mu, e.mu)
    with pytest.raises(ValueError, match="sigma"):
        ExpectedCurve.from_dict({"mu": [0.0], "sigma": [0.0], "slope": 0, "n_curves": 1})


def test_anomaly_score_and_first_alarm():
    e = ExpectedCurve(mu=np.zeros(10), sigma=np.full(10, 2.0), slope=0.0, n_curves=5)
    c = np.zeros(10)
    c[6:] = [-1, -3, -7, -5]
    assert anomaly_score([(c, e)]) == pytest.approx(3.5)
    assert anomaly_score([(c, e), (np.full(4, -9.0), e)]) == pytest.approx(4.5)
    assert first_alarm(c, e, k=1.0) == 7
    assert first_alarm(c, e, k=5.0) is None


def test_sigma_past_the_stored_length_grows_with_the_curves_spread():
    """Curves with their own drift (per-frame mean m_i ~ N(0, 0.3), unit noise): from 8 curves of
    100 frames, a new curve 10 times as long must score as an ordinary one at its end, not by
    the drift accumulated past the stored length against a sigma held at its last value."""
    rng = np.random.default_rng(11)

    def curve(n):
        return np.cumsum(rng.normal(rng.normal(0, 0.3), 1.0, n))

    z_end = []
    for _ in range(200):
        e = expected_curve([curve(100) for _ in range(8)])
        z_end.append(anomaly_score_curve(curve(1000), e)[-1])
    z_end = np.abs(z_end)
    assert np.mean(z_end > 3) < 0.05
    e = expected_curve([curve(100) for _ in range(8)])
    assert ExpectedCurve.from_dict(e.to_dict()).slope_sd == e.slope_sd > 0
    mu, sigma = e.extended(100)
    np.testing.assert_array_equal(sigma, e.sigma)             # unchanged within the stored length


def _mann_whitney(neg, pos):
    return np.mean([1.0 if p > n else 0.5 if p == n else 0.0 for p, n in itertools.product(pos, neg)])


def test_roc_perfect_and_worst():
    fpr, tpr, thr = roc_curve([0, 1, 2], [3, 4])
    assert auc(fpr, tpr) == 1.0 and (fpr[0], tpr[0]) == (0, 0) and (fpr[-1], tpr[-1]) == (1, 1)
    assert np.isinf(thr[0])
    assert roc_auc([3, 4], [0, 1])["auc"] == 0.0


def test_roc_ties_count_half():
    d = roc_auc([1, 1, 1], [1, 1])
    assert d["auc"] == 0.5 and d["roc"] == [[0.0, 0.0], [1.0, 1.0]]
    assert d["n_nominal"] == 3 and d["n_anomalous"] == 2


def test_roc_auc_matches_mann_whitney_with_ties():
    rng = np.random.default_rng(5)
    for _ in range(20):
        neg = rng.integers(0, 6, size=rng.integers(1, 12)).astype(float)
        pos = rng.integers(2, 8, size=rng.integers(1, 12)).astype(float)
        assert roc_auc(neg, pos)["auc"] == pytest.approx(_mann_whitney(neg, pos))
        fpr, tpr, _ = roc_curve(neg, pos)
        assert (np.diff(fpr) >= 0).all() and (np.diff(tpr) >= 0).all()


def test_auc_standard_error_by_hand():
    # anomalous 3 and 1 against nominal 2 and 0: psi rows (per anomalous) [1, 1] and [0, 1], AUC 3/4;
    # row means 1 and 1/2, column means 1/2 and 1, each of variance 1/8: 1/8 / 2 + 1/8 / 2 = 1/8
    assert auc_standard_error([2, 0], [3, 1]) == pytest.approx(np.sqrt(1 / 8))
    assert auc_standard_error([1, 1], [1, 1]) == 0.0          # all pairs tied
    assert auc_standard_error([0], [1, 2]) == 0.0             # one nominal trial: no spread to estimate
    d = roc_auc([2, 0], [3, 1])
    lo, hi = d["auc_ci95"]
    assert lo < 0.75 < hi and d["auc_se"] == pytest.approx(np.sqrt(1 / 8))


def test_auc_interval_is_none_without_spread_and_checks_its_level():
    assert roc_auc([0, 1, 2], [3, 4])["auc_ci95"] is None       # the sides do not overlap
    assert auc_interval(0.6, 0.0) is None
    with pytest.raises(ValueError, match="level"):
        auc_interval(0.6, 0.1, level=1.0)


def _coverage(m, n, shift, reps, rng):
    """Shares of `reps` draws (anomalous N(shift, 1), nominal N(0, 1)) whose logit interval and
    plain normal interval (AUC +- 1.96 se) hold the true AUC; the AUCs and standard errors."""
    from scipy.stats import norm
    true = norm.cdf(shift / np.sqrt(2))
    logit = plain = 0
    aucs, ses = [], []
    for _ in range(reps):
        d = roc_auc(rng.normal(size=n), rng.normal(shift, 1.0, size=m))
        ci = d["auc_ci95"]
        logit += ci is not None and ci[0] <= true <= ci[1]
        plain += abs(d["auc"] - true) <= 1.96 * d["auc_se"]
        aucs.append(d["auc"]); ses.append(d["auc_se"])
    return logit / reps, plain / reps, np.std(aucs), np.mean(ses)


def test_auc_interval_holds_its_level():
    rng = np.random.default_rng(11)
    logit, _, spread, se = _coverage(40, 40, 1.0, 400, rng)
    assert 0.917 <= logit <= 0.983                 # 0.95 within three binomial sds of 400 draws
    assert se == pytest.approx(spread, rel=0.1)    # DeLong's error is the AUC's spread over draws
    logit, plain, _, _ = _coverage(9, 7, 1.0, 400, rng)   # HIRO 2016's sizes
    assert abs(logit - 0.95) < abs(plain - 0.95)


def test_roc_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        roc_curve([0, np.nan], [1])
    with pytest.raises(ValueError, match="need nominal and anomalous"):
        roc_curve([], [1])


def test_summary_schema_is_json():
    import json
    from introspection.evaluation.metrics import summary
    t = np.arange(5.0)
    res = [identify({"approach": t, "mate": -t}, "approach"), identify({"approach": t, "mate": -t}, "mate")]
    d = json.loads(json.dumps(summary(res, [0.1, 0.5], [0.7, 0.2], skills=["approach", "mate"])))
    assert set(d) == {"skills", "overall_accuracy", "anomaly"}
    assert d["skills"]["approach"] == {"accuracy": 1.0, "decision_time_pct": 20.0, "n": 1}
    assert d["overall_accuracy"] == 0.5
    assert d["anomaly"]["auc"] == 0.75 and d["anomaly"]["n_nominal"] == 2
    assert summary(res)["anomaly"] is None
