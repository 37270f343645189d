import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from introspection.features import (FeatureStream, Standardizer, feature_names, features, skill_features,
                                   trial_features)


def test_shapes_and_causal_derivative():
    w = np.arange(30.0).reshape(5, 6) ** 2
    f = features(w, rate_hz=200)
    assert f.shape == (5, 12) and feature_names()[6] == "dfx"
    np.testing.assert_array_equal(f[:, :6], w)
    np.testing.assert_array_equal(f[0, 6:], 0.0)
    np.testing.assert_array_equal(f[1:, 6:], (w[1:] - w[:-1]) * 200)
    p = np.ones((5, 6))
    assert features(w, 200, pose=p).shape == (5, 18) and len(feature_names(True)) == 18


def test_derivative_does_not_look_ahead():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(50, 6))
    w2 = w.copy()
    w2[30:] += 5.0          # changing the future must not change the past rows
    np.testing.assert_array_equal(features(w, 100)[:30], features(w2, 100)[:30])


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 10_000), with_pose=st.booleans(),
       nan_frac=st.floats(0, 0.3))
def test_stream_equals_offline_exactly(n, seed, with_pose, nan_frac):
    rng = np.random.default_rng(seed)
    w = rng.normal(scale=30, size=(n, 6))
    w[rng.random(n) < nan_frac, rng.integers(0, 6)] = np.nan
    p = rng.normal(size=(n, 6)) if with_pose else None
    off = features(w, 200.0, p)
    s = FeatureStream(200.0, with_pose=with_pose)
    on = np.array([s.update(w[i], None if p is None else p[i]) for i in range(n)])
    np.testing.assert_array_equal(on, off)     # bitwise, NaN rows included


def test_nan_frame_skipped_and_gap_divided():
    w = np.zeros((4, 6))
    w[2] = np.nan
    w[3] = 10.0
    f = features(w, 100)
    assert np.isnan(f[2]).all()
    np.testing.assert_array_equal(f[3, 6:], 10.0 * 100 / 2)


def test_stream_reset_restarts_derivative():
    s = FeatureStream(100)
    s.update(np.ones(6))
    s.reset()
    np.testing.assert_array_equal(s.update(np.full(6, 4.0))[6:], 0.0)


def test_bad_input():
    with pytest.raises(ValueError, match=r"shape \(T, 6\)"):
        features(np.zeros((4, 5)), 100)
    with pytest.raises(ValueError, match="rate_hz"):
        features(np.zeros((4, 6)), 0)
    with pytest.raises(ValueError, match="pose holds non-finite"):
        features(np.zeros((4, 6)), 100, pose=np.full((4, 6), np.nan))
    with pytest.raises(ValueError, match="pass pose"):
        FeatureStream(100, with_pose=True).update(np.zeros(6))


def test_standardizer_constant_column_and_round_trip():
    rng = np.random.default_rng(3)
    x = rng.normal(loc=5, scale=2, size=(500, 3))
    x[:, 1] = 7.0
    s = Standardizer.fit([x[:200], x[200:]])
    z = s.transform(x)
    assert np.isfinite(z).all()
    np.testing.assert_allclose(z[:, [0, 2]].mean(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(z[:, [0, 2]].std(axis=0), 1, atol=1e-12)
    assert s.std[1] == 1.0 and (z[:, 1] == 0).all()
    s2 = Standardizer.from_dict(json.loads(json.dumps(s.to_dict())))
    np.testing.assert_array_equal(s2.transform(x), z)
    np.testing.assert_allclose(s.inverse_transform(z), x)
    with pytest.raises(ValueError, match="columns"):
        s.transform(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="std"):
        Standardizer.from_dict({"mean": [0.0], "std": [0.0]})
    with pytest.raises(ValueError, match="infinite"):
        Standardizer.fit(np.array([[1.0], [np.inf]]))


def test_skill_features_from_trials():
    from introspection.datasets import Segment, Trial
    rng = np.random.default_rng(2)
    n = 50
    w = rng.normal(size=(n, 6))
    tr = Trial("t", 100.0, np.arange(n) / 100, w, np.zeros((n, 6)),
               [Segment("a", 0, 20), Segment("b", 20, 21), Segment("a", 21, n)])
    fs = skill_features([tr], "a", with_pose=True)
    assert [f.shape for f in fs] == [(20, 18), (29, 18)]
    np.testing.assert_array_equal(fs[1], features(w[21:], 100.0, np.zeros((29, 6))))
    assert skill_features([tr], "b", min_samples=2) == []
    np.testing.assert_array_equal(trial_features(tr, "b"), features(w[20:21], 100.0))
    tr.pose[:] = np.nan
    with pytest.raises(ValueError, match="pose is missing"):
        skill_features([tr], "a", with_pose=True)
