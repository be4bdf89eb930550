"""camlib.homogeneous: homogeneous <-> Euclidean coordinates, against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from camlib.homogeneous import euclidean2homogeneous, homogeneous2euclidean

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@pytest.mark.parametrize("d", [2, 3])
def test_to_homogeneous_matches_opencv(d, rng):
    X = rng.uniform(-10, 10, (25, d))
    expected = cv2.convertPointsToHomogeneous(X).reshape(-1, d + 1)
    np.testing.assert_array_equal(euclidean2homogeneous(X), expected)


@pytest.mark.parametrize("d", [2, 3])
def test_from_homogeneous_matches_opencv(d, rng):
    H = rng.uniform(-10, 10, (25, d + 1))
    H[:, -1] = rng.uniform(0.1, 5, 25) * rng.choice([-1, 1], 25)
    expected = cv2.convertPointsFromHomogeneous(H).reshape(-1, d)
    np.testing.assert_allclose(homogeneous2euclidean(H), expected, rtol=1e-15, atol=0)


@given(arrays(np.float64, st.tuples(st.integers(1, 3), st.integers(1, 6), st.integers(1, 4)), elements=finite))
def test_round_trip_euclidean_homogeneous_euclidean(X):
    H = euclidean2homogeneous(X)
    assert H.shape == X.shape[:-1] + (X.shape[-1] + 1,)
    np.testing.assert_array_equal(H[..., -1], 1.0)
    np.testing.assert_array_equal(homogeneous2euclidean(H), X)


@given(
    arrays(np.float64, (5, 3), elements=finite),
    st.floats(1e-3, 1e3, allow_nan=False, allow_infinity=False),
    st.sampled_from([1.0, -1.0]),
)
def test_any_nonzero_multiple_is_the_same_point(X, alpha, sign):
    # alpha [x 1] is the homogeneous point [x 1]: the slides' "alpha X = X"
    H = sign * alpha * euclidean2homogeneous(X)
    np.testing.assert_allclose(homogeneous2euclidean(H), X, rtol=1e-14, atol=1e-300)


def test_batch_dimensions_pass_through(rng):
    X = rng.normal(size=(2, 3, 4, 3))
    assert euclidean2homogeneous(X).shape == (2, 3, 4, 4)
    assert homogeneous2euclidean(euclidean2homogeneous(X)).shape == (2, 3, 4, 3)
    assert euclidean2homogeneous(X, dim=3).shape == (2, 3, 4, 4)


def test_points_at_infinity_are_reported():
    H = np.array([[1.0, 2.0, 1.0], [3.0, 4.0, 0.0], [5.0, 6.0, 2.0], [7.0, 8.0, 0.0]])
    with pytest.raises(ValueError, match=r"received 2 point\(s\) at infinity .* first at index \(1,\)"):
        homogeneous2euclidean(H)
    with pytest.raises(ValueError, match=r"first at index \(1, 0\)"):
        homogeneous2euclidean(np.stack([H[:1], H[1:2]]))


def test_single_point_must_be_a_row():
    with pytest.raises(ValueError, match=r"shape \(3,\).*points are rows"):
        euclidean2homogeneous([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"shape \(4,\).*points are rows"):
        homogeneous2euclidean([1.0, 2.0, 3.0, 1.0])


def test_wrong_dimension_is_rejected_when_given():
    with pytest.raises(ValueError, match=r"received an array of shape \(5, 4\), expected shape \(\.\.\., N, 3\)"):
        euclidean2homogeneous(np.zeros((5, 4)), dim=3)
    with pytest.raises(ValueError, match=r"shape \(3, 5\), expected shape \(\.\.\., N, 3\).*not columns"):
        euclidean2homogeneous(np.zeros((3, 5)), dim=3)
    with pytest.raises(ValueError, match=r"d >= 2"):
        homogeneous2euclidean(np.ones((5, 1)))


def test_non_finite_values_are_rejected():
    with pytest.raises(ValueError, match=r"received 1 non-finite value\(s\)"):
        euclidean2homogeneous([[1.0, np.nan]])
    with pytest.raises(ValueError, match=r"received 1 non-finite value\(s\)"):
        homogeneous2euclidean([[1.0, 2.0, np.inf]])
