"""camlib.perspective: projection onto z = f and z = 1 (slides E1, E2, E16)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from camlib.perspective import (
    cam2norm,
    cam2plane,
    cam2plane_homogeneous,
    normalised_projection_matrix,
    perspective_matrix,
)

finite = dict(allow_nan=False, allow_infinity=False)
in_front = arrays(
    np.float64,
    st.tuples(st.integers(1, 8), st.just(3)),
    elements=st.floats(-100, 100, **finite),
).map(lambda a: np.column_stack([a[:, :2], np.abs(a[:, 2]) + 1e-3]))


def _points_cam(rng, n=40):
    return np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(0.2, 10, n)])


def test_perspective_matrix_is_the_slides_e2():
    f = 0.035
    expected = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1 / f, 0]])
    np.testing.assert_array_equal(perspective_matrix(f), expected)
    np.testing.assert_array_equal(normalised_projection_matrix()[3], [0, 0, 1, 0])


def test_e2_product_is_alpha_times_the_projected_point(rng):
    # P [x y z 1]^T = [x, y, z, z/f]^T = (z/f) [f x/z, f y/z, f, 1]^T
    f = 0.02
    x, y, z = 0.3, -0.7, 2.5
    Ph = perspective_matrix(f) @ [x, y, z, 1.0]
    np.testing.assert_allclose(Ph, [x, y, z, z / f], rtol=1e-15)
    alpha = z / f
    np.testing.assert_allclose(Ph / alpha, [f * x / z, f * y / z, f, 1.0], rtol=1e-15)


def test_cam2norm_matches_opencv_projectpoints_with_identity_K(rng):
    P = _points_cam(rng)
    expected, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), np.eye(3), None)
    np.testing.assert_allclose(cam2norm(P), expected.reshape(-1, 2), rtol=0, atol=1e-13)


def test_cam2plane_is_e1_by_hand(rng):
    P = _points_cam(rng)
    f = 0.012
    x, y, z = P.T
    expected = np.column_stack([f * x / z, f * y / z, np.full(len(P), f)])
    np.testing.assert_allclose(cam2plane(P, f), expected, rtol=1e-15, atol=0)


@given(in_front, st.floats(1e-4, 10, **finite))
def test_homogeneous_route_agrees_with_the_direct_one(P, f):
    np.testing.assert_allclose(cam2plane_homogeneous(P, f), cam2plane(P, f), rtol=1e-13, atol=1e-300)


@given(in_front, st.floats(1e-4, 10, **finite))
def test_plane_is_f_times_norm(P, f):
    # the plane z = f is the plane z = 1 scaled by f
    np.testing.assert_allclose(cam2plane(P, f)[:, :2], f * cam2norm(P), rtol=1e-14, atol=1e-300)
    np.testing.assert_array_equal(cam2plane(P, f)[:, 2], f)


@given(in_front, st.floats(0.01, 100, **finite))
def test_points_on_one_ray_project_to_one_point(P, scale):
    np.testing.assert_allclose(cam2norm(scale * P), cam2norm(P), rtol=1e-13, atol=1e-300)


def test_batch_dimensions_pass_through(rng):
    P = np.abs(rng.normal(size=(3, 2, 5, 3))) + 0.1
    assert cam2norm(P).shape == (3, 2, 5, 2)
    assert cam2plane(P, 0.01).shape == (3, 2, 5, 3)
    assert cam2plane_homogeneous(P, 0.01).shape == (3, 2, 5, 3)
    np.testing.assert_array_equal(cam2norm(P)[1, 0], cam2norm(P[1, 0]))


# --- points on or behind the camera ----------------------------------------------------------

BEHIND = np.array([[0.1, 0.2, 1.0], [0.1, 0.2, 0.0], [0.3, 0.1, 2.0], [0.1, 0.2, -1.0]])


@pytest.mark.parametrize(
    "func", [cam2norm, lambda P, **kw: cam2plane(P, 0.01, **kw), lambda P, **kw: cam2plane_homogeneous(P, 0.01, **kw)]
)
def test_points_behind_give_nan_rows_by_default(func):
    out = func(BEHIND)
    assert np.all(np.isfinite(out[[0, 2]]))
    assert np.all(np.isnan(out[[1, 3]]))


@pytest.mark.parametrize(
    "func", [cam2norm, lambda P, **kw: cam2plane(P, 0.01, **kw), lambda P, **kw: cam2plane_homogeneous(P, 0.01, **kw)]
)
def test_points_behind_raise_on_request(func):
    with pytest.raises(ValueError, match=r"received 2 point\(s\) on or behind the camera \(z <= 0\), the first at index \(1,\)"):
        func(BEHIND, behind="raise")
    # points all in front: no error
    assert np.all(np.isfinite(func(BEHIND[[0, 2]], behind="raise")))


def test_points_behind_in_a_batch_report_the_full_index():
    P = np.stack([BEHIND[[0, 2]], BEHIND[[2, 3]]])
    with pytest.raises(ValueError, match=r"1 point\(s\).*first at index \(1, 1\)"):
        cam2norm(P, behind="raise")


def test_unknown_behind_option_is_rejected():
    with pytest.raises(ValueError, match=r"behind: received 'clip', expected 'nan' or 'raise'"):
        cam2norm(BEHIND, behind="clip")


# --- bad input -------------------------------------------------------------------------------


def test_single_point_must_be_a_row():
    with pytest.raises(ValueError, match=r"points_cam: received an array of shape \(3,\).*\[\[x, y, z\]\]"):
        cam2norm([0.1, 0.2, 1.0])


def test_columns_instead_of_rows_are_rejected():
    with pytest.raises(ValueError, match=r"shape \(3, 7\).*not columns"):
        cam2plane(np.ones((3, 7)), 0.01)


def test_four_columns_where_three_expected():
    with pytest.raises(ValueError, match=r"shape \(6, 4\), expected shape \(\.\.\., N, 3\)"):
        cam2norm(np.ones((6, 4)))


def test_non_finite_points_are_rejected():
    with pytest.raises(ValueError, match=r"points_cam: received 1 non-finite"):
        cam2norm([[0.1, np.inf, 1.0]])


@pytest.mark.parametrize("f", [0.0, -0.01, np.nan, np.inf])
def test_non_positive_focal_length_is_rejected(f):
    with pytest.raises(ValueError, match=r"f: received .*expected a finite number > 0"):
        perspective_matrix(f)
    with pytest.raises(ValueError, match=r"f: received"):
        cam2plane([[0.0, 0.0, 1.0]], f)
