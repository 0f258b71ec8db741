"""The reversible target frame (section 2.1.2)."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gcf_rt.normalize import STATIONARY_EPS, TargetFrame

coords = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, (3, 8, 2), elements=coords))
def test_inverse_of_forward_is_identity(obs):
    frame = TargetFrame.fit(obs)
    others = obs[:, None, :, :] + np.array([1.0, -2.0])
    np.testing.assert_allclose(frame.inverse(frame.forward(others)), others, atol=1e-6)


def test_first_point_on_positive_x_and_last_at_origin():
    rng = np.random.default_rng(1)
    obs = np.cumsum(rng.normal(size=(50, 8, 2)), axis=1) + 4e5
    norm = TargetFrame.fit(obs).forward(obs)
    np.testing.assert_allclose(norm[:, -1], 0.0, atol=1e-9)
    np.testing.assert_allclose(norm[:, 0, 1], 0.0, atol=1e-8)
    assert np.all(norm[:, 0, 0] > 0)


def test_rotation_is_minus_theta_not_the_literal_double_angle():
    obs = np.zeros((1, 8, 2))
    obs[0, :, 1] = np.linspace(-7, 0, 8)  # moving +y: first point straight below the origin
    norm = TargetFrame.fit(obs).forward(obs)
    np.testing.assert_allclose(norm[0, 0], [7.0, 0.0], atol=1e-12)


def test_stationary_target_gets_rotation_zero():
    obs = np.full((2, 8, 2), 5.0)
    obs[1, 0] += STATIONARY_EPS / 2  # jitter below the threshold
    frame = TargetFrame.fit(obs)
    np.testing.assert_array_equal(frame.cos, [1.0, 1.0])
    np.testing.assert_array_equal(frame.sin, [0.0, 0.0])


def test_utm_scale_keeps_float32_error_small():
    obs = np.cumsum(np.full((1, 8, 2), 0.7), axis=1) + np.array([512345.678, 4987654.321])
    norm = TargetFrame.fit(obs).forward(obs).astype(np.float32)
    back = TargetFrame.fit(obs).inverse(norm.astype(np.float64))
    assert np.abs(back - obs).max() < 1e-5
