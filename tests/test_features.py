import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from introspection.features import Standardizer, feature_names, features
from introspection.skills.signals import TickFeatures, raw_features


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


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 10_000), q=st.integers(1, 4), with_pose=st.booleans(),
       relative=st.booleans(), nan_frac=st.floats(0, 0.5))
def test_per_tick_features_equal_the_offline_ones(n, seed, q, with_pose, relative, nan_frac):
    """TickFeatures (live) gives raw_features' rows (offline), standardised, NaN blocks included."""
    rng = np.random.default_rng(seed)
    wrench = rng.normal(scale=30, size=(n, 6))
    wrench[rng.random(n) < nan_frac, rng.integers(0, 6)] = np.nan
    pose = rng.normal(size=(n, 6)) + [0, 0, 0, 3.0, 0, -3.0]  # angles near +-pi: the wrap counts
    off = raw_features(wrench, pose if with_pose else None, 200.0, q, with_pose, relative)
    scale = Standardizer(rng.normal(size=off.shape[1]), rng.uniform(0.5, 2, size=off.shape[1]))
    live = TickFeatures(200.0, q, with_pose, scale, relative_pose=relative)
    rows, missing = [], []
    for i in range(n):
        row = live.push(np.hstack([wrench[i], pose[i]]))
        if row is not None:  # a buffer the next block reuses
            rows.append(row.copy())
            missing.append(row is live.missing)
    np.testing.assert_allclose(np.reshape(rows, (-1, off.shape[1])), scale.transform(off),
                               rtol=1e-12, atol=1e-12)
    assert missing == list(np.isnan(off).all(axis=1))


def test_a_missing_wrench_value_skips_its_frame_and_is_not_called_a_pose_fault():
    """One NaN in fz at the model rate (q = 1): that frame is missing, the pose is fine."""
    wrench, pose = np.ones((6, 6)), np.zeros((6, 6))
    wrench[3, 2] = np.nan
    f = raw_features(wrench, pose, 100.0, 1, True)
    assert np.isnan(f[3]).all() and np.isfinite(np.delete(f, 3, axis=0)).all()
    pose[2, 4] = np.nan  # a pose value missing beside a finite wrench is
    with pytest.raises(ValueError, match="pose holds non-finite values where the wrench is finite"):
        features(wrench, 100.0, pose)


def test_nan_frame_skipped_and_gap_divided():
    w = np.zeros((4, 6))
    w[2] = np.nan
    w[3] = 10.0
    f = features(w, 100)
    assert np.isnan(f[2]).all()
    np.testing.assert_array_equal(f[3, 6:], 10.0 * 100 / 2)


def test_tick_features_reset_restarts_the_derivative():
    live = TickFeatures(100.0, 1, False, Standardizer(np.zeros(12), np.ones(12)))
    live.push(np.ones(12))
    live.reset()
    np.testing.assert_array_equal(live.push(np.full(12, 4.0))[6:], 0.0)


def test_a_tick_row_of_another_shape_is_refused_before_it_is_read():
    pose_features = TickFeatures(100.0, 1, True, Standardizer(np.zeros(18), np.ones(18)))
    for row, got in [(np.zeros(6), "got 6"), (np.zeros(13), "got 13"),
                     (np.zeros((1, 12)), r"got an array of shape \(1, 12\)")]:
        with pytest.raises(ValueError, match=r"a tick row holds 12 values \(fx, fy, fz, mx, my, mz, "
                                             r"x, y, z, roll, pitch, yaw\), " + got):
            pose_features.push(row)
    np.testing.assert_array_equal(pose_features.push(np.ones(12))[12:], 1.0)   # nothing was taken in
    wrench_features = TickFeatures(100.0, 1, False, Standardizer(np.zeros(12), np.ones(12)))
    with pytest.raises(ValueError, match=r"or the wrench's 6 \(fx, fy, fz, mx, my, mz\), got 7"):
        wrench_features.push(np.zeros(7))
    np.testing.assert_array_equal(wrench_features.push(np.ones(6)), wrench_features.push(np.ones(12)))


def test_a_tick_with_a_nan_pose_is_missing_only_where_the_pose_is_a_feature():
    row = np.r_[np.ones(6), np.nan, np.zeros(5)]
    pose_features = TickFeatures(100.0, 1, True, Standardizer(np.zeros(18), np.ones(18)))
    assert pose_features.push(row) is pose_features.missing
    wrench_features = TickFeatures(100.0, 1, False, Standardizer(np.zeros(12), np.ones(12)))
    np.testing.assert_array_equal(wrench_features.push(row)[:6], 1.0)


def test_bad_input():
    with pytest.raises(ValueError, match=r"shape \(T, 6\)"):
        features(np.zeros((4, 5)), 100)
    with pytest.raises(ValueError, match="rate_hz"):
        features(np.zeros((4, 6)), 0)
    with pytest.raises(ValueError, match="pose holds non-finite"):
        features(np.zeros((4, 6)), 100, pose=np.full((4, 6), np.nan))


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
